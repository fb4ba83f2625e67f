"""A fork server for the hostile-input suite: imports the project once, forks a child per case.

Started by :mod:`hostile` as ``python tests/_zygote.py``. Reads one JSON request per line on
stdin (``argv``, ``cwd``, ``stdin``, ``out``, ``err``, ``timeout_s``, ``mem_mib``); for each it
forks a child that runs ``main.py``'s entry point exactly as the process would (signal handlers
included) in ``cwd``, with stdin/stdout/stderr on files and its address space limited to what
it has now plus ``mem_mib``. Answers one JSON line: exit code, wall seconds, peak RSS, whether
it was killed at the timeout. The server itself is single-threaded, so forking it is safe.
"""

from __future__ import annotations

import contextlib
import json
import os
import resource
import select
import signal
import sys
import time
import traceback
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

import main as main_module  # noqa: E402  (main.py: installs its signal handlers, as a run does)
from bt_gripper import cli  # noqa: E402  (the imports every command needs, made once)


def _warm_up() -> None:
    """Import what most commands import, by running two of them once (output thrown away)."""
    import io

    import cv2  # noqa: F401

    import drivers.sim  # noqa: F401

    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        cli.main(["validate", "singulation", "card_insertion"])
        cli.main(["skills", "--format", "json"])


def _vm_bytes() -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmSize:"):
            return int(line.split()[1]) * 1024
    return 0


def _child(req: dict) -> None:  # never returns
    os.setpgid(0, 0)
    os.chdir(req["cwd"])
    stdin = os.open(req["stdin"], os.O_RDONLY) if req.get("stdin") else os.open(os.devnull, os.O_RDONLY)
    out = os.open(req["out"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    err = os.open(req["err"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    for fd, target in ((stdin, 0), (out, 1), (err, 2)):
        os.dup2(fd, target)
    limit = _vm_bytes() + int(req["mem_mib"]) * (1 << 20)
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    os.environ.update(req.get("env") or {})
    sys.argv = ["main.py", *req["argv"]]
    main_module.raise_on_signals()  # as at the start of main.py
    code = 1
    try:
        code = int(main_module._main() or 0)
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except MemoryError:
        traceback.print_exc()
        code = 120
    except BaseException:
        traceback.print_exc()
        code = 1
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        except Exception:
            pass
    os._exit(code)


def _serve(req: dict) -> dict:
    start = time.monotonic()
    pid = os.fork()
    if pid == 0:
        _child(req)
    fd = os.pidfd_open(pid)
    try:
        ready, _, _ = select.select([fd], [], [], float(req["timeout_s"]))
        timed_out = not ready
        if timed_out:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(pid, signal.SIGKILL)
        _, status, usage = os.wait4(pid, 0)
    finally:
        os.close(fd)
    with contextlib.suppress(ProcessLookupError, PermissionError):  # what the case left behind
        os.killpg(pid, signal.SIGKILL)
    code = os.waitstatus_to_exitcode(status)
    return {"code": code, "seconds": time.monotonic() - start, "max_rss_kib": usage.ru_maxrss,
            "timed_out": timed_out}


def main() -> None:
    _warm_up()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    sys.stdout.write("ready\n")
    sys.stdout.flush()
    for line in sys.stdin:
        if not line.strip():
            continue
        reply = _serve(json.loads(line))
        sys.stdout.write(json.dumps(reply) + "\n")
        sys.stdout.flush()


if __name__ == "__main__":
    main()
