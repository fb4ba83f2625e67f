"""Progress bars on stderr (tqdm): drawn on a terminal, silent into a file or a pipe."""

from __future__ import annotations

import sys
from typing import Any, TextIO

from tqdm import tqdm


def progress_bar(total: int, label: str, *, stream: TextIO | None = None, unit: str = "it") -> Any:
    """A tqdm bar of ``total`` steps on ``stream`` (stderr), disabled unless it is a terminal."""
    out = stream if stream is not None else sys.stderr
    tty = bool(getattr(out, "isatty", lambda: False)())
    return tqdm(total=total, desc=label, unit=unit, file=out, disable=not tty)


class ProgressBar:
    """``trials: 25%|██▌       | 37/150 [01:02<02:40, ok=30, fail=7]`` while trials finish."""

    def __init__(self, total: int, *, label: str = "trials", stream: TextIO | None = None) -> None:
        self.held = 0
        self.failed = 0
        self._bar = progress_bar(total, label, stream=stream, unit="trial")

    def update(self, held: bool) -> None:
        """One more trial finished (``held``: it counts as a success)."""
        if held:
            self.held += 1
        else:
            self.failed += 1
        self._bar.set_postfix(ok=self.held, fail=self.failed, refresh=False)
        self._bar.update(1)

    def close(self) -> None:
        self._bar.close()
