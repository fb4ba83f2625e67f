"""The sweep command: grid checks, the same results on the pool and a local Dask cluster, resume.

The small grid runs in the simulated cell with a short tree of real skills (to the bin, open,
reference, into the rice, MPC grasp under a timeout: about 0.3 s a trial), so that the physics
and the seeds decide the outcomes. The resume test uses a tree of engine nodes only, whose
outcome is set by a tree parameter and whose length by another.
"""

from __future__ import annotations

import csv
import io
import json
import multiprocessing
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from bt_gripper.cli import main
from bt_gripper.engine.loader import repo_root
from bt_gripper.sweep.stats import Rate, best, wilson_interval
from bt_gripper.trials.plan import TrialSpec, trial_seed
from bt_gripper.trials.trial import run_trial

SHORT_TREE = """\
name: short_cell
params: {speed_mm_s: 150, depth_mm: 12}
root:
  sequence:
    name: short
    children:
      - skill: move_to
        with: {pose: above_bin, speed_mm_s: $params.speed_mm_s}
      - skill: open_gripper
        with: {width_mm: 50, speed_mm_s: 100}
      - skill: capture_reference
        with: {frames: 3}
      - skill: insert_into_media
        with: {depth_mm: $params.depth_mm, speed_mm_s: 10}
      - timeout:
          seconds: 3
          child: {skill: mpc_grasp, with: {c_desired: 5500}}
"""

# Held when `hold` is true; `pause_s` of tree time makes a trial last (~0.1 s wall per 10 s).
PAUSE_TREE = """\
name: pause_task
params: {hold: true, pause_s: 2.0}
blackboard:
  task.hold: $params.hold
root:
  sequence:
    children:
      - wait: {seconds: $params.pause_s}
      - selector:
          name: rub
          children:
            - sequence:
                children:
                  - check: {key: task.hold, equals: true}
                  - set: {key: rub.cycles_done, value: 3}
            - set: {key: rub.cycles_done, value: 1}
      - check: {key: rub.cycles_done, equals: 3}
"""


def _rows(folder: Path) -> list[dict[str, str]]:
    return list(csv.DictReader(io.StringIO((folder / "results.csv").read_text(encoding="utf-8"))))


def _rows_bytes(path: Path) -> list[bytes]:
    return [line + b"\n" for line in path.read_bytes().split(b"\n")[1:-1]]


def _by_trial(folder: Path) -> dict[tuple[str, str, str], dict[str, str]]:
    return {
        (r["cell"], r["object"], r["index"]): {k: v for k, v in r.items() if k != "wall_time_s"}
        for r in _rows(folder)
    }


@pytest.fixture(autouse=True)
def no_processes_left():
    yield
    deadline = time.monotonic() + 10
    while multiprocessing.active_children() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not multiprocessing.active_children()


# -- statistics --------------------------------------------------------------------------------
def test_wilson_interval_and_best() -> None:
    low, high = wilson_interval(8, 10) or (0, 0)
    assert (round(low, 4), round(high, 4)) == (0.4902, 0.9433)
    low, high = wilson_interval(0, 5) or (0, 0)
    assert low == 0.0 and 0.4 < high < 0.45  # not empty at 0/n
    low, high = wilson_interval(5, 5) or (0, 0)
    assert 0.55 < low < 0.6 and high == 1.0
    assert wilson_interval(0, 0) is None
    # More trials at the same rate win the tie (a higher lower bound); then the first cell.
    assert best([("a", Rate(4, 5)), ("b", Rate(12, 15)), ("c", Rate(3, 5))]) == ("b", Rate(12, 15), 0)
    assert best([("a", Rate(2, 5)), ("b", Rate(2, 5))]) == ("a", Rate(2, 5), 1)


def test_infrastructure_failures_are_no_task_failures_in_the_tally() -> None:
    from bt_gripper.sweep.grid import Cell
    from bt_gripper.sweep.report import ALL, tally

    cells = [Cell("c001", (("k", 1),), baseline=True)]

    def row(index: int, outcome: str, held: bool, counted: bool) -> dict[str, str]:
        flags = {"held": str(held).lower(), "counted": str(counted).lower()}
        return {"cell": "c001", "object": "a", "index": str(index), "outcome": outcome, **flags}

    rows = [
        row(0, "success", True, True),
        row(1, "failure", False, True),
        row(2, "infrastructure", False, False),
    ]
    t = tally(rows, cells, ["a"])
    assert t.rates[("c001", "a")] == Rate(1, 2) == t.rates[("c001", ALL)]
    assert (t.infrastructure, t.errors, t.finished) == (1, 0, 3)


