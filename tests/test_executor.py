"""The executor layer: --cluster parsing, worker deaths (retried once, then infrastructure), stopping.

The tasks here are module-level functions that a spawned worker imports from this file; they
build a result from the spec without running a tree, and die (``os._exit``) on cue: a spec's
``tree`` names a scratch folder where each attempt leaves a file.
"""

from __future__ import annotations

import logging
import os
import re
import signal
import socket
import time
from pathlib import Path

import pytest

from bt_gripper.interrupts import Interrupted
from bt_gripper.trials import executor
from bt_gripper.trials.executor import INFRASTRUCTURE, Cluster, parse_cluster, run_series
from bt_gripper.trials.plan import TrialSpec
from bt_gripper.trials.trial import TrialResult


def scripted_task(spec: TrialSpec) -> TrialResult:
    """``dies_always`` kills its worker every time, ``dies_once`` on its first attempt only;
    the others take a little while, so that they are in flight when a neighbour dies."""
    folder = Path(spec.tree)
    attempt = len(list(folder.glob(f"{spec.object_name}-{spec.index}-*"))) + 1
    (folder / f"{spec.object_name}-{spec.index}-{attempt}-{os.getpid()}").touch()
    if spec.object_name == "dies_always" or (spec.object_name == "dies_once" and attempt == 1):
        time.sleep(0.05)
        os._exit(3)
    time.sleep(0.15)
    return TrialResult(
        spec.tree_name, spec.object_name, spec.index, spec.seed, "success", True, tree_time_s=1.0
    )


def _specs(folder: Path, objects: list[str], n: int = 1) -> list[TrialSpec]:
    return [
        TrialSpec(str(folder), "t", obj, i, seed=1000 + 10 * k + i)
        for k, obj in enumerate(objects)
        for i in range(n)
    ]


def _attempts(folder: Path, obj: str, index: int = 0) -> int:
    return len(list(folder.glob(f"{obj}-{index}-*")))


def test_parse_cluster() -> None:
    assert parse_cluster("local:2") == Cluster(None, 2)
    assert parse_cluster("tcp://10.0.0.5:8786") == Cluster("tcp://10.0.0.5:8786", 0)
    assert parse_cluster("head-node:8786").address == "tcp://head-node:8786"
    assert parse_cluster("tls://[::1]:08786").address == "tls://[::1]:8786"
    bad = (
        "local",
        "local:0",
        "local:-1",
        "local:abc",
        "local:257",
        "local:\uff12",  # a fullwidth digit
        "nowhere",
        "http//x",
        "http://x",
        "http://x:80",
        "tcp://x:0",
        "tcp://x:65536",
        "tcp://-x:1",
        "tcp://a b:1",
        "tcp://x:",
    )
    for text in bad:
        with pytest.raises(ValueError, match="--cluster"):
            parse_cluster(text)


