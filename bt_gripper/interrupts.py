"""SIGINT and SIGTERM in every phase of a command: a leaf module (the standard library only).

``main.py`` installs :func:`raise_on_signals` before it imports anything else, so that a signal
during start-up, loading or connecting raises :class:`Interrupted` where the program is (also
inside a blocking read, which Python then abandons); whoever holds resources catches it, cleans
up and records the outcome. While a tree ticks, the runner replaces the handler by one that
asks it to stop at the end of the tick, and puts this one back afterwards.

What must not be cut in the middle (a row of results.csv and its count, a report, letting go of
a lock, closing a cluster) runs ``with held() as hold:``: a signal there is noted, not raised,
and acted on afterwards (``hold.signum``).
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
from types import FrameType

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupted(BaseException):
    """SIGINT or SIGTERM arrived (a BaseException, so ``except Exception`` does not swallow it)."""

    def __init__(self, signum: int) -> None:
        self.signum = signum
        super().__init__(f"interrupted by {signal.Signals(signum).name}")

    def __reduce__(self) -> tuple[type[Interrupted], tuple[int]]:  # a worker's, sent back whole
        return Interrupted, (self.signum,)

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
    """From now on SIGINT and SIGTERM raise :class:`Interrupted` (main thread only).

    Not in a worker process being started (spawn imports main.py again, as ``__mp_main__``):
    there the terminal's Ctrl-C is ignored and SIGTERM ends it, as the pool expects of its
    workers, instead of a traceback from the middle of its start.
    """
    if _starting_worker():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        return
    for sig in SIGNALS:
        signal.signal(sig, _raise)


def _starting_worker() -> bool:
    # What multiprocessing itself asks (spawn._check_not_importing_main); not imported: no worker.
    process = sys.modules.get("multiprocessing.process")
    return bool(process is not None and getattr(process.current_process(), "_inheriting", False))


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


class held:  # noqa: N801 - used as ``with held() as hold:``
    """Within the block SIGINT and SIGTERM do not interrupt: :attr:`signum` is the first that
    arrived (0: none), to act on when the block's work is whole.

    It also sees a signal that a handler installed inside the block took (``with raising():``,
    the runner's stop at the end of a tick, which tells nobody when the tree finished in that
    tick anyway): the C-level handler writes every signal's number to the wakeup fd, whichever
    Python handler then runs. A signal the enclosing :class:`held` block noted before this one
    began counts here too (it is pending), and this block's signal counts for the enclosing one
    when it ends. Outside the main thread (where no handler can be installed) it only inherits.
    """

    def __init__(self) -> None:
        self._first = 0
        self._saved: dict[int, object] = {}
        self._fds: tuple[int, int] | None = None
        self._wakeup = -1

    def _note(self, signum: int, frame: FrameType | None = None) -> None:
        self._drain()  # a signal an inner handler took may have come first
        self._first = self._first or int(signum)

    @property
    def signum(self) -> int:
        """The first SIGINT or SIGTERM of the block so far (0: none)."""
        self._drain()
        return self._first

    def _drain(self) -> None:
        # Every signal is in the pipe, also those that _note took already: only the first counts.
        if self._fds is None:
            return
        with contextlib.suppress(BlockingIOError):
            while data := os.read(self._fds[0], 512):
                first = next((number for number in data if number in SIGNALS), 0)
                self._first = self._first or first

    def __enter__(self) -> held:
        self._note(pending())
        try:
            for sig in SIGNALS:
                self._saved[sig] = signal.signal(sig, self._note)
            self._fds = os.pipe()
            for fd in self._fds:
                os.set_blocking(fd, False)
            self._wakeup = signal.set_wakeup_fd(self._fds[1], warn_on_full_buffer=False)
        except ValueError:  # not the main thread: signals go to the main thread's handlers
            self._restore()
            return self
        except BaseException:
            self._restore()
            raise
        _HELD.append(self)
        return self

    def __exit__(self, *exc: object) -> None:
        if self not in _HELD:  # not the main thread's
            return
        self._drain()
        _HELD.remove(self)
        self._restore()
        if _HELD and self._first:
            _HELD[-1]._note(self._first)

    def _restore(self) -> None:
        if self._fds is not None:
            with contextlib.suppress(ValueError):  # ours was never set (not the main thread)
                signal.set_wakeup_fd(self._wakeup)
            for fd in self._fds:
                os.close(fd)
            self._fds = None
        for sig, handler in self._saved.items():
            signal.signal(sig, handler)  # type: ignore[arg-type]
        self._saved.clear()


#: The :class:`held` blocks open in the main thread now, innermost last.
_HELD: list[held] = []


def pending() -> int:
    """The signal the innermost open :class:`held` block noted (0: none, or no such block):
    whoever starts work inside one asks first."""
    return _HELD[-1].signum if _HELD else 0
