"""The executor layer: --cluster parsing, worker deaths (retried once, then infrastructure), stopping.

The tasks here are module-level functions that a spawned worker imports from this file; they
build a result from the spec without running a tree, and die (``os._exit``) on cue: a spec's
``tree`` names a scratch folder where each attempt leaves a file.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import re
import signal
import socket
import subprocess
import sys
import threading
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
    from test_sweep import PAUSE_TREE, _group_gone, _start, _wait_for_rows

    # Trials of 100 s of tree time each (a few tenths of a second): under way, and far from done.
    (tmp_path / "pause.yaml").write_text(PAUSE_TREE.replace("pause_s: 2.0", "pause_s: 100"), encoding="utf-8")
    proc = _start(["trials", "--tree", "pause.yaml", "--object", "golf_ball", "--n", "50", "--jobs", "1",
                   "--out", str(tmp_path / "t")], tmp_path)
    _wait_for_rows(proc, tmp_path / "t" / "trials.partial.jsonl", 1)  # two trials finished
    os.kill(proc.pid, signal.SIGTERM)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 143, stderr
    assert "Traceback" not in stderr and _group_gone(proc.pid)


# -- a signal in every phase of a series ---------------------------------------------------------
# signal.raise_signal runs the Python handler before it returns: the signal lands exactly there.
def test_a_held_signal_waits_and_is_seen_whichever_handler_took_it() -> None:
    from bt_gripper.interrupts import held, pending

    before = signal.getsignal(signal.SIGTERM)
    with held() as outer:
        signal.raise_signal(signal.SIGTERM)  # noted, not raised
        assert outer.signum == signal.SIGTERM and pending() == signal.SIGTERM
        with held() as inner:
            assert inner.signum == signal.SIGTERM  # it was pending when the inner block began
    assert signal.getsignal(signal.SIGTERM) is before
    assert pending() == 0

    with held() as hold:
        taken: list[int] = []
        saved = signal.signal(signal.SIGINT, lambda signum, frame: taken.append(signum))
        signal.raise_signal(signal.SIGINT)  # a handler that tells nobody, like the runner's
        signal.signal(signal.SIGINT, saved)
        assert taken == [signal.SIGINT] and hold.signum == signal.SIGINT
        signal.raise_signal(signal.SIGTERM)
        assert hold.signum == signal.SIGINT  # the first one counts

    with held() as outer:
        with held():
            signal.raise_signal(signal.SIGTERM)
        assert outer.signum == signal.SIGTERM  # the inner block's signal counts for the outer one

    inherited: list[int] = []

    def elsewhere() -> None:  # another thread installs no handler and leaves the main thread's
        with held() as other:
            inherited.append(other.signum)

    with held() as outer:
        signal.raise_signal(signal.SIGINT)
        thread = threading.Thread(target=elsewhere)
        thread.start()
        thread.join()
        assert inherited == [signal.SIGINT] and pending() == signal.SIGINT
        assert signal.getsignal(signal.SIGTERM) == outer._note
    assert pending() == 0


def _raising_like_main(call):  # type: ignore[no-untyped-def]
    """``call()`` with main.py's handlers: a signal outside a held block raises Interrupted."""
    from bt_gripper.interrupts import raising

    with raising():
        return call()


