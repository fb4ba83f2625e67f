"""The trials command: seeds, success rule, parallel = sequential, the report, Ctrl-C, the operator.

The trees here are made of engine nodes only and read the trial's seed and object from the
config, so the tests do not depend on the physics of the simulated cell: seeds listed under
``test.drop_seeds`` fail "the rub", seeds under ``test.confuse_seeds`` are labelled peanut.
"""

from __future__ import annotations

import csv
import io
import json
import multiprocessing
import os
import signal
from pathlib import Path
from typing import Any

import cv2
import pytest
from doubles import FakeRobot

import bt_gripper.app
from bt_gripper import settings
from bt_gripper.cli import main
from bt_gripper.engine.loader import TreeLoader
from bt_gripper.engine.registry import builtin_registry
from bt_gripper.sections import Field, Integer, Section
from bt_gripper.trials import report
from bt_gripper.trials.confusion import NO_LABEL, confusion
from bt_gripper.trials.operator import run_with_operator
from bt_gripper.trials.plan import PlanError, TrialSpec, plan_trials, select_objects, trial_seed
from bt_gripper.trials.pool import run_series
from bt_gripper.trials.progress import ProgressBar
from bt_gripper.trials.trial import TrialResult, held_through_rub, run_trial

OBJECTS = ["almond", "golf_ball", "strawberry"]  # given out of Table I order on purpose


class FakeSeeds(Section):
    """``test:``: the trial seeds the fake trees drop in the rub and label wrong."""

    drop_seeds: list[Integer] = Field(default_factory=list)
    confuse_seeds: list[Integer] = Field(default_factory=list)
N = 2
SEED = 7

FAKE_SINGULATION = """\
name: fake_singulation
root:
  sequence:
    children:
      - set: {key: trial.seed, value: $config.seed}
      - wait: {seconds: 0.1}
      - selector:
          name: rub
          children:
            - inverter: {child: {check: {key: trial.seed, in: $config.test.drop_seeds}}}
            - force_failure: {child: {set: {key: rub.cycles_done, value: 1}}}
      - set: {key: rub.cycles_done, value: 3}
      - selector:
          name: classify
          children:
            - sequence:
                children:
                  - check: {key: trial.seed, in: $config.test.confuse_seeds}
                  - set: {key: classification.label, value: peanut}
            - set: {key: classification.label, value: $config.sim.object}
      - set: {key: classification.confidence, value: 0.75}
"""
# The "no-hold variant": also drops every strawberry.
FAKE_NO_HOLD = FAKE_SINGULATION.replace("name: fake_singulation", "name: fake_no_hold").replace(
    "      - set: {key: rub.cycles_done, value: 3}",
    "      - inverter: {child: {check: {key: trial.object, equals: strawberry}}}\n"
    "      - set: {key: rub.cycles_done, value: 3}",
).replace(
    "      - set: {key: trial.seed, value: $config.seed}",
    "      - set: {key: trial.seed, value: $config.seed}\n"
    "      - set: {key: trial.object, value: $config.sim.object}",
)

DROPPED = [("strawberry", 1), ("almond", 0)]  # (object, trial index) that drop in the main tree
CONFUSED = [("golf_ball", 0)]  # labelled peanut


def _seeds(pairs: list[tuple[str, int]]) -> list[int]:
    return [trial_seed(SEED, o, i) for o, i in pairs]