# -- bad grids ---------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("grid", "message"),
    [
        (
            ["kp2=0.1"],
            "--grid kp2=0.1:1:1: error: 'kp2' is neither a parameter of the tree nor a config key "
            "(did you mean 'rub.kp'?)",
        ),
        (["b=1"], "(did you mean 'rub.b_mm'?)"),
        (
            ["rub_speed_mm_s=2,fast"],
            "--grid rub_speed_mm_s=2,fast:1:18: error: rub_speed_mm_s: expected a number",
        ),
        (
            ["hold_during_rub=true,1"],
            "--grid hold_during_rub=true,1:1:22: error: hold_during_rub: expected a boolean",
        ),
        (
            ["rub_speed_mm_s=4,80"],
            "--grid rub_speed_mm_s=4,80:1:18: error: rub_speed_mm_s=80: singulation.yaml:",
        ),
        (["rub_speed_mm_s=4,80"], "rub.speed_mm_s: expected a number in (0, 50] mm/s, got 80"),
        (
            ["mpc.c_desired_px=4500,-1"],
            "--grid mpc.c_desired_px=4500,-1:1:23: error: mpc.c_desired_px=-1: "
            "mpc.c_desired_px: expected a number > 0",
        ),
        (
            ["horizon=30,2.5"],
            "--grid horizon=30,2.5:1:12: error: horizon=2.5: mpc.horizon: expected an integer in",
        ),
        (["seed=1,2"], "'seed' cannot be swept"),
        (["mpc=1"], "'mpc' is a config section, not a value"),
        (["kp=0.1,,0.2"], "--grid kp=0.1,,0.2:1:8: error: kp: empty value"),
        (["kp=0.1,0.1"], "kp: value 0.1 given twice"),
        (["kp=0.1", "rub.kp=0.2"], "rub.kp: this key has a --grid already"),
        (["kp"], "expected KEY=VALUE[,VALUE...]"),
        (["place_a_labels=x"], "a grid cannot vary a list value"),
    ],
)
def test_bad_grids_are_located_errors_before_anything_runs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], grid: list[str], message: str
) -> None:
    args = [
        "sweep",
        "--tree",
        "singulation.yaml",
        "--object",
        "golf_ball",
        "--n",
        "1",
        "--out",
        str(tmp_path / "o"),
    ]
    for g in grid:
        args += ["--grid", g]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert message in err
    assert not (tmp_path / "o").exists()  # nothing planned, nothing run


def test_bare_key_resolves_to_the_one_config_key_ending_in_it(tmp_path: Path) -> None:
    from bt_gripper.engine.config import load_config
    from bt_gripper.sweep import grid

    cfg = load_config().data
    tree = grid.tree_info("singulation.yaml", cfg)
    axes = grid.parse_axes(["kp=0.1,0.2", "hold_during_rub=false"], tree, cfg)
    assert [(a.key, a.kind, a.default) for a in axes] == [
        ("rub.kp", "config", 0.2),
        ("hold_during_rub", "param", True),
    ]
    cells = grid.make_cells(axes)  # the defaults (0.2, true) are not a cell: one is added
    assert [c.id for c in cells] == ["c001", "c002", "defaults"] and cells[-1].baseline