def test_a_signal_after_the_last_trial_or_while_the_pool_closes_is_reported(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    specs = _specs(tmp_path, ["fine"], n=2)
    seen: list[TrialResult] = []

    def term_at_the_end(spec: TrialSpec, result: TrialResult) -> None:
        seen.append(result)
        if len(seen) == len(specs):
            signal.raise_signal(signal.SIGTERM)

    out = _raising_like_main(lambda: run_series(specs, jobs=2, task=scripted_task, on_result=term_at_the_end))
    assert (len(out.results), out.interrupted, out.signum) == (2, False, signal.SIGTERM)

    close = executor._Pool.close

    def close_signalled(self: executor._Pool) -> None:
        signal.raise_signal(signal.SIGTERM)
        close(self)

    monkeypatch.setattr(executor._Pool, "close", close_signalled)
    out = _raising_like_main(lambda: run_series(specs, jobs=2, task=scripted_task))
    assert (len(out.results), out.interrupted, out.signum) == (2, False, signal.SIGTERM)
    assert not multiprocessing.active_children()  # the workers were shut down all the same


def raises_interrupted(spec: TrialSpec) -> TrialResult:
    raise Interrupted(signal.SIGTERM)  # what main.py's handler, imported again by a worker, did


def test_a_worker_interrupted_by_its_own_handler_stops_the_series_without_raising_here(
    tmp_path: Path,
) -> None:
    out = run_series(_specs(tmp_path, ["fine"], n=3), jobs=2, task=raises_interrupted)
    assert (out.results, out.interrupted, out.signum) == ([], True, signal.SIGTERM)


def _wait_for(folder: Path, pattern: str, count: int) -> None:
    deadline = time.monotonic() + 30
    while len(list(folder.glob(pattern))) < count and time.monotonic() < deadline:
        time.sleep(0.02)


def stubborn_task(spec: TrialSpec) -> TrialResult:
    """``stubborn`` takes SIGTERM as a request to stop at the end of a long tick, as a runner
    does (its first attempt would last 30 s); ``waits`` waits until two of them run."""
    folder = Path(spec.tree)
    attempt = len(list(folder.glob(f"{spec.object_name}-{spec.index}-*"))) + 1
    if spec.object_name == "stubborn" and attempt == 1:
        signal.signal(signal.SIGTERM, lambda signum, frame: None)
    (folder / f"{spec.object_name}-{spec.index}-{attempt}-{os.getpid()}").touch()
    if spec.object_name == "waits":
        _wait_for(folder, "stubborn-*-1-*", 2)
    if spec.object_name == "stubborn" and attempt == 1:
        time.sleep(30)
    return TrialResult(spec.tree_name, spec.object_name, spec.index, spec.seed, "success", True)


def test_a_pool_ends_workers_that_take_sigterm_as_a_request_to_stop_later(tmp_path: Path) -> None:
    # A pool that broke (a worker died) ends the others with SIGTERM and waits for them.
    pool = executor._Pool(1, stubborn_task, executor.process_context())
    pool.submit(_specs(tmp_path, ["stubborn"])[0], 0)
    _wait_for(tmp_path, "stubborn-*-1-*", 1)
    for proc in executor._processes(pool.shared):
        proc.terminate()
    t0 = time.monotonic()
    pool.close()
    assert time.monotonic() - t0 < 15 and not multiprocessing.active_children()

    # A second signal cancels the trials in flight: ended at once, not at the end of the tick.
    folder = tmp_path / "again"
    folder.mkdir()
    specs = _specs(folder, ["waits"]) + _specs(folder, ["stubborn"], n=2)

    def term_twice(spec: TrialSpec, result: TrialResult) -> None:
        signal.raise_signal(signal.SIGTERM)
        signal.raise_signal(signal.SIGTERM)

    t0 = time.monotonic()
    out = run_series(specs, jobs=3, task=stubborn_task, on_result=term_twice)
    assert time.monotonic() - t0 < 20
    assert ([r.object for r in out.results], out.interrupted, out.signum) == (["waits"], True, signal.SIGTERM)
    assert not multiprocessing.active_children()


SPAWNED = """
import multiprocessing, signal
from bt_gripper.interrupts import raise_on_signals

raise_on_signals()  # as main.py does at import; a spawned worker runs this module again to start

def handlers(queue):
    term, interrupt = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)
    queue.put((term is signal.SIG_DFL, interrupt is signal.SIG_IGN))

if __name__ == "__main__":
    context = multiprocessing.get_context("spawn")
    queue = context.SimpleQueue()
    child = context.Process(target=handlers, args=(queue,))
    child.start()
    print(*queue.get())
    child.join()
"""


def test_a_pool_worker_dies_of_sigterm_and_ignores_ctrl_c_also_when_started_by_main_py(
    tmp_path: Path,
) -> None:
    from bt_gripper.interrupts import raising

    with raising():  # main.py's handlers, which a spawned worker gets by importing it again
        executor._worker_signals()
        assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    # ... and while it starts, before the pool's initializer runs:
    (tmp_path / "spawned.py").write_text(SPAWNED, encoding="utf-8")
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parent.parent)}
    done = subprocess.run(
        [sys.executable, "spawned.py"], capture_output=True, text=True, timeout=60, cwd=tmp_path, env=env
    )
    assert done.stdout.split() == ["True", "True"], done.stderr


