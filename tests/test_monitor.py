"""The monitor without a browser: controls on the virtual clock, no effect on the run, the
record's extras, the state the page shows, the server's token."""

from __future__ import annotations

import asyncio
import csv
import itertools
import json
import math
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from bt_gripper.engine.loader import TreeLoader
from bt_gripper.engine.records import Recorder
from bt_gripper.engine.registry import Registry
from bt_gripper.engine.runner import Runner
from bt_gripper.monitor import PausableWallClock, RunHooks, server_available
from bt_gripper.monitor.control import Gate
from bt_gripper.monitor.state import RunState

DT = 1.0 / 60.0
WAIT_TREE = "name: w\nrate_hz: 60\nroot:\n  sequence:\n    children:\n      - wait: {seconds: 100000}\n"


def _until(predicate: Any, timeout_s: float = 30.0) -> None:  # a bound for failures; never reached
    deadline = time.monotonic() + timeout_s
    while not predicate():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.005)


def _runner(text: str = WAIT_TREE) -> Runner:
    tree = TreeLoader(Registry(), {}).load_text(text)
    return Runner(tree, recorder=Recorder())


def test_pause_holds_the_tree_clock_and_one_tick_moves_it_by_exactly_one_tick() -> None:
    runner = _runner()
    gate = Gate(start_paused=True, speed=None)
    done: list[Any] = []
    thread = threading.Thread(target=lambda: done.append(runner.run(on_tick=gate.after_tick)), daemon=True)
    thread.start()
    _until(lambda: gate.blocked)
    assert runner.ticks == 1 and runner.clock.now() == 0.0  # held after the first tick
    time.sleep(0.1)
    assert runner.ticks == 1 and runner.clock.now() == 0.0
    for k in (1, 2, 3):
        gate.command("step")
        _until(lambda k=k: gate.blocked and runner.ticks == k + 1)
        assert runner.clock.now() == pytest.approx(k * DT, abs=1e-12)
        time.sleep(0.05)
        assert runner.ticks == k + 1  # exactly one tick per step
    gate.command("continue")
    _until(lambda: runner.ticks > 60)
    gate.command("halt")
    thread.join(5)
    result = done[0]
    assert result.outcome == "interrupted" and result.exit_code == 130
    assert runner.stop_reason == "interrupted from the monitor (halt)"


def test_pause_then_continue_does_not_burst_and_pacing_follows_real_time() -> None:
    # only lower bounds on wall time and bounds measured against it: a busy machine runs slower,
    # never faster, so nothing here depends on the machine being idle
    runner = _runner()
    gate = Gate(speed=1.0)
    thread = threading.Thread(target=lambda: runner.run(on_tick=gate.after_tick), daemon=True)
    t0 = time.perf_counter()
    thread.start()
    _until(lambda: runner.ticks >= 15)  # a quarter second of tree time takes at least that long
    assert time.perf_counter() - t0 > 0.2
    gate.command("pause")
    _until(lambda: gate.blocked)
    held = runner.ticks
    time.sleep(0.3)
    assert runner.ticks == held
    resumed = time.perf_counter()
    gate.command("continue")
    time.sleep(0.1)
    ticks, wall_s = runner.ticks - held, time.perf_counter() - resumed
    # re-anchored after the pause: no catching up on its 18 ticks (a tick more either side)
    assert ticks <= wall_s * 60 + 2
    gate.command("halt")
    thread.join(30)


def test_pausable_wall_clock_leaves_the_pause_out(monkeypatch) -> None:
    from types import SimpleNamespace

    from bt_gripper.engine import clock as engine_clock
    from bt_gripper.monitor import control

    wall = [100.0]
    virtual = SimpleNamespace(monotonic=lambda: wall[0])  # wall time moves only when told to
    monkeypatch.setattr(control, "time", virtual)
    monkeypatch.setattr(engine_clock, "time", virtual)
    clock = PausableWallClock()
    wall[0] += 0.02
    clock.pause()
    a = clock.now()
    assert a == pytest.approx(0.02)
    wall[0] += 5.0
    assert clock.now() == a
    clock.resume()
    assert clock.now() == pytest.approx(a)
    wall[0] += 0.5
    assert clock.now() == pytest.approx(a + 0.5)


def test_unknown_control_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown action"):
        Gate().command("jump")


def _singulation(tmp_path: Path, name: str, **hooks: Any) -> list[dict[str, Any]]:
    from bt_gripper.cli import main

    run_dir = tmp_path / name
    argv = ["--tree", "singulation", "--record", str(run_dir), "--max-seconds", "12", "--seed", "5"]
    if hooks.get("monitor"):
        argv += ["--monitor", "0"]
    main(argv)
    return [json.loads(line) for line in (run_dir / "events.jsonl").read_text().splitlines()]