# -- the small grid on the pool and on a local cluster --------------------------------------------
def test_small_grid_gives_the_same_trials_on_the_pool_and_on_a_local_cluster(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], caplog: pytest.LogCaptureFixture
) -> None:
    tree = tmp_path / "short.yaml"
    tree.write_text(SHORT_TREE, encoding="utf-8")
    common = [
        "sweep",
        "--tree",
        str(tree),
        "--grid",
        "speed_mm_s=100,150,200",
        "--grid",
        "depth_mm=8,12",
        "--object",
        "golf_ball,almond",
        "--n",
        "5",
        "--seed",
        "3",
    ]
    assert main([*common, "--jobs", "2", "--out", str(tmp_path / "pool")]) == 0
    caplog.clear()
    assert main([*common, "--cluster", "local:2", "--out", str(tmp_path / "cluster")]) == 0
    # Dask's INFO lines (the scheduler's start, every worker, the jupyter-server-proxy hint): only with -v.
    chatter = [r.getMessage() for r in caplog.records if r.name.startswith(("distributed", "dask"))]
    assert not [m for m in chatter if "jupyter" in m or "Scheduler at" in m], chatter
    pool, cluster = _by_trial(tmp_path / "pool"), _by_trial(tmp_path / "cluster")
    assert len(pool) == 3 * 2 * 2 * 5 == len(_rows(tmp_path / "pool"))
    assert pool == cluster  # trial by trial: outcome, reason, tree time, ticks...
    assert len({r["outcome"] for r in pool.values()}) > 1  # the seeds and settings matter here
    # Every cell met the same scenes.
    seeds = {(o, i): s for (c, o, i), s in ((k, r["seed"]) for k, r in pool.items())}
    assert all(s == str(trial_seed(3, o, int(i))) for (o, i), s in seeds.items())
    # The defaults cell runs the tree exactly as the tree file does when run on its own.
    spec = TrialSpec(str(tree), "short_cell", "almond", 1, trial_seed(3, "almond", 1), overrides={})
    alone = run_trial(spec)
    row = pool[("c004", "almond", "1")]
    assert (row["grid.speed_mm_s"], row["grid.depth_mm"]) == ("150", "12")
    assert (row["outcome"], row["ticks"], row["reason"]) == (
        alone.outcome,
        str(alone.ticks),
        alone.reason or "",
    )
    # The report: cells pooled, best per object, heat maps.
    folder = tmp_path / "pool"
    report = (folder / "report.md").read_text(encoding="utf-8")
    assert "| **c004** (defaults) | 150 | 12 |" in report and "## Best setting per object" in report
    cells = list(csv.DictReader(io.StringIO((folder / "cells.csv").read_text(encoding="utf-8"))))
    assert len(cells) == 6 * 3  # 6 cells x (2 objects + all)
    for c in cells:
        k, n = int(c["successes"]), int(c["trials"])
        assert n == (10 if c["object"] == "all" else 5)
        low, high = wilson_interval(k, n) or (0, 0)
        assert (float(c["wilson_low"]), float(c["wilson_high"])) == (round(low, 4), round(high, 4))
    assert sum(c["best"] == "true" for c in cells) == 3  # one per object and one for all
    for image in ("heatmap.png", "heatmap-grid.png"):
        assert (folder / image).stat().st_size > 5000
    assert "c004 (defaults)" in capsys.readouterr().out


# -- durable and resumable ---------------------------------------------------------------------
def _start(args: list[str], cwd: Path) -> subprocess.Popen[str]:
    env = {**os.environ, "PYTHONPATH": str(repo_root())}
    return subprocess.Popen(
        [sys.executable, str(repo_root() / "main.py"), *args],
        cwd=cwd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def _wait_for_rows(proc: subprocess.Popen[str], path: Path, rows: int, timeout_s: float = 60.0) -> int:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        have = len(path.read_text().splitlines()) - 1 if path.exists() else 0
        if have >= rows:
            return have
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.02)
    raise AssertionError(f"{path}: fewer than {rows} rows after {timeout_s} s")


def _group_gone(pgid: int, timeout_s: float = 15.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.1)
    return False


