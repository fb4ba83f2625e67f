"""The hostile-input suite's harness: run a command as its own process, bounded, and judge it.

``cli(tmp_path, *argv)`` runs ``main.py ARGV`` in a child process of a fork server
(``tests/_zygote.py``, one per test worker, which imports the project once) with its address
space limited to what it had plus 1 GiB and a wall-clock limit, and returns an
:class:`Outcome`. :func:`refused` asserts what every hostile case must give: the exit status
(2 by default), no traceback, exactly one error line that names its place
(``FILE:LINE:COL: error: ...`` or ``PLACE: error: ...``), within 5 s and 1 GiB.
"""

from __future__ import annotations

import atexit
import json
import os
import re
import subprocess
import sys
import threading
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MAX_SECONDS = 5.0
MAX_MIB = 1024
_COUNT = re.compile(r"^\d+ error\(s\)$")
ERROR_LINE = re.compile(r"^(?P<place>\S.*?)(?::(?P<line>\d+):(?P<col>\d+))?: error: (?P<message>\S.*)$")


@dataclass
class Outcome:
    """How one command ended."""

    argv: list[str]
    code: int
    out: str
    err: str
    seconds: float
    max_rss_mib: float
    timed_out: bool

    def describe(self) -> str:
        return (f"main.py {' '.join(self.argv)[:300]}\n  exit {self.code} in {self.seconds:.2f} s, "
                f"{self.max_rss_mib:.0f} MiB{' (killed at the timeout)' if self.timed_out else ''}\n"
                f"  stdout: {self.out[-1500:]!r}\n  stderr: {self.err[-3000:]!r}")

    @property
    def error_lines(self) -> list[str]:
        """Standard error's lines, without ``validate``'s closing count (``1 error(s)``)."""
        return [line for line in self.err.splitlines() if line.strip() and not _COUNT.match(line)]


class _Zygote:
    def __init__(self) -> None:
        env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MPLBACKEND="Agg",
                   PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen([sys.executable, str(ROOT / "tests" / "_zygote.py")],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env,
                                     cwd=ROOT)
        assert self.proc.stdout is not None and self.proc.stdout.readline().strip() == "ready"
        self.lock = threading.Lock()
        atexit.register(self.close)

    def run(self, request: dict) -> dict:
        assert self.proc.stdin is not None and self.proc.stdout is not None
        with self.lock:
            self.proc.stdin.write(json.dumps(request) + "\n")
            self.proc.stdin.flush()
            return json.loads(self.proc.stdout.readline())

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


_ZYGOTE: list[_Zygote] = []


def cli(cwd: Path, *argv: str, stdin: str | bytes | None = None, timeout_s: float = 30.0,
        mem_mib: int = MAX_MIB, env: dict[str, str] | None = None) -> Outcome:
    """Runs ``main.py ARGV`` in ``cwd`` as a child of the fork server, bounded in time and memory."""
    if not _ZYGOTE:
        _ZYGOTE.append(_Zygote())
    io_dir = cwd / ".hostile-io"
    io_dir.mkdir(exist_ok=True)
    stdin_path = None
    if stdin is not None:
        stdin_path = io_dir / "stdin"
        stdin_path.write_bytes(stdin.encode() if isinstance(stdin, str) else stdin)
    request = {"argv": list(argv), "cwd": str(cwd), "stdin": str(stdin_path) if stdin_path else None,
               "out": str(io_dir / "stdout"), "err": str(io_dir / "stderr"), "timeout_s": timeout_s,
               "mem_mib": mem_mib, "env": env or {}}
    reply = _ZYGOTE[0].run(request)
    read = lambda name: (io_dir / name).read_bytes().decode("utf-8", "replace")  # noqa: E731
    return Outcome(list(argv), reply["code"], read("stdout"), read("stderr"), reply["seconds"],
                   reply["max_rss_kib"] / 1024, reply["timed_out"])


def refused(outcome: Outcome, *, code: int = 2, place: str | None = None, contains: str | None = None,
            max_s: float = MAX_SECONDS, max_mib: float = MAX_MIB) -> re.Match[str]:
    """Asserts a hostile case's answer: ``code``, one located error line (at ``place``, holding
    ``contains``), no traceback, within ``max_s`` seconds and ``max_mib`` MiB. Returns the line's
    match (``place``, ``line``, ``col``, ``message``)."""
    what = outcome.describe()
    assert not outcome.timed_out, what
    assert "Traceback" not in outcome.err and "Traceback" not in outcome.out, what
    assert outcome.code == code, what
    lines = outcome.error_lines
    assert len(lines) == 1, f"expected one error line, got {len(lines)}\n{what}"
    match = ERROR_LINE.match(lines[0])
    assert match is not None, f"not a located error line: {lines[0]!r}\n{what}"
    if place is not None:
        assert match["place"] == place or match["place"].endswith("/" + place), what
    if contains is not None:
        assert contains in match["message"], what
    assert outcome.seconds < max_s, what
    assert outcome.max_rss_mib < max_mib, what
    return match