@pytest.mark.skipif(not server_available(), reason="needs the monitor extra: pip install -e '.[monitor]'")
def test_a_monitored_run_records_exactly_what_an_unmonitored_one_does(tmp_path: Path, monkeypatch) -> None:
    # pacing off, so that the test takes no real time; the taps and the server stay on
    monkeypatch.setitem(RunHooks.__init__.__kwdefaults__, "speed", None)
    plain = _singulation(tmp_path, "plain")
    watched = _singulation(tmp_path, "watched", monitor=True)
    assert watched == plain
    rows = list(csv.DictReader((tmp_path / "watched" / "ticks.csv").open()))
    assert len(rows) == 721 and float(rows[-1]["t"]) == pytest.approx(12.0)


def test_record_frames_are_decimated_and_bounded(tmp_path: Path) -> None:
    from bt_gripper.cli import main
    from bt_gripper.monitor import recording

    assert main(["--tree", "singulation", "--record", str(tmp_path / "r"), "--max-seconds", "12"]) in (0, 1)
    frames = recording.read_frames(tmp_path / "r")
    assert len(frames) > 20
    gaps = [b.t - a.t for a, b in itertools.pairwise(frames)]
    assert min(gaps) >= 1 / recording.FRAME_RATE_HZ - 1e-6  # at most 5 Hz
    assert all(f.image.is_file() for f in frames)
    assert (tmp_path / "r" / "tactile" / "reference.png").is_file()
    # with contact, the mask was measured on the writer thread and saved beside the frame
    touching = [f for f in frames if f.area_px and f.area_px > 1000]
    assert touching and touching[-1].mask is not None and touching[-1].mask.is_file()


def test_record_frames_stop_at_the_bound(tmp_path: Path, monkeypatch) -> None:
    from bt_gripper.cli import main
    from bt_gripper.monitor import recording

    monkeypatch.setattr(recording, "MAX_FRAMES", 5)
    main(["--tree", "singulation", "--record", str(tmp_path / "r"), "--max-seconds", "10"])
    assert len(recording.read_frames(tmp_path / "r")) == 5


def test_state_logs_faults_refusals_halts_and_the_end() -> None:
    from bt_gripper.monitor.adapter import NodeInfo

    nodes = [
        NodeInfo("r", "r", "sequence", 0, None),
        NodeInfo("r/g", "g", "skill", 1, "r", "mpc_grasp", "grasp.c_desired", "grasp.contact_area"),
    ]
    state = RunState(nodes)
    state.apply_events(
        [
            {"tick": 1, "t": 0.1, "kind": "status", "node": "r/g", "old": "INVALID", "new": "RUNNING"},
            {
                "tick": 1,
                "t": 0.1,
                "kind": "command",
                "device": "gripper",
                "op": "move",
                "args": {"width_mm": 20.0},
            },
            {
                "tick": 2,
                "t": 0.2,
                "kind": "refused",
                "device": "arm",
                "op": "move_linear",
                "limit": "z",
                "value": -5,
                "allowed": "[0, 500]",
            },
            {
                "tick": 3,
                "t": 0.3,
                "kind": "fault",
                "device": "gripper",
                "fault": "link_drop",
                "detail": "lost",
            },
            {"tick": 3, "t": 0.3, "kind": "status", "node": "r/g", "old": "RUNNING", "new": "INVALID"},
            {"tick": 3, "t": 0.3, "kind": "something_new", "x": 1},
            {"tick": 3, "kind": "status"},  # malformed: skipped
            {"tick": 3, "t": 0.3, "kind": "end", "outcome": "device_fault", "reason": "gripper lost"},
        ]
    )
    kinds = [e.kind for e in state.log]
    assert kinds == ["refused", "fault", "halt", "end"]
    assert "arm.move_linear refused" in state.log[0].text and state.ended and state.outcome == "device_fault"