def test_a_killed_sweep_resumes_without_rerunning_finished_trials(tmp_path: Path) -> None:
    (tmp_path / "pause.yaml").write_text(PAUSE_TREE, encoding="utf-8")
    out = tmp_path / "sweep"
    args = [
        "sweep",
        "--tree",
        "pause.yaml",
        "--grid",
        "hold=true,false",
        "--grid",
        "pause_s=30,40",
        "--object",
        "golf_ball,almond",
        "--n",
        "3",
        "--out",
        str(out),
        "--jobs",
        "2",
    ]
    planned = 5 * 2 * 3  # 4 cells and the defaults (pause_s 2.0 is in no cell), 2 objects, 3 seeds
    results = out / "results.csv"

    # 1. A crash: SIGKILL midway. What finished is on disk; the workers do not outlive it.
    proc = _start(args, tmp_path)
    _wait_for_rows(proc, results, 4)
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=30)
    try:
        assert _group_gone(proc.pid), "worker processes outlived the killed sweep"
    finally:
        with pytest.raises(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    first = results.read_text()
    done_first = len(first.splitlines()) - 1
    assert 4 <= done_first < planned

    # 2. Resumed, then stopped with SIGINT: the trials in flight finish, the report is written.
    proc = _start(["sweep", "--resume", str(out), "--jobs", "2"], tmp_path)
    _wait_for_rows(proc, results, done_first + 3)
    os.kill(proc.pid, signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert f"{done_first} already in" in stdout
    assert "interrupted" in stderr and _group_gone(proc.pid)
    second = results.read_text()
    assert second.startswith(first)  # appended to, never rewritten
    done_second = len(second.splitlines()) - 1
    assert done_second < planned
    report = (out / "report.md").read_text()
    assert f"finished: {done_second} of {planned}; **interrupted**" in report
    assert "interrupted" not in {r["outcome"] for r in _rows(out)}

    # 3. Resumed to the end: only the missing trials run, each trial is in the file once.
    assert main(["sweep", "--resume", str(out), "--jobs", "2"]) == 0
    rows = _rows(out)
    keys = [(r["cell"], r["object"], r["index"]) for r in rows]
    assert len(keys) == len(set(keys)) == planned
    assert results.read_text().startswith(second)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ran_now"] == planned - done_second and summary["finished"] == planned
    held = {(r["grid.hold"], r["held"]) for r in rows}
    assert held == {("true", "true"), ("false", "false")}  # the tree param reached the tree
    assert "finished: 30 of 30" in (out / "report.md").read_text()


def test_resume_refuses_a_plan_and_needs_a_sweep(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sweep", "--resume", str(tmp_path)]) == 2
    assert f"{tmp_path / 'sweep.json'}: error: --resume: no sweep plan here" in capsys.readouterr().err
    assert main(["sweep", "--resume", str(tmp_path), "--grid", "kp=1"]) == 2
    assert "--resume: error: DIR takes the tree, grid" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())  # no lock file left in a folder that holds no sweep


def test_a_sweep_runs_on_an_existing_cluster_by_its_address(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from distributed import LocalCluster

    (tmp_path / "pause.yaml").write_text(PAUSE_TREE, encoding="utf-8")
    common = ["sweep", "--tree", str(tmp_path / "pause.yaml"), "--grid", "hold=true,false"]
    common += ["--object", "golf_ball,almond", "--n", "2"]
    assert main([*common, "--jobs", "1", "--out", str(tmp_path / "here")]) == 0
    with LocalCluster(
        n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    ) as cluster:
        address = cluster.scheduler_address
        assert main([*common, "--cluster", address, "--out", str(tmp_path / "there")]) == 0
    assert _by_trial(tmp_path / "here") == _by_trial(tmp_path / "there")
    assert address in (tmp_path / "there" / "report.md").read_text()
    capsys.readouterr()
    assert main([*common, "--cluster", "tcp://127.0.0.1:1", "--out", str(tmp_path / "nowhere")]) == 2
    err = capsys.readouterr().err
    assert err == "--cluster: error: cannot reach a Dask scheduler at tcp://127.0.0.1:1: Connection refused\n"
    assert not (tmp_path / "nowhere").exists()


# -- a damaged results.csv, the lock, SIGTERM -------------------------------------------------------
@pytest.fixture
def counted(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """Every trial run in this process (``--jobs 1``), as cell/object/index."""
    from bt_gripper.sweep import run as sweep_run

    runs: list[str] = []
    real = sweep_run.CellTask.__call__

    def counting(self: object, spec: TrialSpec) -> object:
        runs.append(f"{spec.tree.removeprefix(sweep_run.CELL_PREFIX)}/{spec.object_name}/{spec.index}")
        return real(self, spec)

    monkeypatch.setattr(sweep_run.CellTask, "__call__", counting)
    return runs


def _pause_sweep(tmp_path: Path) -> list[str]:
    """3 cells (pause_s 1, 2 = the defaults, 3) x golf_ball x 3 seeds = 9 trials, in this process."""
    (tmp_path / "pause.yaml").write_text(PAUSE_TREE, encoding="utf-8")
    return [
        "sweep",
        "--tree",
        str(tmp_path / "pause.yaml"),
        "--grid",
        "pause_s=1,2,3",
        "--object",
        "golf_ball",
        "--n",
        "3",
        "--jobs",
        "1",
    ]


def test_a_corrupted_sweep_resumes_to_9_of_9_without_rerunning_what_finished(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], counted: list[str]
) -> None:
    """The issue's case: an unterminated quote hid every row after it (each --resume re-ran them
    and said "finished: 2 of 9"), foreign rows were counted ("12 of 9"), a garbage row for a real
    trial hid that trial for good."""
    out = tmp_path / "s"
    assert main([*_pause_sweep(tmp_path), "--out", str(out)]) == 0
    assert len(counted) == 9
    results = out / "results.csv"
    lines = results.read_bytes().split(b"\n")[:-1]  # header + 9 rows (lines 2-10)
    foreign = [lines[1].replace(b"c001,", b"c%03d," % k, 1) for k in (7, 8, 9)]
    garbage = lines[5].split(b",")[0] + b",\x00\xffgarbage"  # line 6's trial (c002/golf_ball/1), destroyed
    damaged = [
        lines[0],
        lines[1],
        b'c001,"1,golf_ball,1,',
        *lines[2:5],
        garbage,
        *lines[6:],
        *foreign,
        lines[3],
    ]
    results.write_bytes(b"\n".join(damaged) + b"\n")
    capsys.readouterr()
    counted.clear()

    assert main(["sweep", "--resume", str(out)]) == 0
    err = capsys.readouterr().err
    assert counted == ["c002/golf_ball/1"]  # the trial whose row was destroyed, once; nothing else
    assert "finished: 9 of 9" in (out / "report.md").read_text()
    for number, why in (
        (3, "an unterminated quote"),
        (7, "a NUL byte"),
        (12, "not a trial of this sweep"),
        (15, "a second row of trial c001/golf_ball/2 (the first is line 5)"),
    ):
        assert f"results.csv:{number}: warning: {why}" in err, err
    rows = _rows(out)
    assert sorted((r["cell"], r["index"]) for r in rows) == [
        (c, i) for c in ("c001", "c002", "c003") for i in "012"
    ]
    kept = b"".join(line + b"\n" for line in lines[1:] if line != lines[5])
    assert (
        results.read_bytes() == lines[0] + b"\n" + kept + _rows_bytes(results)[-1]
    )  # the rest byte for byte
    aside = (out / "results.rejected.txt").read_bytes()
    assert all(line in aside for line in (b'c001,"1,golf_ball,1,', garbage, *foreign))

    # Again: nothing runs, nothing is said, nothing changes.
    before = results.read_bytes()
    counted.clear()
    assert main(["sweep", "--resume", str(out)]) == 0
    assert counted == [] and "warning" not in capsys.readouterr().err
    assert results.read_bytes() == before and "finished: 9 of 9" in (out / "report.md").read_text()


def test_a_row_whose_reason_spans_lines_stays_one_line(tmp_path: Path) -> None:
    from bt_gripper.sweep import store

    header = store.columns(["k"])
    path = tmp_path / "results.csv"
    results = store.ResultsFile(path, header)
    row = {c: "" for c in header} | {
        "cell": "c001",
        "grid.k": "1",
        "object": "o",
        "index": 0,
        "seed": 7,
        "outcome": "failure",
        "held": False,
        "counted": True,
        "tree_time_s": 1.5,
        "wall_time_s": 0.1,
        "ticks": 90,
        "reason": 'a "quoted", \nmulti-line\x00 text',
    }
    written = results.append(row)
    results.close()
    assert len(path.read_bytes().splitlines()) == 2
    found = store.read_results(path, header, {("c001", "o", 0): {"seed": "7", "grid.k": "1"}})
    assert not found.rejected and found.rows[("c001", "o", 0)] == written
    assert written["reason"] == 'a "quoted", \\nmulti-line\\x00 text'


def test_a_lock_left_by_a_dead_process_is_taken_over_with_a_warning(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], counted: list[str]
) -> None:
    import socket

    out = tmp_path / "s"
    assert main([*_pause_sweep(tmp_path), "--n", "1", "--out", str(out)]) == 0
    dead = subprocess.Popen(["true"])
    dead.wait()
    (out / "sweep.lock").write_text(
        json.dumps(
            {
                "pid": dead.pid,
                "host": socket.gethostname(),
                "started_utc": "2026-01-02T03:04:05Z",
                "command": "x",
            }
        )
    )
    capsys.readouterr()
    assert main(["sweep", "--resume", str(out)]) == 0
    err = capsys.readouterr().err
    assert f"sweep.lock: warning: took over the lock of pid {dead.pid} on host " in err
    assert "that process is gone" in err
    assert (out / "sweep.lock").read_text() == ""  # let go of at the end


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_a_second_process_is_refused_while_a_sweep_runs_and_sigterm_ends_it_with_143(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], jobs: str
) -> None:
    (tmp_path / "pause.yaml").write_text(PAUSE_TREE, encoding="utf-8")
    out = tmp_path / "sweep"
    args = [
        "sweep",
        "--tree",
        "pause.yaml",
        "--grid",
        "pause_s=40,50",
        "--object",
        "golf_ball,almond",
        "--n",
        "3",
        "--jobs",
        jobs,
        "--out",
        str(out),
    ]
    proc = _start(args, tmp_path)
    _wait_for_rows(proc, out / "results.csv", 1)

    # The same folder, from this process: refused, naming the holder, and nothing written.
    before = (out / "results.csv").read_bytes()
    assert main(["sweep", "--resume", str(out), "--jobs", "1"]) == 2
    err = capsys.readouterr().err
    assert f"sweep.lock: error: another process is working on this sweep: pid {proc.pid} on host " in err
    assert (out / "results.csv").read_bytes().startswith(before)

    os.kill(proc.pid, signal.SIGTERM)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 143, stderr
    assert "interrupted" in stderr and _group_gone(proc.pid)
    done = len(_rows(out))
    report = (out / "report.md").read_text()
    shown = [x for x in report.splitlines() if "finished" in x]
    assert f"finished: {done} of 18; **interrupted**" in report, shown
    assert main(["sweep", "--resume", str(out), "--jobs", "1"]) == 0  # the lock was let go of
    assert "warning" not in capsys.readouterr().err and len(_rows(out)) == 18


# In this process, SIGTERM at a chosen moment: the trial's (jobs 1) or the sweep's own phases.
SWEEP_PHASES = {
    "before": ("manifest", 0),  # before the series: none of it runs
    "connect": ("trial", 1),  # the 2nd trial's connect: interrupted, no reason names the signal
    "finish": ("trial", 2),  # the 2nd trial succeeded; its runner took the signal
    "row": ("row", 2),  # the 2nd row is written and synced: it is counted
    "close": ("close", 4),  # every trial ran: results.csv closes
    "report": ("report", 4),  # the report is being written
}


def _sigterm_in_sweep(monkeypatch: pytest.MonkeyPatch, phase: str) -> None:
    from test_executor import sigterm_at, sigterm_in_trial

    from bt_gripper.sweep import report, store

    where = SWEEP_PHASES[phase][0]
    if where == "trial":
        sigterm_in_trial(monkeypatch, phase, 2)
    elif where == "manifest":
        sigterm_at(monkeypatch, store, "write_manifest", 1)
    elif where == "row":
        sigterm_at(monkeypatch, store.ResultsFile, "_sync", 3)  # the header's, then each row's
    elif where == "close":
        sigterm_at(monkeypatch, store.ResultsFile, "close", 1)
    else:
        sigterm_at(monkeypatch, report, "write", 1)


@pytest.mark.parametrize(
    ("phase", "jobs"),
    [(phase, "1") for phase in SWEEP_PHASES] + [("before", "2"), ("row", "2"), ("report", "2")],
)
def test_sigterm_in_every_phase_exits_143_with_a_report_of_every_row_and_the_lock_let_go(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], phase: str, jobs: str
) -> None:
    from test_executor import main_like_main_py

    (tmp_path / "pause.yaml").write_text(PAUSE_TREE, encoding="utf-8")
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "sweep"
    args = ["sweep", "--tree", "pause.yaml", "--grid", "pause_s=1", "--object", "golf_ball", "--n", "2"]
    args += ["--jobs", jobs, "--out", str(out)]  # the defaults (pause_s 2.0) and pause_s=1: 4 trials
    with monkeypatch.context() as patched:
        _sigterm_in_sweep(patched, phase)
        assert main_like_main_py(args) == 143
    err = capsys.readouterr().err
    done = len(_rows(out))
    if jobs == "1":
        assert done == SWEEP_PHASES[phase][1]
    report = (out / "report.md").read_text()
    finished = f"finished: {done} of 4" + ("; **interrupted**" if done < 4 else "\n")
    assert finished in report, [x for x in report.splitlines() if "finished" in x]
    assert f"interrupted: {done} of 4 trials finished" in err and "Traceback" not in err
    assert (out / "sweep.lock").read_text() == ""
    assert main_like_main_py(["sweep", "--resume", str(out), "--jobs", "1"]) == 0
    assert "warning" not in capsys.readouterr().err and len(_rows(out)) == 4


