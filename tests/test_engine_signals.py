"""SIGINT and SIGTERM in every phase of ``python main.py --tree``: exit 130/143, a record, no traceback.

Each test starts ``main.py`` in a child process that pauses in one phase (a prelude wraps the
import, the loader or the robot's connect so that it prints ``PAUSED <phase>`` and sleeps), waits
for that line, signals, and bounds the wait for the exit generously.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from bt_gripper.engine.records import read_events

ROOT = Path(__file__).resolve().parent.parent
EXIT_WAIT_S = 20.0

PRELUDE = r"""
import importlib.abc, runpy, sys, time
phase, sys.argv = sys.argv[1], ["main.py", *sys.argv[2:]]

def pause(what):
    print("PAUSED " + what, flush=True)
    time.sleep(60)

if phase == "import":
    class Slow(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path, target=None):
            if name == "bt_gripper.cli":
                sys.meta_path.remove(self)
                pause("import")
            return None
    sys.meta_path.insert(0, Slow())
elif phase == "load":
    import bt_gripper.engine.loader as loader
    load = loader.TreeLoader.load
    def slow_load(self, name):
        pause("load")
        return load(self, name)
    loader.TreeLoader.load = slow_load
elif phase in ("connect", "close"):
    import bt_gripper.app as app
    make_robot = app.make_robot
    def make(cfg, now):
        robot = make_robot(cfg, now)
        connect, close = robot.connect, robot.close
        def slow_connect():
            connect()
            if phase == "connect":
                pause("connect")
        def slow_close():
            if phase == "close":
                pause("close")
            close()
        robot.connect, robot.close = slow_connect, slow_close
        return robot
    app.make_robot = make
runpy.run_path("main.py", run_name="__main__")
"""

TREE = """\
name: long
root:
  sequence:
    children:
      - wait: {seconds: 0.05}
      - set: {key: marker, value: true}
      - wait: {seconds: 1000}
"""


def start(tmp_path: Path, phase: str, *args: str) -> subprocess.Popen[str]:
    (tmp_path / "long.yaml").write_text(TREE, encoding="utf-8")
    cmd = [sys.executable, "-c", PRELUDE, phase, "--tree", str(tmp_path / "long.yaml"), *args]
    return subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_for_line(proc: subprocess.Popen[str], text: str) -> None:
    assert proc.stdout is not None
    for line in proc.stdout:
        if text in line:
            return
    err = proc.stderr.read() if proc.stderr else ""
    pytest.fail(f"the child ended before printing {text!r}: exit {proc.wait()}, {err}")


def finish(proc: subprocess.Popen[str], sig: int) -> tuple[int, str, float]:
    sent = time.monotonic()
    proc.send_signal(sig)
    try:
        _, err = proc.communicate(timeout=EXIT_WAIT_S)
    except subprocess.TimeoutExpired:
        proc.kill()
        pytest.fail(f"no exit {EXIT_WAIT_S} s after {signal.Signals(sig).name}")
    return proc.returncode, err, time.monotonic() - sent


def test_sigint_while_importing_exits_130_without_a_traceback(tmp_path: Path) -> None:
    proc = start(tmp_path, "import", "--no-record")
    wait_for_line(proc, "PAUSED import")
    code, err, _ = finish(proc, signal.SIGINT)
    assert code == 130
    assert "Traceback" not in err and "interrupted" in err


def test_sigterm_while_loading_exits_143_with_a_record(tmp_path: Path) -> None:
    record = tmp_path / "rec"
    proc = start(tmp_path, "load", "--record", str(record))
    wait_for_line(proc, "PAUSED load")
    code, err, _ = finish(proc, signal.SIGTERM)
    assert code == 143 and "Traceback" not in err
    summary = json.loads((record / "summary.json").read_text())
    assert summary["outcome"] == "interrupted" and summary["exit_code"] == 143
    assert "SIGTERM while loading" in summary["reason"]
    assert read_events(record)[-1]["kind"] == "end"


def test_sigint_while_connecting_safe_stops_and_records(tmp_path: Path) -> None:
    record = tmp_path / "rec"
    proc = start(tmp_path, "connect", "--record", str(record))
    wait_for_line(proc, "PAUSED connect")
    code, err, _ = finish(proc, signal.SIGINT)
    assert code == 130 and "Traceback" not in err
    kinds = [e["kind"] for e in read_events(record)]
    assert kinds[-2:] == ["safe_stop", "end"]
    summary = json.loads((record / "summary.json").read_text())
    assert summary["outcome"] == "interrupted" and summary["safe_stop"] is True
    assert "while connecting" in summary["reason"]


def test_sigint_while_closing_the_devices_exits_at_once_after_the_record(tmp_path: Path) -> None:
    record = tmp_path / "rec"
    (tmp_path / "short.yaml").write_text("name: short\nroot: {wait: {seconds: 0.05}}\n", encoding="utf-8")
    tree = str(tmp_path / "short.yaml")
    cmd = [sys.executable, "-c", PRELUDE, "close", "--tree", tree, "--record", str(record)]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    wait_for_line(proc, "PAUSED close")
    code, err, _ = finish(proc, signal.SIGINT)
    assert code == 130 and "Traceback" not in err and "while shutting down" in err
    assert json.loads((record / "summary.json").read_text())["outcome"] == "success"  # written before


def test_sigterm_while_ticking_halts_safe_stops_and_exits_143(tmp_path: Path) -> None:
    record = tmp_path / "rec"
    proc = start(tmp_path, "tick", "--record", str(record), "--realtime", "--max-seconds", "600")
    wait_for_line(proc, "bt-gripper: running")
    deadline = time.monotonic() + EXIT_WAIT_S
    while not any(e["kind"] == "bb" and e["key"] == "marker" for e in _events(record)):
        assert time.monotonic() < deadline and proc.poll() is None, "the tree never reached the marker"
        time.sleep(0.02)
    code, err, took_s = finish(proc, signal.SIGTERM)
    assert code == 143 and "Traceback" not in err
    summary = json.loads((record / "summary.json").read_text())
    assert summary["outcome"] == "interrupted" and summary["exit_code"] == 143
    events = read_events(record)
    assert [e["kind"] for e in events][-2:] == ["safe_stop", "end"]
    halted = [e for e in events if e["kind"] == "status" and e["new"] == "INVALID"]
    assert {"sequence/wait_3", "sequence"} <= {e["node"] for e in halted}
    assert took_s < EXIT_WAIT_S


def _events(record: Path) -> list[dict[str, object]]:
    try:
        return read_events(record)
    except (FileNotFoundError, json.JSONDecodeError):  # not written yet, or a line half written
        return []