def test_trials_takes_cluster_and_says_what_is_wrong_with_it(capsys: pytest.CaptureFixture[str]) -> None:
    from bt_gripper.cli import main

    args = ["trials", "--tree", "singulation.yaml", "--n", "1", "--object", "golf_ball", "--no-record"]
    with pytest.raises(SystemExit) as exit_:
        main([*args, "--cluster", "local:0"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert (
        "argument --cluster: expected local:N with 1 <= N <= 256 workers" in err
        and len(err.splitlines()) == 1
    )


def test_an_unreachable_scheduler_is_one_line_within_the_timeout() -> None:
    with pytest.raises(
        executor.ClusterError, match=re.escape("cannot reach a Dask scheduler at tcp://127.0.0.1:1: ")
    ):
        executor.DaskSession(Cluster("tcp://127.0.0.1:1"), timeout_s=30.0)  # refused: at once, not in 30 s
    with socket.socket() as silent:  # accepts, says nothing
        silent.bind(("127.0.0.1", 0))
        silent.listen(1)
        address = f"tcp://127.0.0.1:{silent.getsockname()[1]}"
        with pytest.raises(
            executor.ClusterError, match=re.escape(f"no Dask scheduler answered at {address} within 0.2 s")
        ):
            executor.DaskSession(Cluster(address), timeout_s=0.2)


def test_dask_says_only_warnings_unless_verbose() -> None:
    executor.quiet_dask_logs(verbose=False)
    assert logging.getLogger("distributed.http.proxy").getEffectiveLevel() == logging.WARNING
    executor.quiet_dask_logs(verbose=True)
    assert logging.getLogger("distributed.scheduler").getEffectiveLevel() == logging.INFO
    executor.quiet_dask_logs(verbose=False)


def test_one_start_method_for_every_pool() -> None:
    assert executor.START_METHOD == "spawn"
    assert executor.process_context().get_start_method() == "spawn"


@pytest.mark.parametrize("where", ["pool", "cluster"])
def test_a_dead_worker_is_retried_once_then_an_infrastructure_failure(tmp_path: Path, where: str) -> None:
    objects = ["fine_a", "dies_always", "fine_b", "dies_once", "fine_c", "fine_d"]
    specs = _specs(tmp_path, objects)
    seen: list[str] = []
    kw = {"cluster": Cluster(None, 2)} if where == "cluster" else {"jobs": 2}
    out = run_series(specs, task=scripted_task, on_result=lambda s, r: seen.append(r.object), **kw)
    assert not out.interrupted
    by_object = {r.object: r for r in out.results}
    assert [r.object for r in out.results] == objects  # plan order, every trial accounted for
    dead = by_object["dies_always"]
    assert dead.outcome == INFRASTRUCTURE and not dead.counted and not dead.held
    assert "died" in (dead.reason or "")
    assert _attempts(tmp_path, "dies_always") == 2  # the first run and one retry, no more
    assert by_object["dies_once"].outcome == "success" and _attempts(tmp_path, "dies_once") == 2
    # Neighbours in flight when a worker died are not held to account: they all succeed.
    assert all(by_object[o].outcome == "success" for o in objects if o.startswith("fine"))
    assert sorted(seen) == sorted(objects)


def test_sigint_stops_scheduling_and_keeps_the_trials_in_flight(tmp_path: Path) -> None:
    specs = _specs(tmp_path, ["fine"], n=12)

    def ctrl_c_once(spec: TrialSpec, result: TrialResult) -> None:
        if not results:
            os.kill(os.getpid(), signal.SIGINT)  # to this process only, like `kill -INT`
        results.append(result)

    results: list[TrialResult] = []
    out = run_series(specs, jobs=2, task=scripted_task, on_result=ctrl_c_once)
    assert out.interrupted
    assert 1 <= len(out.results) < len(specs)
    assert all(r.outcome == "success" for r in out.results)  # in flight then, finished and kept
    started = {p.name.split("-")[1] for p in tmp_path.iterdir()}
    assert len(started) == len(out.results)  # nothing was started and then thrown away
    assert out.signum == signal.SIGINT


def test_sigterm_is_told_apart_from_sigint(tmp_path: Path) -> None:
    """The command exits 143 for SIGTERM, 130 for SIGINT: the series says which signal stopped it."""
    specs = _specs(tmp_path, ["fine"], n=6)

    def term_once(spec: TrialSpec, result: TrialResult) -> None:
        if not results:
            os.kill(os.getpid(), signal.SIGTERM)
        results.append(result)

    results: list[TrialResult] = []
    out = run_series(specs, jobs=2, task=scripted_task, on_result=term_once)
    assert out.interrupted and out.signum == signal.SIGTERM

    def terminated_between_trials(spec: TrialSpec) -> TrialResult:
        if spec.index == 2:
            raise Interrupted(signal.SIGTERM)  # main.py's handler, between two trials in this process
        return TrialResult(spec.tree_name, spec.object_name, spec.index, spec.seed, "success", True)

    here = run_series(specs, jobs=1, task=terminated_between_trials)
    assert (len(here.results), here.interrupted, here.signum) == (2, True, signal.SIGTERM)
    stopped = TrialResult("t", "o", 0, 1, "interrupted", False, reason="interrupted by SIGTERM")
    here = run_series(specs, jobs=1, task=lambda spec: stopped)  # the runner stopped the trial
    assert (here.results, here.interrupted, here.signum) == ([], True, signal.SIGTERM)
    assert run_series(specs[:2], jobs=1, task=terminated_between_trials).signum == 0


def test_the_trials_command_exits_143_on_sigterm(tmp_path: Path) -> None:
    from test_sweep import PAUSE_TREE, _group_gone, _start

    (tmp_path / "pause.yaml").write_text(PAUSE_TREE, encoding="utf-8")
    proc = _start(["trials", "--tree", "pause.yaml", "--object", "golf_ball", "--n", "50", "--jobs", "1",
                   "--out", str(tmp_path / "t")], tmp_path)
    time.sleep(2.0)  # loading, then trials under way
    os.kill(proc.pid, signal.SIGTERM)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 143, stderr
    assert "Traceback" not in stderr and _group_gone(proc.pid)
