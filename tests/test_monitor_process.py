"""The monitor's server in its own process: the hand-over, the controls across the process
boundary, a server that dies, start-up errors, and no server process left behind."""

from __future__ import annotations

import asyncio
import http.client
import json
import logging
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from bt_gripper.engine.loader import TreeLoader
from bt_gripper.engine.records import Recorder
from bt_gripper.engine.registry import Registry
from bt_gripper.engine.runner import Runner
from bt_gripper.monitor import RunHooks, server_available
from bt_gripper.monitor import process as proc_mod
from bt_gripper.monitor.adapter import NodeInfo, Robot, TickSnapshot
from bt_gripper.monitor.link import encode, receive
from bt_gripper.monitor.process import Handover

ROOT = Path(__file__).resolve().parent.parent
DT = 1.0 / 60.0
WAIT_TREE = "name: w\nrate_hz: 60\nroot:\n  sequence:\n    children:\n      - wait: {seconds: 100000}\n"
needs_server = pytest.mark.skipif(
    not server_available(), reason="needs the monitor extra: pip install -e '.[monitor]'"
)
linux_only = pytest.mark.skipif(not Path("/proc/self/stat").is_file(), reason="reads /proc")


def _until(predicate: Any, timeout_s: float = 20.0, what: str = "it") -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.005)


def _snap(tick: int, **kw: Any) -> TickSnapshot:
    fields: dict[str, Any] = {
        "statuses": [],
        "feedback": [],
        "blackboard": {},
        "events": [{"tick": tick, "kind": "bb", "key": "k", "value": tick}],
        "robot": Robot(float(tick)),
    }
    fields.update(kw)
    return TickSnapshot(tick=tick, t=tick * DT, compute_s=1e-4, overruns=0, **fields)


class _StalledPipe:
    """A pipe whose reader does not read until released: every write blocks."""

    def __init__(self) -> None:
        self.writing = threading.Event()
        self.release = threading.Event()
        self.parts: list[bytes] = []

    def send_bytes(self, part: Any) -> None:
        self.writing.set()
        self.release.wait()
        self.parts.append(bytes(part))


class _Reader:
    """Reads messages back from the parts a :class:`_StalledPipe` got."""

    def __init__(self, parts: list[bytes]) -> None:
        self.parts = list(parts)

    def recv_bytes(self) -> bytes:
        return self.parts.pop(0)


def _messages(parts: list[bytes]) -> list[Any]:
    reader = _Reader(parts)
    out = []
    while reader.parts:
        out.append(receive(reader))
    return out


def test_a_stalled_server_costs_dropped_batches_counted_never_a_blocked_tick() -> None:
    pipe = _StalledPipe()
    handover = Handover(pipe, ticks_per_push=5, max_pending=3)
    handover(_snap(0))
    for tick in range(1, 5):
        handover(_snap(tick))
    assert pipe.writing.wait(30)  # the feeder is stuck writing the first batch
    # the tick thread never waits for the pipe: these return while the pipe is still stalled
    # (had one waited, this test would hang here, since only it releases the pipe)
    for tick in range(5, 100):
        handover(_snap(tick))
    # one batch being written, three queued; the other 16 batches dropped and counted
    assert handover.batches_sent == 4 and handover.dropped_ticks == 80
    pipe.release.set()
    _until(lambda: handover._queue.qsize() == 0, what="the queue to drain")
    for tick in range(100, 110):  # the server reads again: nothing more is dropped
        handover(_snap(tick))
    handover.stop(5)
    batches = _messages(pipe.parts)
    ticks = [w[0] for b in batches for w in b[2]]
    assert ticks == sorted(ticks) and len(set(ticks)) == len(ticks)  # in order, no repeats
    assert len(ticks) + handover.dropped_ticks == 110
    assert ticks[:20] == list(range(20)) and ticks[-10:] == list(range(100, 110))
    assert [b[1] for b in batches] == [0, 0, 0, 0, 80, 80]  # each batch: ticks dropped before it
    # every snapshot keeps its events and readings
    assert [w[6][0]["value"] for b in batches for w in b[2]] == ticks
    assert [w[7].width_mm for b in batches for w in b[2]] == [float(t) for t in ticks]