def test_a_signal_while_a_local_cluster_starts_closes_it_and_raises(monkeypatch: pytest.MonkeyPatch) -> None:
    import distributed

    closed: list[str] = []

    class Starting:
        def __init__(self, **kwargs: object) -> None:
            signal.raise_signal(signal.SIGTERM)  # its worker processes are up by now

        def close(self) -> None:
            closed.append("cluster")

    class Client:
        def __init__(self, cluster: object) -> None:
            pass

        def run(self, function: object) -> None:
            pass

        def close(self) -> None:
            closed.append("client")

    monkeypatch.setattr(distributed, "LocalCluster", Starting)
    monkeypatch.setattr(distributed, "Client", Client)
    with pytest.raises(Interrupted) as stopped:
        _raising_like_main(lambda: executor.DaskSession(Cluster(None, 2)))
    assert stopped.value.signum == signal.SIGTERM and closed == ["client", "cluster"]


def test_waiting_for_a_scheduler_ends_on_a_signal_also_where_signals_are_held(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from bt_gripper.interrupts import held

    def silent_scheduler(address: str, timeout_s: float) -> None:
        signal.raise_signal(signal.SIGTERM)  # while it waits up to --cluster-timeout
        time.sleep(timeout_s)

    monkeypatch.setattr(executor, "_probe", silent_scheduler)
    t0 = time.monotonic()
    with held() as hold, pytest.raises(Interrupted):
        executor.DaskSession(Cluster("tcp://127.0.0.1:8786"), timeout_s=30.0)
    assert time.monotonic() - t0 < 10 and hold.signum == signal.SIGTERM


# -- the trials command: exit 143 whenever SIGTERM comes --------------------------------------------
def sigterm_at(
    monkeypatch: pytest.MonkeyPatch, owner: object, name: str, nth: int, *, per_object: bool = False
) -> None:
    """SIGTERM at the ``nth`` call of ``owner.name`` (``per_object``: its first call on each
    object counts, as ``Runner.finish``, which ``summary()`` calls again)."""
    real = getattr(owner, name)
    calls: list[object] = []

    def signalled(*args: object, **kwargs: object) -> object:
        if not (per_object and args[0] in calls):
            calls.append(args[0] if args else None)
            if len(calls) == nth:
                signal.raise_signal(signal.SIGTERM)
        return real(*args, **kwargs)

    monkeypatch.setattr(owner, name, signalled)


def sigterm_in_trial(monkeypatch: pytest.MonkeyPatch, phase: str, nth: int) -> None:
    """SIGTERM in ``phase`` of the ``nth`` trial that runs in this process."""
    from bt_gripper import app
    from bt_gripper.engine.runner import Runner

    if phase == "connect":  # interrupted before it ticks: no stop reason names the signal
        sigterm_at(monkeypatch, app, "make_robot", nth)
    else:  # "finish": the tree succeeded; the runner takes the signal and tells nobody
        sigterm_at(monkeypatch, Runner, "finish", nth, per_object=True)


def main_like_main_py(argv: list[str]) -> int:
    """The CLI in this process, with main.py's handling of signals."""
    from bt_gripper.cli import main

    try:
        return int(_raising_like_main(lambda: main(argv)))
    except Interrupted as exc:
        return exc.exit_status


@pytest.mark.parametrize("phase", ["connect", "finish", "report"])
def test_the_trials_command_exits_143_on_sigterm_in_every_phase(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], phase: str
) -> None:
    from test_sweep import PAUSE_TREE

    (tmp_path / "pause.yaml").write_text(PAUSE_TREE, encoding="utf-8")
    monkeypatch.chdir(tmp_path)
    if phase == "report":
        import bt_gripper.trials.report as report

        sigterm_at(monkeypatch, report, "write_jsonl", 1)
    else:
        sigterm_in_trial(monkeypatch, phase, 2)
    out = tmp_path / "t"
    argv = ["trials", "--tree", "pause.yaml", "--object", "golf_ball", "--n", "4", "--jobs", "1"]
    argv += ["--out", str(out)]
    assert main_like_main_py(argv) == 143
    finished = {"connect": 1, "finish": 2, "report": 4}[phase]
    assert f"interrupted: {finished} of 4 trials finished" in capsys.readouterr().err
    assert len((out / "trials.jsonl").read_text().splitlines()) == finished
    assert (out / "report.md").exists() and not (out / "trials.partial.jsonl").exists()
