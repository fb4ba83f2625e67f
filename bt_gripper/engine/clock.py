"""Tree clocks: all time in a run is tree time in seconds from one of these.

A :class:`VirtualClock` moves only when the runner advances it, so dry runs go as fast as the
CPU allows and are deterministic. A :class:`WallClock` follows ``time.monotonic`` and paces the
tick loop on hardware.
"""

from __future__ import annotations

import time
from typing import Protocol


class Clock(Protocol):
    """What nodes and skills see of the tree clock."""

    def now(self) -> float:
        """Tree time in seconds since the run started."""
        ...


class VirtualClock:
    """A clock that moves only by :meth:`advance` (simulated cell, tests)."""

    realtime = False

    def __init__(self, start_s: float = 0.0) -> None:
        self._now_s = start_s

    def now(self) -> float:
        return self._now_s

    def advance(self, dt_s: float) -> None:
        self._now_s += dt_s

    def wait_until(self, t_s: float) -> bool:
        """Jump to ``t_s`` at once; never late."""
        self._now_s = max(self._now_s, t_s)
        return True


class WallClock:
    """Monotonic wall time since construction (hardware, ``--realtime``)."""

    realtime = True

    def __init__(self) -> None:
        self._t0 = time.monotonic()
        self._now_s = 0.0

    def now(self) -> float:
        return time.monotonic() - self._t0

    def advance(self, dt_s: float) -> None:
        """Wall time advances by itself; the runner paces with :meth:`wait_until`."""

    def wait_until(self, t_s: float) -> bool:
        """Sleep until tree time ``t_s``; False when that moment had already passed (an overrun)."""
        remaining_s = t_s - self.now()
        if remaining_s <= 0.0:
            return False
        time.sleep(remaining_s)
        return True