def test_a_batch_carries_the_newest_frame_and_big_arrays_only_when_they_change() -> None:
    class Pipe:
        def __init__(self) -> None:
            self.parts: list[bytes] = []

        def send_bytes(self, part: Any) -> None:
            self.parts.append(bytes(part))

    class Frame:
        def __init__(self, n: int) -> None:
            self.image = np.full((240, 320, 3), n, np.uint8)
            self.frame_number = n

    reference = np.ones((240, 320, 3), np.float32)
    pipe = Pipe()
    handover = Handover(pipe, ticks_per_push=3)
    for tick in range(9):
        bb = {"/tactile.reference": reference, "/grasp.width_mm": 30.0 - tick}
        if tick == 6:
            reference = reference * 2  # a new reference: sent again
            bb["/tactile.reference"] = reference
        handover(_snap(tick, blackboard=bb, frame=Frame(tick) if tick in (0, 1, 4) else None))
    handover.stop(5)
    first, second, third = _messages(pipe.parts)
    assert first[5][0] == 1 and first[5][2] == 1 and (first[5][3] == 1).all()  # the newest frame
    assert second[5][0] == 4 and third[5] is None
    assert "/tactile.reference" in first[3] and first[4] == []
    assert "/tactile.reference" not in second[3] and second[4] == ["/tactile.reference"]
    assert (third[3]["/tactile.reference"] == 2).all() and third[3]["/grasp.width_mm"] == 22.0


def test_the_server_folds_batches_into_the_page_state(tmp_path: Path) -> None:
    from bt_gripper.monitor.server import MonitorServer
    from bt_gripper.monitor.state import MonitorData

    class Pipe:
        def __init__(self) -> None:
            self.parts: list[bytes] = []

        def send_bytes(self, part: Any) -> None:
            self.parts.append(bytes(part))

    pipe = Pipe()
    handover = Handover(pipe, ticks_per_push=4)
    reference = np.zeros((240, 320, 3), np.float32)
    for tick in range(10):
        handover(_snap(tick, blackboard={"/tactile.reference": reference, "/x": tick}))
    handover.push()
    handover.stop(5)
    server = MonitorServer(MonitorData("t", 60.0, [NodeInfo("r", "r", "wait", 0, None)], {}), port=0)
    for message in _messages(pipe.parts):
        server.feed(message)
    server._fold()
    state = server.state
    assert [round(row[0] / DT) for row in state.series] == list(range(10))
    assert state.tick == 9 and state.blackboard["x"] == 9
    assert state.blackboard["tactile.reference"].shape == (240, 320, 3)  # resolved from the first batch


def _runner(text: str = WAIT_TREE) -> Runner:
    tree = TreeLoader(Registry(), {}).load_text(text)
    return Runner(tree, recorder=Recorder())


def _post(port: int, action: str, token: str) -> tuple[int, dict[str, Any]]:
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
    body = json.dumps({"action": action, "token": token})
    conn.request("POST", "/api/control", body, {"Content-Type": "application/json"})
    resp = conn.getresponse()
    return resp.status, json.loads(resp.read())


def _page_states(
    port: int, until: Any, timeout_s: float = 30.0, got: list[dict[str, Any]] | None = None
) -> list[dict[str, Any]]:
    """What a page receives (every message, also appended to ``got``) until ``until(message)``."""
    import websockets

    async def read() -> list[dict[str, Any]]:
        out = [] if got is None else got
        deadline = time.monotonic() + timeout_s
        async with websockets.connect(f"ws://127.0.0.1:{port}/ws", max_size=None) as ws:
            while True:
                left_s = deadline - time.monotonic()
                assert left_s > 0, f"the page did not get what it waited for; last: {out[-1:]}"
                m = json.loads(await asyncio.wait_for(ws.recv(), left_s))
                out.append(m)
                if until(m):
                    return out

    return asyncio.run(read())