def test_state_series_has_the_setpoint_and_target_only_while_the_mpc_runs() -> None:
    from bt_gripper.monitor.adapter import NodeInfo, Robot, TickSnapshot

    nodes = [NodeInfo("g", "g", "skill", 0, None, "mpc_grasp", "grasp.c_desired", "grasp.contact_area")]
    state = RunState(nodes)

    def snap(tick: int, status: str, events: list[dict[str, Any]]) -> TickSnapshot:
        return TickSnapshot(tick, tick * DT, 1e-4, 0, None, None, None, events, Robot(30.0))  # type: ignore[arg-type]

    state.apply(snap(0, "INVALID", []))
    state.apply(
        snap(
            1,
            "RUNNING",
            [
                {"kind": "status", "node": "g", "old": "INVALID", "new": "RUNNING", "tick": 1, "t": DT},
                {"kind": "bb", "key": "grasp.c_desired", "value": 5000.0, "tick": 1, "t": DT},
                {"kind": "bb", "key": "grasp.contact_area", "value": 4900, "tick": 1, "t": DT},
                {
                    "kind": "command",
                    "device": "gripper",
                    "op": "move",
                    "args": {"width_mm": 28.5},
                    "tick": 1,
                    "t": DT,
                },
            ],
        )
    )
    first, second = state.series
    assert all(math.isnan(v) for v in (first[1], first[2], first[4]))  # unknown before the grasp
    assert first[3] == 30.0
    assert second[1] == 4900 and second[2] == 5000.0 and second[3] == 30.0 and second[4] == 28.5
    assert second[9] == pytest.approx(0.1)  # compute time in ms


class _Untouchable:
    """A device the monitor must never call."""

    def __getattr__(self, name: str) -> Any:
        raise AssertionError(f"the monitor called a device: {name}")


def test_the_tap_shows_what_the_robot_observed_and_calls_no_device() -> None:
    from types import SimpleNamespace

    import numpy as np

    from bt_gripper.monitor.adapter import Robot, RunTap
    from drivers.base import FingerReading, FingerState, GraspState, GripperState, Observation, TactileFrame

    frame = TactileFrame(np.zeros((4, 4, 3), np.uint8), 0.2, 7)
    seen = Observation(GripperState(31.5, 0.0, 0.0, GraspState.IDLE, 0.2),
                       FingerState(FingerReading(3.0, 10.0, 3.0, 10.0, False),
                                   FingerReading(4.0, -10.0, 4.0, -10.0, False), 0.2), frame)
    robot = SimpleNamespace(arm=_Untouchable(), gripper=_Untouchable(), fingers=_Untouchable(),
                            tactile=_Untouchable(), observe=lambda: seen)
    recorder = SimpleNamespace(event=lambda kind, **fields: None, tick=12, time_s=0.2)
    runner = SimpleNamespace(tree=SimpleNamespace(iter_nodes=lambda: []), robot=robot, recorder=recorder,
                             ticks=13, tick_s=[0.001], overruns=0, blackboard=SimpleNamespace(raw=dict))
    snaps: list[Any] = []
    RunTap(recorder, [snaps.append]).on_tick(runner)
    assert snaps[0].robot == Robot(31.5, 3.0, 4.0, 10.0, -10.0) and snaps[0].frame is frame


RENAMED_SETPOINT = """\
name: renamed
root:
  sequence:
    children:
      - skill: capture_reference
      - skill: mpc_grasp
        name: g
        with: {c_desired: 4200}
        out: {setpoint: mine.target}
"""


def test_the_setpoint_is_read_under_the_key_the_skills_manifest_declares(tmp_path: Path) -> None:
    from bt_gripper.engine.registry import builtin_registry
    from bt_gripper.monitor.adapter import Robot, TickSnapshot, tree_model, tree_model_from_record

    (tmp_path / "t.yaml").write_text(RENAMED_SETPOINT, encoding="utf-8")
    tree = TreeLoader(builtin_registry(), {"mpc": {"c_desired_px": 5500}}).load(str(tmp_path / "t.yaml"))
    live, recorded = tree_model(tree), tree_model_from_record(tree.resolved())
    for nodes in (live, recorded):
        keys = {n.name: (n.setpoint_key, n.area_key) for n in nodes}
        assert keys["g"] == ("mine.target", "grasp.contact_area")
        assert keys["capture_reference"] == (None, None)  # declares no setpoint: not plotted
    state = RunState(recorded)
    path = next(n.path for n in recorded if n.name == "g")
    running = {"kind": "status", "node": path, "old": "INVALID", "new": "RUNNING", "tick": 1, "t": DT}
    written = [{"kind": "bb", "key": k, "value": v, "tick": 1, "t": DT}
               for k, v in (("grasp.c_desired", 9999.0), ("mine.target", 4200.0))]
    state.apply(TickSnapshot(1, DT, 1e-4, 0, None, None, None, [running, *written], Robot()))  # type: ignore[arg-type]
    assert state.series[-1][2] == 4200.0  # what the node wrote, not another key, nor the config's