@pytest.fixture
def cell(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A folder with cfg.yaml, the two fake trees and a FakeRobot behind app.make_robot."""
    (tmp_path / "cfg.yaml").write_text(
        f"backend: sim\nrate_hz: 60\nseed: {SEED}\n"
        f"records: {{dir: {tmp_path / 'runs'}}}\nsim: {{object: null}}\n"
        f"test: {{drop_seeds: {_seeds(DROPPED)}, confuse_seeds: {_seeds(CONFUSED)}}}\n",
        encoding="utf-8",
    )
    (tmp_path / "fake.yaml").write_text(FAKE_SINGULATION, encoding="utf-8")
    (tmp_path / "no_hold.yaml").write_text(FAKE_NO_HOLD, encoding="utf-8")
    monkeypatch.setattr(bt_gripper.app, "make_robot", lambda cfg, now: FakeRobot())
    monkeypatch.chdir(tmp_path)
    # The fake trees' own section (drop and confusion seeds); the real cell has no such section.
    monkeypatch.setitem(settings._MORE, "test", FakeSeeds)
    return tmp_path


def _specs(cell: Path, tree: str = "fake.yaml", name: str = "fake_singulation") -> list[TrialSpec]:
    return plan_trials([(str(cell / tree), name)], OBJECTS, N, SEED, config_paths=(str(cell / "cfg.yaml"),))


def _comparable(results: list[TrialResult]) -> list[dict[str, Any]]:
    return [{k: v for k, v in r.to_json().items() if k != "wall_time_s"} for r in results]


def _csv(path: Path) -> list[dict[str, str]]:
    return list(csv.DictReader(io.StringIO(path.read_text(encoding="utf-8"))))


# -- plan --------------------------------------------------------------------------------------
def test_trial_seeds_are_a_function_of_series_object_and_index_only() -> None:
    seeds = {(s, o, i): trial_seed(s, o, i) for s in (0, 1) for o in OBJECTS for i in range(15)}
    assert len(set(seeds.values())) == len(seeds)
    assert all(0 <= v < 2**31 for v in seeds.values())
    assert trial_seed(0, "almond", 3) == trial_seed(0, "almond", 3)
    # Planning more objects or another tree does not move anyone's seeds.
    few = plan_trials([("a.yaml", "a")], ["almond"], 3, 0)
    many = plan_trials([("a.yaml", "a"), ("b.yaml", "b")], ["almond", "peanut"], 5, 0)
    by_key = {(s.tree_name, s.object_name, s.index): s.seed for s in many}
    assert [s.seed for s in few] == [by_key[("a", "almond", i)] for i in range(3)]
    assert [by_key[("a", "almond", i)] for i in range(5)] == [by_key[("b", "almond", i)] for i in range(5)]


def test_select_objects() -> None:
    catalogue = {o: {} for o in ("golf_ball", "custom_cube", "almond", "tree_seed_1")}
    assert select_objects("all", catalogue) == ["tree_seed_1", "almond", "golf_ball", "custom_cube"]
    assert select_objects(None, catalogue) == select_objects("all", catalogue)
    assert select_objects("golf_ball, almond", catalogue) == ["almond", "golf_ball"]
    assert select_objects("sphere", None) == ["sphere"]  # no catalogue: names are the sim's business
    with pytest.raises(PlanError, match=r"unknown object 'almnd'.*has: golf_ball, custom_cube"):
        select_objects("almnd", catalogue)
    with pytest.raises(PlanError, match="no object catalogue"):
        select_objects("all", {})
    with pytest.raises(PlanError, match="named twice"):
        select_objects("almond,almond", catalogue)


# -- one trial ---------------------------------------------------------------------------------
@pytest.fixture
def rub_tree(tmp_path: Path) -> Any:
    """A tree holding the real rub skill with its output renamed (it is never ticked here)."""
    path = tmp_path / "r.yaml"
    path.write_text(
        "name: r\nroot:\n  sequence:\n    children:\n"
        "      - skill: rub\n        with: {cycles: 3}\n        out: {cycles_done: my.count}\n",
        encoding="utf-8",
    )
    return TreeLoader(builtin_registry(), {"rate_hz": 60}).load(str(path))


def test_success_is_the_rub_reaching_its_cycles_under_its_output_key(rub_tree: Any) -> None:
    (rub,) = [n for n in rub_tree.iter_nodes() if getattr(n, "kind", "") == "skill"]
    # Never started (failed before the rub): not held, whatever the tree's result.
    assert not held_through_rub(rub_tree, {"my.count": 3}, succeeded=True)
    rub.params = {"cycles": 3}  # what the node holds once it started
    assert held_through_rub(rub_tree, {"my.count": 3}, succeeded=False)  # a later step failed: held
    assert not held_through_rub(rub_tree, {"my.count": 2}, succeeded=False)  # dropped in cycle 3
    assert not held_through_rub(rub_tree, {"rub.cycles_done": 3}, succeeded=True)  # the renamed key counts


def test_without_a_rub_skill_success_is_the_tree_succeeding(cell: Path) -> None:
    config = {"seed": 1, "sim": {"object": "almond"}, "test": {"drop_seeds": [1], "confuse_seeds": [1]}}
    tree = TreeLoader(builtin_registry(), config).load(str(cell / "fake.yaml"))
    assert held_through_rub(tree, {}, succeeded=True)
    assert not held_through_rub(tree, {"rub.cycles_done": 3}, succeeded=False)


def test_run_trial_collects_outcome_reason_label_and_times(cell: Path) -> None:
    specs = {(s.object_name, s.index): s for s in _specs(cell)}
    dropped, confused = specs[DROPPED[0]], specs[CONFUSED[0]]
    r = run_trial(dropped)
    assert (r.outcome, r.held, r.label) == ("failure", False, None)
    assert "rub" in (r.node or "") and r.reason and r.reason.startswith(r.node or "")
    assert r.failure_time_s == pytest.approx(0.1, abs=0.02) and r.tree_time_s == pytest.approx(0.1, abs=0.02)
    r = run_trial(confused)
    assert (r.outcome, r.held, r.label, r.confidence) == ("success", True, "peanut", 0.75)
    assert r.ticks == 7 and r.wall_time_s > 0


def test_trial_config_is_load_config_with_the_trial_overrides(cell: Path) -> None:
    from bt_gripper.engine.config import load_config
    from bt_gripper.trials.trial import trial_config

    spec = _specs(cell)[3]
    fault = {"kind": "camera_stall", "at_s": 99}
    spec = TrialSpec(**{**spec.__dict__, "sets": ("rate_hz=30",), "overrides": {"faults": [fault]}})
    for _ in range(2):  # the second one comes from the per-process cache
        cfg = trial_config(spec)
        expected = load_config([str(cell / "cfg.yaml")], ["rate_hz=30"], spec.config_overrides())
        assert cfg.data == expected.data
        got = (cfg.data["seed"], cfg.data["sim"]["object"], cfg.data["rate_hz"])
        assert got == (spec.seed, "golf_ball", 30)
    cfg.data["sim"]["object"] = "changed"  # a trial's changes do not leak into the next one
    assert trial_config(spec).data["sim"]["object"] == "golf_ball"


def test_a_broken_trial_is_an_error_outcome_not_an_exception(cell: Path) -> None:
    spec = TrialSpec(
        tree=str(cell / "fake.yaml"),
        tree_name="fake_singulation",
        object_name="almond",
        index=0,
        seed=1,
        config_paths=(str(cell / "cfg.yaml"),),
        sets=("rate_hz=0",),
    )
    r = run_trial(spec)
    assert (r.outcome, r.held, r.counted) == ("error", False, True)
    assert "rate_hz" in (r.reason or "")


# -- many trials -------------------------------------------------------------------------------
def test_results_do_not_depend_on_the_number_of_jobs(cell: Path) -> None:
    specs = _specs(cell)
    seen: list[str] = []
    here = run_series(specs, jobs=1)
    fork = multiprocessing.get_context("fork")  # the workers inherit the FakeRobot patch
    pooled = run_series(specs, jobs=2, mp_context=fork, on_result=lambda s, r: seen.append(r.trial_id))
    assert not here.interrupted and not pooled.interrupted
    assert _comparable(here.results) == _comparable(pooled.results)
    assert [r.trial_id for r in pooled.results] == [s.trial_id for s in specs]  # plan order
    assert sorted(seen) == sorted(s.trial_id for s in specs)
    assert [(r.object, r.index) for r in here.results if not r.held] == [("almond", 0), ("strawberry", 1)]


def test_interrupt_in_the_pool_returns_what_finished_and_cancels_the_rest(cell: Path) -> None:
    specs = _specs(cell) * 4  # 24 trials: plenty left when the first one comes back

    def ctrl_c(spec: TrialSpec, result: TrialResult) -> None:
        raise KeyboardInterrupt

    outcome = run_series(specs, jobs=2, mp_context=multiprocessing.get_context("fork"), on_result=ctrl_c)
    assert outcome.interrupted
    assert 1 <= len(outcome.results) < len(specs)


def test_ctrl_c_during_a_sequential_trial_stops_the_series(
    cell: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    class SignallingRobot(FakeRobot):
        def step(self, dt_s: float) -> None:
            super().step(dt_s)
            if self.steps == 3:
                os.kill(os.getpid(), signal.SIGINT)  # the runner turns it into a clean stop

    robots = iter([FakeRobot(), SignallingRobot()])
    made: list[FakeRobot] = []

    def make(cfg: Any, now: Any) -> FakeRobot:
        made.append(next(robots))
        return made[-1]

    monkeypatch.setattr(bt_gripper.app, "make_robot", make)
    outcome = run_series(_specs(cell), jobs=1)
    assert outcome.interrupted and len(outcome.results) == 1
    assert made[1].safe_stops == 1 and ("close", "robot") in made[1].commands


# -- the command and its report ----------------------------------------------------------------
def test_trials_command_writes_the_table_i_report(cell: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = ["trials", "--tree", "fake.yaml", "--config", "cfg.yaml", "--n", str(N), "--jobs", "1"]
    # Three of the shipped catalogue's ten (cfg.yaml layers over it), named out of Table I order.
    assert main([*args, "--object", ",".join(OBJECTS), "--out", "rep"]) == 0
    out = cell / "rep"
    captured = capsys.readouterr()
    assert "4/6 trials held the object" in captured.out  # no progress bar into a pipe
    assert {p.name for p in out.iterdir()} == {
        "report.md", "table.md", "table.csv", "failures.md", "failures.csv", "trials.jsonl", "summary.json",
        "confusion-fake_singulation.csv", "confusion-fake_singulation.png", "confusion-fake_singulation.svg",
        "successes.png", "successes.svg",
    }
    rows = {(r["scope"], r["name"]): r for r in _csv(out / "table.csv")}
    assert [n for s, n in rows if s == "object"] == ["almond", "strawberry", "golf_ball"]  # Table I order
    def ratio(scope: str, name: str) -> tuple[str, str]:
        return rows[(scope, name)]["successes"], rows[(scope, name)]["trials"]

    assert ratio("object", "almond") == ("1", "2")
    assert rows[("object", "golf_ball")]["success_pct"] == "100.0"
    assert ratio("group", "sphere-like") == ("2", "2")
    assert ratio("group", "non-spherical") == ("2", "4")
    assert rows[("all", "all")]["success_pct"] == "66.7"
    table = (out / "table.md").read_text()
    assert "| strawberry | large | non-spherical | 1/2 (50.0%) | 9/15 (60.0%) |" in table
    assert "| **sphere-like** | 1 object |  | 2/2 (100.0%) | 14/15 (93.3%) |" in table
    failures = _csv(out / "failures.csv")
    assert [(f["object"], f["index"]) for f in failures] == [("almond", "0"), ("strawberry", "1")]
    assert all("rub" in f["node"] and f["reason"] for f in failures)
    lines = (out / "trials.jsonl").read_text().splitlines()
    assert len(lines) == 6 and json.loads(lines[0])["seed"] == trial_seed(SEED, "almond", 0)
    matrix = _csv(out / "confusion-fake_singulation.csv")
    golf = next(r for r in matrix if r["true \\ predicted"] == "golf_ball")
    assert (golf["golf_ball"], golf["peanut"]) == ("1", "1")
    image = cv2.imread(str(out / "confusion-fake_singulation.png"))
    assert image is not None and image.shape[0] > 150 and image.shape[1] > 150
    assert "| inverter: inverted: check succeeded | 2 |" in (out / "report.md").read_text()


def test_compare_runs_both_trees_on_the_same_seeds_side_by_side(cell: Path) -> None:
    args = ["trials", "--tree", "fake.yaml", "--compare", "no_hold.yaml", "--config", "cfg.yaml"]
    args += ["--n", str(N), "--jobs", "1", "--object", "strawberry,golf_ball"]
    assert main([*args, "--out", "cmp"]) == 0
    out = cell / "cmp"
    results = report.read_jsonl(out / "trials.jsonl")
    by_tree = {t: [r.seed for r in results if r.tree == t] for t in ("fake_singulation", "fake_no_hold")}
    assert by_tree["fake_singulation"] == by_tree["fake_no_hold"] and len(by_tree["fake_no_hold"]) == 4
    table = (out / "table.md").read_text()
    head = "| object | class | shape | fake_singulation | fake_no_hold | Δ fake_singulation - fake_no_hold |"
    assert head in table
    assert "| strawberry | large | non-spherical | 1/2 (50.0%) | 0/2 (0.0%) | +50.0 pp | 1 |" in table
    assert (out / "confusion-fake_no_hold.png").exists() and (out / "confusion-fake_singulation.png").exists()


def test_bad_input_exits_2(cell: Path, capsys: pytest.CaptureFixture[str]) -> None:
    base = ["trials", "--config", "cfg.yaml", "--no-record"]
    assert main([*base, "--tree", "fake.yaml", "--object", "almnd"]) == 2
    assert "unknown object 'almnd'" in capsys.readouterr().err
    assert main([*base, "--tree", "fake.yaml", "--compare", "fake.yaml"]) == 2
    assert "same name" in capsys.readouterr().err
    assert main([*base, "--tree", "nope.yaml"]) == 2
    assert "tree file not found" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_:  # argparse: one usage line
        main([*base, "--tree", "fake.yaml", "--n", "0"])
    assert exit_.value.code == 2 and "argument --n: expected a number >= 1" in capsys.readouterr().err


def test_records_failed_keeps_the_run_record_of_failed_trials_only(cell: Path) -> None:
    args = ["trials", "--tree", "fake.yaml", "--config", "cfg.yaml", "--n", "1", "--jobs", "1"]
    assert main([*args, "--object", "almond,golf_ball", "--out", "rec", "--record", "failed"]) == 0
    (kept,) = (cell / "rec" / "records" / "fake_singulation").iterdir()
    assert kept.name == "almond-000"
    events = [json.loads(line) for line in (kept / "events.jsonl").read_text().splitlines()]
    assert events[0]["kind"] == "start" and events[-1]["kind"] == "end"
    assert json.loads((kept / "summary.json").read_text())["outcome"] == "failure"


# -- report pieces -----------------------------------------------------------------------------
def test_paper_numbers_and_fisher_test() -> None:
    sphere = ["tree_seed_1", "tree_seed_2", "soft_ball", "pla_ball_1", "pla_ball_2", "pla_ball_3"]
    sphere.append("golf_ball")
    everything = [*sphere, "almond", "peanut", "strawberry"]
    assert report.paper_count("group", "sphere-like", everything) == report.Count(99, 105)
    # The paper's text says 114/150; its table's cells sum to 129/150 (the report says so).
    assert report.paper_count("all", "all", everything) == report.Count(129, 150)
    assert "114/150" in report.table_markdown([], ["t"], everything)
    assert report.paper_count("all", "all", ["almond", "cube"]) is None
    assert report.fisher_p(report.Count(15, 15), report.Count(15, 15)) == pytest.approx(1.0)
    assert report.fisher_p(report.Count(15, 15), report.Count(3, 15)) < 1e-3


def test_failures_list_drops_and_trees_that_failed_after_the_rub() -> None:
    base = {"tree": "t", "index": 0, "seed": 1}
    results = [
        TrialResult(**base, object="almond", outcome="failure", held=False, reason="t/rub [rub]: dropped"),
        TrialResult(**base, object="peanut", outcome="failure", held=True, reason="t/classify: no model"),
        TrialResult(**base, object="golf_ball", outcome="success", held=True),
        TrialResult(**base, object="cube", outcome="interrupted", held=False, reason="interrupted"),
    ]
    assert [r.object for r in report.failures(results)] == ["almond"]
    text = report.failures_markdown(results)
    assert text.index("t/rub [rub]: dropped") < text.index("failed afterwards") < text.index("no model")
    assert "interrupted" not in text and "golf_ball" not in text


def test_confusion_columns_cover_unknown_and_missing_labels() -> None:
    cm = confusion([("almond", "almond"), ("almond", "peanut"), ("almond", None), ("golf_ball", "golf_ball")],
                   ["almond", "golf_ball"])
    assert cm.cols == ("almond", "golf_ball", "peanut", NO_LABEL)
    assert cm.counts.tolist() == [[1, 0, 1, 1], [0, 1, 0, 0]]
    assert (cm.correct, cm.total) == (2, 4)


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_bar_is_drawn_on_a_terminal_and_silent_into_a_pipe() -> None:
    for stream in (io.StringIO(), _Tty()):
        bar = ProgressBar(20, stream=stream)
        for i in range(20):
            bar.update(held=i % 4 != 0)
        bar.close()
        text = stream.getvalue()
        if isinstance(stream, _Tty):
            assert "20/20" in text and "ok=15" in text and "fail=5" in text
        else:
            assert text == ""


# -- the real backend: operator in the loop ----------------------------------------------------
@pytest.fixture
def real_cell(cell: Path) -> Path:
    """configs/hardware.yaml (backend: real) with the test's keys layered on top."""
    # On the real backend the trials do not set sim.object; the fake tree labels from it.
    text = (cell / "cfg.yaml").read_text().replace("backend: sim\n", "")
    text = text.replace("sim: {object: null}", "sim: {object: golf_ball}")
    (cell / "real.yaml").write_text(text, encoding="utf-8")
    return cell


HARDWARE = str(Path(__file__).resolve().parent.parent / "configs" / "hardware.yaml")


def test_real_backend_asks_the_operator_and_records_the_answers(
    real_cell: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    prompts: list[str] = []
    answers = iter([
        "", "y", "y",  # trial 0: ran; held; the operator calls the label peanut right
        "maybe", "s",  # trial 1: a bad answer is asked again; skipped
        "", "n",  # trial 2: ran and succeeded, but the operator saw it drop
    ])

    def fake_input(prompt: str = "") -> str:
        prompts.append(prompt)
        return next(answers)

    monkeypatch.setattr("builtins.input", fake_input)
    args = ["trials", "--tree", "fake.yaml", "--config", HARDWARE, "--config", "real.yaml", "--n", "3"]
    args += ["--object", "golf_ball"]
    assert main([*args, "--jobs", "4", "--out", "real"]) == 0
    assert "reset the scene: bury 'golf_ball'" in prompts[0]
    assert "hold 'golf_ball' through the rub? [Y/n]" in prompts[1]
    assert "label 'peanut' correct? [y/N]" in prompts[2]  # the default: what the run concluded
    assert len(prompts) == 7 and "please answer" in capsys.readouterr().out
    results = report.read_jsonl(real_cell / "real" / "trials.jsonl")
    assert [r.outcome for r in results] == ["success", "skipped", "success"]
    assert [r.held for r in results] == [True, False, False]
    assert results[0].operator == {"held": True, "auto_held": True, "label_correct": True, "answered": True}
    assert results[2].operator == {"held": False, "auto_held": True, "label_correct": None, "answered": True}
    assert results[0].tree_time_s >= 0.1  # on the wall clock
    rows = {(r["scope"], r["name"]): r for r in _csv(real_cell / "real" / "table.csv")}
    assert (rows[("object", "golf_ball")]["successes"], rows[("object", "golf_ball")]["trials"]) == ("1", "2")
    notes = (real_cell / "real" / "report.md").read_text()
    assert "the operator said held = False, the run said True" in notes
    assert "the label 'peanut' is correct" in notes


def test_end_of_input_stops_the_operator_series_and_keeps_what_ran(cell: Path) -> None:
    answers = iter([""])

    def ask(prompt: str) -> str:
        try:
            return next(answers)
        except StopIteration:
            raise EOFError from None

    said: list[str] = []
    specs = [s for s in _specs(cell) if s.object_name == "golf_ball"]
    outcome = run_with_operator(specs, ask=ask, say=said.append)
    assert outcome.interrupted and [r.operator["answered"] for r in outcome.results] == [False]
    assert outcome.results[0].held  # judged by the run alone
    assert "series stopped by the operator" in said[-1]