def _ended(m: dict[str, Any]) -> bool:  # the log of the run's last push (after its series)
    return m["type"] == "log" and any(e["kind"] == "end" for e in m["items"])


@needs_server
@pytest.mark.parametrize("speed", [None, 1.0])
def test_across_the_process_boundary_every_tick_reaches_the_page_in_order_or_is_counted(
    speed: float | None, tmp_path: Path
) -> None:
    # unpaced, 121 ticks take a few ms and batches may find the server behind (dropped,
    # counted); paced at real time (2 s), normally none is dropped
    runner = _runner("name: w\nrate_hz: 60\nroot:\n  wait: {seconds: 2}\n")
    with open(os.devnull, "w") as quiet:
        hooks = RunHooks(runner.recorder, None, {}, runner.tree, monitor_port=0, speed=speed, out=quiet)
    got: list[dict[str, Any]] = []
    reader = threading.Thread(target=lambda: _page_states(hooks.server.port, _ended, got=got), daemon=True)
    reader.start()
    _until(lambda: got, what="the page's hello")
    try:
        result = runner.run(on_tick=hooks.on_tick)
    finally:
        hooks.close()
    reader.join(20)
    assert result.outcome == "success" and runner.ticks == 121
    rows = [r for m in got if m["type"] == "series" for r in m["rows"]]
    ticks = [round(r[0] / DT) for r in rows]
    assert ticks == sorted(ticks) and len(set(ticks)) == len(ticks)
    assert len(ticks) + hooks.server.dropped_ticks == 121
    assert ticks[-1] == 120  # the last ticks are always sent
    ended = [m for m in got if m["type"] == "state"][-1]
    assert ended["ended"] and ended["outcome"] == "success"  # the run's end reached the page
    assert not hooks.server.process.is_alive() and hooks.server.process.exitcode == 0


@needs_server
def test_controls_work_across_the_process_boundary() -> None:
    runner = _runner()
    with open(os.devnull, "w") as quiet:
        hooks = RunHooks(
            runner.recorder, None, {}, runner.tree, monitor_port=0, speed=None, start_paused=True, out=quiet
        )
    port, gate, token = hooks.server.port, hooks.gate, hooks.server.token
    done: list[Any] = []
    thread = threading.Thread(target=lambda: done.append(runner.run(on_tick=hooks.on_tick)), daemon=True)
    thread.start()
    try:
        _until(lambda: gate.blocked, what="the run to be held")
        assert runner.ticks == 1 and runner.clock.now() == 0.0
        # the page sees the held tick and that the run is paused
        held = _page_states(port, lambda m: m["type"] == "state" and m["tick"] == 0)[-1]
        assert held["paused"] is True and held["held"] is True
        for k in (1, 2, 3):
            assert _post(port, "step", token) == (200, {"ok": True, "paused": True})
            _until(lambda k=k: gate.blocked and runner.ticks == k + 1, what="one tick")
            time.sleep(0.1)
            assert runner.ticks == k + 1 and runner.clock.now() == pytest.approx(k * DT, abs=1e-12)
        shown = _page_states(port, lambda m: m["type"] == "state" and m["tick"] == 3 and m["held"])[-1]
        assert shown["t"] == pytest.approx(3 * DT) and shown["paused"] is True
        assert _post(port, "continue", token) == (200, {"ok": True, "paused": False})
        _until(lambda: runner.ticks > 100, what="ticks after continue")
        running = _page_states(port, lambda m: m["type"] == "state" and m["tick"] > 50)[-1]
        assert running["paused"] is False and running["held"] is False
        assert _post(port, "pause", token)[0] == 200
        _until(lambda: gate.blocked, what="the pause")
        assert _post(port, "jump", token)[0] == 400
        assert _post(port, "halt", token)[0] == 200
        thread.join(10)
    finally:
        hooks.close()
    assert done[0].outcome == "interrupted" and runner.stop_reason == "interrupted from the monitor (halt)"


