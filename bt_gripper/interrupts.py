"""SIGINT and SIGTERM in every phase of a command: a leaf module (the standard library only).

``main.py`` installs :func:`raise_on_signals` before it imports anything else, so that a signal
during start-up, loading or connecting raises :class:`Interrupted` where the program is (also
inside a blocking read, which Python then abandons); whoever holds resources catches it, cleans
up and records the outcome. While a tree ticks, the runner replaces the handler by one that
asks it to stop at the end of the tick, and puts this one back afterwards.
"""

from __future__ import annotations

import signal
from types import FrameType

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupted(BaseException):
    """SIGINT or SIGTERM arrived (a BaseException, so ``except Exception`` does not swallow it)."""

    def __init__(self, signum: int) -> None:
        self.signum = signum
        super().__init__(f"interrupted by {signal.Signals(signum).name}")

    @property
    def exit_status(self) -> int:
        return exit_status(self.signum)


def exit_status(signum: int) -> int:
    """130 for SIGINT, 143 for SIGTERM (128 + the signal number, as a shell reports it)."""
    return 128 + int(signum)


def signal_of(exc: BaseException) -> int:
    """The signal behind ``exc`` (:class:`Interrupted`, or SIGINT for a KeyboardInterrupt)."""
    return int(getattr(exc, "signum", signal.SIGINT))


def _raise(signum: int, frame: FrameType | None) -> None:
    raise Interrupted(signum)


def raise_on_signals() -> None:
    """From now on SIGINT and SIGTERM raise :class:`Interrupted` (main thread only)."""
    for sig in SIGNALS:
        signal.signal(sig, _raise)


class raising:  # noqa: N801 - used as ``with raising():``
    """Within the block SIGINT and SIGTERM raise :class:`Interrupted`; the handlers before it are
    put back afterwards (so a command run in-process leaves the caller's handlers alone)."""

    def __init__(self) -> None:
        self._saved: dict[int, object] = {}

    def __enter__(self) -> raising:
        try:
            for sig in SIGNALS:
                self._saved[sig] = signal.signal(sig, _raise)
        except ValueError:  # not the main thread: signals go to the main thread's handlers
            self._saved.clear()
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._saved.items():
            signal.signal(sig, handler)  # type: ignore[arg-type]