# -- checking a big grid --------------------------------------------------------------------------
def _checker(grid: list[str]) -> tuple[object, list]:
    from bt_gripper.engine.config import load_config
    from bt_gripper.sweep import grid as g

    cfg = load_config().data
    tree = g.tree_info("singulation.yaml", cfg)
    axes = g.parse_axes(grid, tree, cfg)
    return g.CellChecker(tree, axes, (), (), {}), g.make_cells(axes)


def test_a_grid_of_independent_axes_is_checked_value_by_value_not_cell_by_cell() -> None:
    from bt_gripper.sweep import grid as g

    def ten(start: float, step: float) -> str:
        return ",".join(f"{start + i * step:g}" for i in range(10))

    grid = [
        f"rub_speed_mm_s={ten(2, 2)}",
        f"kp={ten(0.1, 0.1)}",
        f"mpc.c_desired_px={ten(4000, 500)}",
        f"lift_mm={ten(40, 5)}",
    ]
    checker, cells = _checker(grid)
    assert len(cells) == 10_000
    g.check_cells(checker, cells)
    # The defaults once, then each value that is not its axis' default (4, 0.2, 5500 and 60 are).
    assert checker.checks == 1 + 4 * 9


def test_the_axes_that_meet_are_still_checked_in_combination() -> None:
    from bt_gripper.errors import InputError
    from bt_gripper.sweep import grid as g

    # One section's reader compares them: goal_lookahead_s must fit in horizon / rate_hz.
    checker, cells = _checker(["mpc.horizon=30,10", "mpc.goal_lookahead_s=0.04,0.3"])
    with pytest.raises(InputError) as err:
        g.check_cells(checker, cells)
    assert str(err.value) == (
        "--grid:1:1: error: cell c004 (mpc.horizon=10, mpc.goal_lookahead_s=0.3): mpc.goal_lookahead_s: "
        "expected a value <= the horizon (10 steps = 0.166667 s), got 0.3"
    )
    # Both reach the rub node: their one combination off the defaults is loaded too.
    checker, cells = _checker(["rub_speed_mm_s=2,4", "rub_cycles=2,3,4"])
    g.check_cells(checker, cells)
    assert checker.checks == 1 + 1 + 2 + 1 * 2
    # A tree parameter and a config key of another section that no node reads: never combined.
    checker, cells = _checker(["rub_speed_mm_s=2,4,6", "kp=0.1,0.2,0.3"])
    g.check_cells(checker, cells)
    assert checker.checks == 1 + 2 + 2


def test_a_card_tree_is_swept_on_the_card_alone_with_an_empty_bin() -> None:
    """As in ``trials``: the card insertion has one object, ``card``; the cell's object (the
    rice bin's) is none, whatever the catalogue holds."""
    from bt_gripper.commands.sweep import _plan
    from bt_gripper.errors import InputError

    places = {"grid": "--grid", "n": "--n", "objects": "--object"}
    plan = _plan("card_insertion.yaml", ["sim.card.mu_nail=0.005,0.3"], None, 2, (), (), None, 60.0, places)
    specs = plan.specs()
    assert plan.objects == ["card"] and len(specs) == 4
    assert all(not s.sim_object and s.overrides["sim.object"] == "none" for s in specs)
    with pytest.raises(InputError, match="--object: error: the card insertion has one object, 'card'"):
        _plan("card_insertion.yaml", ["sim.card.mu_nail=0.3"], "golf_ball", 2, (), (), None, 60.0, places)
    singulation = _plan("singulation.yaml", ["rub_cycles=2,3"], "golf_ball", 1, (), (), None, 60.0, places)
    assert singulation.objects == ["golf_ball"] and all(s.sim_object for s in singulation.specs())