@needs_server
def test_a_killed_server_never_stops_the_run_even_while_it_holds_it(caplog: Any) -> None:
    runner = _runner("name: w\nrate_hz: 60\nroot:\n  wait: {seconds: 1}\n")
    with open(os.devnull, "w") as quiet:
        hooks = RunHooks(
            runner.recorder, None, {}, runner.tree, monitor_port=0, speed=None, start_paused=True, out=quiet
        )
    done: list[Any] = []
    thread = threading.Thread(target=lambda: done.append(runner.run(on_tick=hooks.on_tick)), daemon=True)
    caplog.set_level(logging.WARNING)
    thread.start()
    _until(lambda: hooks.gate.blocked, what="the run to be held")
    os.kill(hooks.server.process.pid, signal.SIGKILL)
    thread.join(20)  # the gate lets go: nobody can press continue any more
    waits: list[Any] = []
    hooks.server._flushed.wait = lambda *a: waits.append(a)  # type: ignore[method-assign]
    hooks.close()
    assert waits == []  # no waiting for a page of a dead server
    assert done and done[0].outcome == "success" and runner.ticks == 61
    assert hooks.server.dropped_ticks > 0  # the ticks after its death went nowhere, counted
    gone = [r for r in caplog.records if "server process is gone" in r.getMessage()]
    assert len(gone) == 1


@needs_server
@linux_only
def test_start_up_errors_are_located_and_leave_no_process(capsys: Any) -> None:
    from bt_gripper.cli import main

    before = set(_children(os.getpid()))
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        assert main(["--tree", "singulation", "--max-seconds", "1", "--monitor", str(port)]) == 2
    err = capsys.readouterr().err
    assert err == f"--monitor: error: cannot listen on 127.0.0.1:{port}: Address already in use\n"
    # an address that is not this machine's
    argv = ["--tree", "singulation", "--max-seconds", "1", "--monitor", "0", "--monitor-host", "192.0.2.1"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("--monitor-host: error: cannot listen on 192.0.2.1: not an address of this machine")
    time.sleep(0.2)
    assert set(_children(os.getpid())) <= before


@needs_server
def test_a_server_that_cannot_listen_says_so_through_the_pipe_and_prints_nothing(capfd: Any) -> None:
    # the run checks the address first; here the port is taken after that check (a race): the
    # server process itself finds it busy, reports it and ends with status 2, in silence
    from bt_gripper.monitor.control import Gate
    from bt_gripper.monitor.link import BindError
    from bt_gripper.monitor.process import ServerProcess
    from bt_gripper.monitor.state import MonitorData

    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        server = ServerProcess(MonitorData("t", 60.0, [], {}), host="127.0.0.1", port=port, gate=Gate())
        with pytest.raises(BindError) as refused:
            server.start()
    assert refused.value.option == "--monitor" and "Address already in use" in str(refused.value)
    assert server.process.exitcode == 2  # it ended by itself (terminated: -15)
    out, err = capfd.readouterr()
    assert (out, err) == ("", "")  # no traceback, no line of its own


SLOW_TO_END = """
import atexit, time

from bt_gripper.monitor import process as proc_mod
from bt_gripper.monitor import server as server_mod

if __name__ == "__mp_main__":  # the spawned server imports this module too: it ends slowly
    close = server_mod.MonitorServer.close

    def slow_close(self):
        time.sleep(1.0)
        close(self)

    server_mod.MonitorServer.close = slow_close
    atexit.register(time.sleep, 30)  # a teardown as long as that of a niced, starved process

if __name__ == "__main__":
    from bt_gripper.monitor.control import Gate
    from bt_gripper.monitor.state import MonitorData

    proc_mod.JOIN_TIMEOUT_S = 3.0
    send_parts = proc_mod.send_parts

    def slow_feeder(conn, parts):
        time.sleep(2.7)  # the batches queued before the close took that long to write
        send_parts(conn, parts)

    proc_mod.send_parts = slow_feeder
    server = proc_mod.ServerProcess(MonitorData("t", 60.0, [], {}), host="127.0.0.1", port=0, gate=Gate())
    server.start()
    server.close()
    print("exit", server.process.exitcode, flush=True)
"""


@needs_server
def test_a_server_told_to_end_late_and_slow_to_tear_down_still_ends_by_itself(tmp_path: Path) -> None:
    # On a loaded machine the feeder's flush and the niced server's teardown take seconds: it
    # gets its own time once told, and ends without the teardown (not terminated, -15).
    script = tmp_path / "slow_to_end.py"
    script.write_text(SLOW_TO_END)
    done = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=120, cwd=tmp_path, env=_HERE
    )
    assert done.stdout == "exit 0\n" and done.stderr == "", done.stderr


