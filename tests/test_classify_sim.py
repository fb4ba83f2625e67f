"""Simulated training data of the classifier: grasp frames, trial frames, jobs, and the shipped
model on the frames that singulation trials actually give ``classify``.

The trial tests run the real singulation tree in the simulated cell (about 1.3 s each); the
others stand fakes in for the renderer and the trial runner.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest
from test_classify import LABELS, args, fake_grasp_images, synth_pair

from bt_gripper.classify import DEFAULT_MODEL, PIXEL_MODEL
from bt_gripper.classify.model import load_model
from bt_gripper.commands import _classifier_data as data
from bt_gripper.commands import _sim_frames as sim_frames_module
from bt_gripper.commands import _sim_request as sim_request_module
from bt_gripper.commands import evaluate_classifier, render_dataset, train_classifier
from bt_gripper.engine.config import Config, load_config
from bt_gripper.trials import executor
from drivers.sim import contact
from drivers.sim.gelsight import GelSightRenderer


@pytest.fixture(scope="module")
def config() -> dict[str, object]:
    return load_config().data


@pytest.fixture
def fake_sim(monkeypatch: pytest.MonkeyPatch) -> dict[str, object]:
    """Fake grasp frames, and fake trials: odd trial indices drop the object (no frame)."""
    def fake_trial(config: dict[str, object],
                   task: sim_frames_module._Trial) -> tuple[list[data.SimFrame], str | None]:
        if task.index % 2:
            return [], "rub [rub]: object dropped during rub stroke 3"
        frame, reference = synth_pair(task.label, 500 + task.index)
        return [data.SimFrame(task.label, "trial", task.seed, task.index, frame, reference)], None

    monkeypatch.setattr(sim_frames_module, "grasp_images_function", lambda: fake_grasp_images)
    monkeypatch.setattr(sim_frames_module, "_run_trial", fake_trial)
    monkeypatch.setattr(sim_request_module, "_check_tree", lambda tree, config: None)
    return {"objects": {label: {} for label in LABELS}, "mpc": {"c_desired_px": 5500.0}}


def request(**kw: object) -> data.SimRequest:
    base: dict[str, object] = {"objects": LABELS, "seeds": range(0, 3), "jobs": 1}
    base.update(kw)
    return data.SimRequest(**base)  # type: ignore[arg-type]


# --------------------------------------------------------------------------- sources and options


def test_perception_area_measures_like_the_mpc_and_follows_the_reference() -> None:
    from bt_gripper.perception.config import TactileConfig
    from bt_gripper.perception.contact import ContactDetector
    from bt_gripper.perception.reference import Reference

    renderer = GelSightRenderer(seed=4)
    shape = (240, 320)
    ref_a = renderer.render(np.zeros(shape, np.float32))
    ref_b = GelSightRenderer(seed=9).render(np.zeros(shape, np.float32))
    frame = renderer.render(contact.sphere(6.0, 0.8, (0.5, -0.5)))
    measure = data.perception_area({})
    params = TactileConfig()
    detector = ContactDetector(Reference(ref_a.astype(np.float32), 1), params.contact,
                               mm_per_px=params.mm_per_px)
    area = measure(frame, ref_a)
    assert area == detector.measure(frame).area_px
    assert 2000 < area < 12000  # a 6 mm ball 0.8 mm deep: about pi * 2 * 6 * 0.8 mm2 = 30 mm2
    assert measure(ref_a, ref_a) == 0
    assert measure(frame, ref_b) != area  # a new reference is not measured against the old one


@pytest.mark.parametrize(("area", "passed"), [("perception", True), ("true", False)])
def test_grasp_frames_are_squeezed_to_the_chosen_area(monkeypatch: pytest.MonkeyPatch, area: str,
                                                      passed: bool) -> None:
    calls: list[bool] = []

    def spy(object_name: str, **kw: object) -> list[tuple[np.ndarray, np.ndarray]]:
        calls.append(callable(kw.get("measure_area")))
        return fake_grasp_images(object_name, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(sim_frames_module, "grasp_images_function", lambda: spy)
    config = {"objects": {"nut": {}}, "mpc": {"c_desired_px": 5500.0}}
    frames = list(data.sim_frames(request(objects=("nut",), area=area), config))
    assert [f.seed for f in frames] == [0, 1, 2]
    assert calls == [passed] * 3


def test_grasp_setpoints_spread_over_the_area_range(monkeypatch: pytest.MonkeyPatch) -> None:
    setpoints: list[float] = []

    def spy(object_name: str, *, target_area_px: float, **kw: object) -> list[object]:
        setpoints.append(target_area_px)
        return fake_grasp_images(object_name, target_area_px=target_area_px, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(sim_frames_module, "grasp_images_function", lambda: spy)
    config = {"objects": {"nut": {}}, "mpc": {"c_desired_px": 4000.0}}
    list(data.sim_frames(request(objects=("nut",), seeds=range(40), area_range=(0.5, 2.0)), config))
    assert config["mpc"]["c_desired_px"] == 4000.0  # the caller's config is left alone
    assert 2000.0 <= min(setpoints) < 2600.0 and 6500.0 < max(setpoints) <= 8000.0
    assert 0.3 < np.mean(np.array(setpoints) < 4000.0) < 0.7  # log-uniform: half below 1x
    assert setpoints[:5] == [4000.0 * data.area_factor_for("nut", s, (0.5, 2.0)) for s in range(5)]
    setpoints.clear()
    list(data.sim_frames(request(objects=("nut",), area_range=(1.0, 1.0)), config))
    assert setpoints == [4000.0] * 3


@pytest.mark.parametrize(("text", "bounds"), [("0.35:1.8", (0.35, 1.8)), ("1", (1.0, 1.0))])
def test_area_range_parses(text: str, bounds: tuple[float, float]) -> None:
    assert data.parse_area_range(text) == bounds


def test_frames_come_in_a_fixed_order_whatever_the_jobs(
    fake_sim: dict[str, object], monkeypatch: pytest.MonkeyPatch
) -> None:
    # The fakes are monkeypatched here: forked workers inherit them (production pools spawn).
    monkeypatch.setattr(executor, "START_METHOD", "fork")
    one = list(data.sim_frames(request(trials=4), fake_sim))
    two = list(data.sim_frames(request(trials=4, jobs=2), fake_sim))
    assert [f.name for f in one] == [f.name for f in two]
    assert all(np.array_equal(a.frame, b.frame) for a, b in zip(one, two, strict=True))
    kinds = [f.source for f in one]
    assert kinds == ["grasp"] * 9 + ["trial"] * 6  # grasps first; trials 1 and 3 dropped
    assert [f.label for f in one[:3]] == ["dimpled_ball"] * 3


def test_trial_seeds_are_those_of_the_trials_command(fake_sim: dict[str, object]) -> None:
    from bt_gripper.trials.plan import trial_seed

    frames = [f for f in data.sim_frames(request(trials=3, trial_seed=42), fake_sim) if f.source == "trial"]
    assert [(f.label, f.index, f.seed) for f in frames[:2]] == [
        ("dimpled_ball", 0, trial_seed(42, "dimpled_ball", 0)),
        ("dimpled_ball", 2, trial_seed(42, "dimpled_ball", 2)),
    ]
    assert frames[0].name == f"dimpled_ball trial 0 (seed {frames[0].seed})"
    assert frames[0].stem == f"t000_{frames[0].seed}"


# The options' types and ranges (--n -1, --jobs 0, --area guess, ...) are the parser's:
# tests/test_hostile_tactile.py runs them through main.py.
@pytest.mark.parametrize(("kw", "says"), [
    ({"seeds": "none", "trials": 0}, "--seeds: error: --seeds none and --n 0: no simulated frames"),
    ({"area_range": "2:1"},
     "--area-range: error: '2:1': expected LO:HI (or one factor) with 0 < LO <= HI <= 10"),
    ({"area_range": "x"}, "--area-range: error: 'x'"),
    ({"seeds": "0:100000", "count": 100}, "--seeds: error: simulated frames: 30000000 is above the cap"),
])
def test_simulated_data_options_are_checked(fake_sim: dict[str, object], tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str], kw: dict[str, object],
                                            says: str) -> None:
    assert render_dataset.run(args(out=str(tmp_path / "x"), **kw), Config(fake_sim)) == 2
    assert says in capsys.readouterr().err


def test_a_tree_without_classify_is_refused(config: dict[str, object], tmp_path: Path) -> None:
    tree = tmp_path / "no_classify.yaml"
    tree.write_text("name: no_classify\nroot:\n  skill: home\n", encoding="utf-8")
    with pytest.raises(data.SimDataError, match="has no classify skill"):
        sim_request_module._check_tree(str(tree), config)
    with pytest.raises(data.SimDataError, match=r"--tree absent\.yaml"):
        sim_request_module._check_tree("absent.yaml", config)


# --------------------------------------------------------------------------- the commands


def test_training_records_the_trials_and_those_without_a_frame(fake_sim: dict[str, object], tmp_path: Path,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "m.json"
    run = args(from_sim=True, out=str(out), seeds="0:6", trials=4, trial_seed=9)
    assert train_classifier.run(run, Config(fake_sim)) == 0
    meta = json.loads(out.read_text())["training"]
    assert meta["area"] == "perception" and meta["area_range"] == "0.35:1.8"
    assert meta["trials"] == {"tree": "singulation.yaml", "per_object": 4, "series_seed": 9,
                              "without_frame": 6}
    assert meta["samples_per_class"] == {label: 6 + 2 for label in LABELS}
    text = capsys.readouterr().out
    assert "6 trial(s) did not hold the object up to classify" in text
    assert "object dropped during rub stroke 3" in text


def test_evaluation_scores_each_kind_of_frame(fake_sim: dict[str, object], tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    model = tmp_path / "m.json"
    assert train_classifier.run(args(from_sim=True, out=str(model), seeds="0:8"), Config(fake_sim)) == 0
    status = evaluate_classifier.run(args(from_sim=True, model=str(model), seeds="60:63", trials=4,
                                          out_dir=str(tmp_path)), Config(fake_sim))
    assert status == 0
    report = json.loads((tmp_path / "evaluation.json").read_text())
    by_source = report["by_source"]
    assert by_source["grasp"]["frames"] == 9 and by_source["trial"]["frames"] == 6
    for kind in ("grasp", "trial"):
        matrix = np.array(by_source[kind]["matrix"])
        assert matrix.sum() == by_source[kind]["frames"]
        assert np.trace(matrix) == by_source[kind]["correct"]
    assert np.array_equal(np.array(by_source["grasp"]["matrix"]) + np.array(by_source["trial"]["matrix"]),
                          np.array(report["matrix"]))
    assert "trial frames:" in capsys.readouterr().out


def test_render_dataset_names_trial_frames_apart(fake_sim: dict[str, object], tmp_path: Path) -> None:
    from bt_gripper.classify.dataset import scan

    out = tmp_path / "sim"
    assert render_dataset.run(args(out=str(out), objects="nut", seeds="3:5", trials=2), Config(fake_sim)) == 0
    names = [s.frame_path.name for s in scan(out)]
    assert names[:2] == ["s00003_0.png", "s00004_0.png"]
    assert len(names) == 3 and names[2].startswith("t000_")


# --------------------------------------------------------------------------- real trials


def test_the_captured_frame_is_the_one_classify_reads(config: dict[str, object]) -> None:
    """The stand-in takes exactly the frame and reference the real classify skill sees."""
    from bt_gripper import app
    from bt_gripper.engine.clock import VirtualClock
    from bt_gripper.engine.config import Config
    from bt_gripper.engine.loader import TreeLoader
    from bt_gripper.engine.records import Recorder
    from bt_gripper.engine.registry import builtin_registry

    seed = 31337
    run = dict(config, seed=seed, sim={**config["sim"], "object": "pla_ball_1"})  # type: ignore[dict-item]
    tree = TreeLoader(builtin_registry(), run).load(data.DEFAULT_TREE)
    done = app.execute(tree, Config(run), clock=VirtualClock(), recorder=Recorder(None), max_seconds=120)
    probabilities = done.runner.blackboard.get("classification.probabilities")
    assert probabilities is not None, done.result.failure
    task = sim_frames_module._Trial("pla_ball_1", 0, seed, data.DEFAULT_TREE)
    (frame,), why = sim_frames_module._run_trial(config, task)
    assert why is None and frame.source == "trial"
    again = load_model(PIXEL_MODEL).classify(frame.frame, frame.reference).probabilities  # the skill's
    assert again == pytest.approx(probabilities, abs=1e-12)


@pytest.fixture(scope="module")
def trial_frames(config: dict[str, object]) -> list[data.SimFrame]:
    """The classify frame of trial 0 of series 0 for each object (the shipped models' trials
    used series 7001)."""
    missing: list[str] = []
    objects = tuple(load_model(DEFAULT_MODEL).class_names)
    frames = list(data.sim_frames(request(objects=objects, seeds=range(0), trials=1, trial_seed=0), config,
                                  on_missing=lambda n, why: missing.append(n)))
    assert len(frames) >= 8, missing  # the nuts drop in some trials
    return frames


@pytest.mark.parametrize("path", [DEFAULT_MODEL, PIXEL_MODEL], ids=["contact features", "pixels"])
def test_shipped_models_name_the_objects_in_singulation_trials(trial_frames: list[data.SimFrame],
                                                               path: Path) -> None:
    model = load_model(path)
    assert model.training["trials"]["series_seed"] != 0
    wrong = [f"{f.label} as {p.label}" for f in trial_frames
             if (p := model.classify(f.frame, f.reference)).label != f.label]
    assert len(wrong) <= 1, wrong


def test_training_command_help_names_the_regeneration() -> None:
    text = train_classifier.__doc__ or ""
    assert ("python main.py train-classifier --from-sim --arch features --out "
            "bt_gripper/classify/models/default.json") in text
    assert "python main.py train-classifier --from-sim --out bt_gripper/classify/models/pixels.json" in text
    parser = argparse.ArgumentParser()
    train_classifier.configure_parser(parser)
    defaults = parser.parse_args(["--from-sim", "--out", "x.json"])
    model = load_model(DEFAULT_MODEL)
    assert model.training["seeds"] == defaults.seeds and model.training["count"] == defaults.count
    assert model.training["trials"]["per_object"] == defaults.trials
    assert model.training["trials"]["series_seed"] == defaults.trial_seed
