"""A one-line text progress bar on stderr (redrawn in place on a terminal, sparse lines otherwise)."""

from __future__ import annotations

import sys
import time
from typing import TextIO


def _duration(seconds: float) -> str:
    seconds = max(0, round(seconds))
    return f"{seconds // 60}m{seconds % 60:02d}s" if seconds >= 60 else f"{seconds}s"


class ProgressBar:
    """``trials [#########.........] 37/150  ok 30  fail 7  1m02s, eta 2m40s``.

    On a terminal the line is redrawn after every trial; into a file or a pipe a line is
    written every 10 % so that logs stay short.
    """

    def __init__(
        self, total: int, *, label: str = "trials", stream: TextIO | None = None, width: int = 28
    ) -> None:
        self.total = max(total, 1)
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.width = width
        self.done = 0
        self.held = 0
        self.t0_s = time.monotonic()  # display only: an ETA for a person
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._last_decile = 0

    def update(self, held: bool) -> None:
        """One more trial finished (``held``: it counts as a success)."""
        self.done += 1
        self.held += int(held)
        if self.tty:
            self.stream.write("\r" + self.line())
            self.stream.flush()
            return
        decile = 10 * self.done // self.total
        if decile != self._last_decile or self.done == self.total:
            self._last_decile = decile
            self.stream.write(self.line() + "\n")
            self.stream.flush()

    def line(self) -> str:
        filled = self.width * self.done // self.total
        elapsed_s = time.monotonic() - self.t0_s
        eta = ""
        if 0 < self.done < self.total:
            eta = f", eta {_duration(elapsed_s / self.done * (self.total - self.done))}"
        return (
            f"{self.label} [{'#' * filled}{'.' * (self.width - filled)}] {self.done}/{self.total}"
            f"  ok {self.held}  fail {self.done - self.held}  {_duration(elapsed_s)}{eta}"
        )

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()