TERMINATED = """
from bt_gripper.interrupts import raise_on_signals

raise_on_signals()  # as main.py does at import; the spawned server imports this module too

if __name__ == "__main__":
    from bt_gripper.monitor.control import Gate
    from bt_gripper.monitor.process import ServerProcess
    from bt_gripper.monitor.state import MonitorData

    server = ServerProcess(MonitorData("t", 60.0, [], {}), host="127.0.0.1", port=0, gate=Gate())
    server.start()
    server._closing = True
    server._kill()  # what close() does to a server that does not end when asked
    print("exit", server.process.exitcode, flush=True)
"""


@needs_server
def test_a_terminated_server_process_ends_in_silence(tmp_path: Path) -> None:
    script = tmp_path / "terminated.py"
    script.write_text(TERMINATED)
    done = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=120, cwd=tmp_path, env=_HERE
    )
    assert done.stdout == f"exit {-signal.SIGTERM}\n" and done.stderr == "", done.stderr


# -- no server process left behind ------------------------------------------------------------
def _children(pid: int) -> list[int]:
    """Live (not zombie) server processes whose parent is ``pid`` (multiprocessing's resource
    tracker, also a child, is not one)."""
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2 :].split()
        if int(fields[1]) == pid and fields[0] != "Z":
            try:
                cmdline = (entry / "cmdline").read_bytes()
            except OSError:
                continue
            if b"spawn_main" in cmdline:
                out.append(int(entry.name))
    return out


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat[stat.rindex(")") + 2] != "Z"


def _start_run(tmp_path: Path, *args: str, **popen: Any) -> tuple[subprocess.Popen[str], int]:
    """main.py with the monitor; returns it and its server process's pid once it serves."""
    proc = subprocess.Popen(
        [sys.executable, str(ROOT / "main.py"), "--tree", "singulation", "--monitor", "0", *args],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
        **popen,
    )
    assert proc.stdout is not None
    for _ in range(20):
        line = proc.stdout.readline()
        if re.match(r"bt-gripper: running", line):
            break
    else:
        proc.kill()
        raise AssertionError("the run did not start")
    children = _children(proc.pid)
    assert len(children) == 1, children
    return proc, children[0]


@needs_server
@linux_only
def test_no_server_process_after_the_run_ends(tmp_path: Path) -> None:
    proc, server = _start_run(tmp_path, "--max-seconds", "1")
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode in (0, 1), out
    _until(lambda: not _alive(server), 5, "the server process to end")


@needs_server
@linux_only
@pytest.mark.parametrize(("how", "code"), [("SIGTERM", 143), ("SIGINT to the group", 130)])
def test_no_server_process_after_a_signal(tmp_path: Path, how: str, code: int) -> None:
    proc, server = _start_run(tmp_path, "--max-seconds", "1000", start_new_session=True)
    time.sleep(0.5)
    if how == "SIGTERM":
        proc.send_signal(signal.SIGTERM)
    else:  # Ctrl-C in a terminal reaches the run and its server alike
        os.killpg(proc.pid, signal.SIGINT)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == code, out
    assert "INTERRUPTED" in out
    _until(lambda: not _alive(server), 5, "the server process to end")