@pytest.mark.skipif(not server_available(), reason="needs the monitor extra: pip install -e '.[monitor]'")
def test_the_controls_need_the_token_everywhere_and_the_stream_off_loopback(tmp_path: Path) -> None:
    import http.client

    import websockets

    from bt_gripper.monitor.server import MonitorData, MonitorServer

    def post(server: MonitorServer, body: dict[str, Any]) -> tuple[int, dict[str, Any]]:
        conn = http.client.HTTPConnection(server.host, server.port, timeout=30)
        conn.request("POST", "/api/control", json.dumps(body), {"Content-Type": "application/json"})
        resp = conn.getresponse()
        return resp.status, json.loads(resp.read())

    async def hello(server: MonitorServer, query: str = "") -> str:
        async with websockets.connect(f"ws://{server.host}:{server.port}/ws{query}") as ws:
            return json.loads(await ws.recv())["type"]

    data = MonitorData("t", 60.0, [], {})
    local = MonitorServer(data, host="127.0.0.1", port=0, gate=Gate())
    other = MonitorServer(data, host="127.0.0.2", port=0, gate=Gate())  # not "loopback" by name
    local.start()
    try:
        other.start()
    except OSError:
        local.close()
        pytest.skip("cannot bind 127.0.0.2 here")
    try:
        for server in (local, other):
            assert server.token and server.url.endswith(f"/?token={server.token}")
            status, body = post(server, {"action": "pause"})
            assert status == 403 and "token" in body["error"] and not server.gate.paused
            assert post(server, {"action": "pause", "token": "wrong"})[0] == 403 and not server.gate.paused
            ok = post(server, {"action": "pause", "token": server.token})
            assert ok == (200, {"ok": True, "paused": True}) and server.gate.paused
            assert asyncio.run(hello(server, f"?token={server.token}")) == "hello"
        assert asyncio.run(hello(local)) == "hello"  # on loopback the stream needs no token
        for query in ("", "?token=wrong"):
            with pytest.raises(websockets.InvalidStatus) as refused:
                asyncio.run(hello(other, query))
            assert refused.value.response.status_code == 403
    finally:
        local.close()
        other.close()


@pytest.mark.skipif(not server_available(), reason="needs the monitor extra: pip install -e '.[monitor]'")
def test_replay_server_seeks(tmp_path: Path) -> None:
    import websockets

    from bt_gripper.cli import main
    from bt_gripper.monitor.replay import load_record
    from bt_gripper.monitor.server import MonitorServer

    main(["--tree", "singulation", "--record", str(tmp_path / "r"), "--max-seconds", "9"])
    server = MonitorServer(load_record(tmp_path / "r"), port=0)
    server.start()

    async def talk() -> dict[str, Any]:
        async with websockets.connect(f"ws://127.0.0.1:{server.port}/ws") as ws:
            got: dict[str, Any] = {}
            hello = json.loads(await ws.recv())
            assert hello["mode"] == "replay" and hello["duration_s"] == pytest.approx(9.0)
            for _ in range(4):
                m = json.loads(await ws.recv())
                got[m["type"]] = m
            await ws.send(json.dumps({"seek": 3.0}))
            for _ in range(4):
                m = json.loads(await ws.recv())
                got["seek_" + m["type"]] = m
            return got

    try:
        got = asyncio.run(talk())
    finally:
        server.close()
    assert got["state"]["t"] == pytest.approx(9.0) and got["seek_state"]["t"] == pytest.approx(3.0)
    assert got["seek_state"]["status"]["singulate/grasp/insert_into_media"] == "RUNNING"
    assert len(got["seek_series"]["rows"]) == 181 < len(got["series"]["rows"])
    assert got["tactile"]["jpg"] and got["seek_tactile"]["t"] <= 3.0


def test_hooks_without_monitor_or_record_do_nothing() -> None:
    runner = _runner("name: w\nroot:\n  wait: {seconds: 0.05}\n")
    hooks = RunHooks(runner.recorder, None, {}, runner.tree)
    assert hooks.tap is None and hooks.clock(runner.clock) is runner.clock
    assert runner.run(on_tick=hooks.on_tick).outcome == "success"
    hooks.close()


def test_a_failing_monitor_never_ends_the_run(tmp_path: Path, monkeypatch, caplog) -> None:
    from bt_gripper.monitor import adapter

    def broken(self: Any, runner: Any) -> None:
        raise RuntimeError("monitor bug")

    monkeypatch.setattr(adapter.RunTap, "on_tick", broken)
    runner = _runner("name: w\nroot:\n  wait: {seconds: 0.1}\n")
    (tmp_path / "r").mkdir()
    hooks = RunHooks(runner.recorder, tmp_path / "r", {}, runner.tree)
    assert runner.run(on_tick=hooks.on_tick).outcome == "success"
    hooks.close()
    assert hooks.tap is None and "monitor bug" in caplog.text