_HERE = {**os.environ, "PYTHONPATH": str(ROOT)}  # a script elsewhere imports this checkout's code

CRASH = """
import os, sys
from bt_gripper.engine.loader import TreeLoader
from bt_gripper.engine.records import Recorder
from bt_gripper.engine.registry import Registry
from bt_gripper.engine.runner import Runner
from bt_gripper.monitor import RunHooks

if __name__ == "__main__":  # the server is spawned: it imports this module (as __mp_main__)
    tree = TreeLoader(Registry(), {}).load_text("name: w\\nroot:\\n  wait: {seconds: 1000}\\n")
    runner = Runner(tree, recorder=Recorder())
    hooks = RunHooks(runner.recorder, None, {}, tree, monitor_port=0, speed=None)
    print("server", hooks.server.process.pid, flush=True)
    runner.setup()
    for _ in range(30):
        runner.step()
        hooks.on_tick(runner)
    if sys.argv[1] == "kill":
        os.kill(os.getpid(), 9)
    raise RuntimeError("the run crashed")  # no hooks.close(): nothing cleans up
"""


@needs_server
@linux_only
@pytest.mark.parametrize("how", ["exception", "kill"])
def test_no_server_process_after_a_crash_of_the_run(tmp_path: Path, how: str) -> None:
    script = tmp_path / "crash.py"
    script.write_text(CRASH)
    done = subprocess.run(
        [sys.executable, str(script), how],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
        env=_HERE,
    )
    assert done.returncode != 0
    match = re.search(r"server (\d+)", done.stdout)
    assert match, done.stdout + done.stderr
    _until(lambda: not _alive(int(match.group(1))), 10, "the server process to end")


def test_encode_sends_frames_out_of_band() -> None:
    image = np.arange(240 * 320 * 3, dtype=np.uint8).reshape(240, 320, 3)
    parts = encode(("batch", 0, [], {}, [], (1, 0.1, 7, image)))
    assert len(parts) == 2 and len(parts[0]) < 1000 and parts[1].nbytes == image.nbytes
    assert proc_mod.MAX_PENDING >= 2


@needs_server
def test_with_the_step_prompt_every_tick_is_sent_before_the_prompt_waits() -> None:
    runner = _runner("name: w\nrate_hz: 60\nroot:\n  wait: {seconds: 0.2}\n")
    waiting: list[int] = []

    def prompt(r: Any) -> None:  # stands in for --step's terminal prompt
        waiting.append(len(hooks.server.handover._snaps))

    with open(os.devnull, "w") as quiet:
        hooks = RunHooks(
            runner.recorder, None, {}, runner.tree, monitor_port=0, speed=None, then=prompt, out=quiet
        )
    try:
        assert runner.run(on_tick=hooks.on_tick).outcome == "success"
    finally:
        hooks.close()
    handover = hooks.server.handover
    assert waiting == [0] * runner.ticks  # nothing left waiting in the run's process
    assert handover.batches_sent + handover.dropped_ticks == runner.ticks  # a batch per tick


@needs_server
def test_the_page_gets_uncompressed_messages() -> None:
    """permessage-deflate is declined: a page inflating every push (JPEGs in base64 that do not
    compress) competed with the ticks for a core; measured in bench/engine.py."""
    import websockets

    runner = _runner()
    with open(os.devnull, "w") as quiet:
        hooks = RunHooks(runner.recorder, None, {}, runner.tree, monitor_port=0, speed=None, out=quiet)

    async def extensions() -> tuple[str | None, str]:
        # the client offers permessage-deflate, as browsers do
        async with websockets.connect(f"ws://127.0.0.1:{hooks.server.port}/ws") as ws:
            return ws.response.headers.get("Sec-WebSocket-Extensions"), json.loads(await ws.recv())["type"]

    try:
        assert asyncio.run(extensions()) == (None, "hello")
    finally:
        hooks.close()
