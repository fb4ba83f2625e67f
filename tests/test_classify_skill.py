"""The ``classify`` skill in the simulated cell, tick by tick (DryRun on a virtual clock).

The cell holds an 8 mm ball between the fingers; the tree waits 1 s with the gripper open (the
test averages the no-contact frames of that second into ``tactile.reference``, as
``capture_reference`` does), squeezes to 14.5 mm, and classifies. The model is trained here
on rendered presses of that ball and of an elliptical nut.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from bt_gripper.classify import PIXEL_MODEL
from bt_gripper.classify.dataset import scan
from bt_gripper.classify.features import FeatureParams
from bt_gripper.classify.pixel_model import Gate, fit_pixels
from bt_gripper.classify.train import feature_matrix, fit, pixel_matrix
from bt_gripper.engine.config import load_config
from bt_gripper.engine.harness import RUNNING, SUCCESS, DryRun
from bt_gripper.engine.runner import RunResult
from drivers import make_robot
from drivers.sim import contact
from drivers.sim.gelsight import GelSightRenderer
from skills.classify import DEFAULT_MODEL_PARAM, resolve_path

SHAPE = (240, 320)


def _press(label: str, seed: int) -> tuple[str, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    renderer = GelSightRenderer(seed=seed)
    center = (float(rng.uniform(-2, 2)), float(rng.uniform(-2, 2)))
    depth = float(rng.uniform(0.4, 1.2))
    if label == "ball_8mm":
        h = contact.sphere(8.0, depth, center)
    else:
        h = contact.ellipsoid((7.0, 4.0, 5.0), depth, center, float(rng.uniform(0, 180)))
    return label, renderer.render(h), renderer.render(np.zeros(SHAPE, np.float32))


@pytest.fixture(scope="module")
def model_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    triples = [_press(label, seed) for label in ("ball_8mm", "nut") for seed in range(12)]
    x, labels = feature_matrix(triples, FeatureParams())
    path = tmp_path_factory.mktemp("skill_model") / "ball_or_nut.json"
    fit(x, labels).save(path)
    return path


@pytest.fixture(scope="module")
def pixel_model_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    triples = [_press(label, seed) for label in ("ball_8mm", "nut") for seed in range(12)]
    x, labels = pixel_matrix(triples, gate=Gate(), copies=1)
    path = tmp_path_factory.mktemp("skill_pixel_model") / "ball_or_nut_pixels.json"
    fit_pixels(x, labels, components=8).save(path)
    return path


def dry_run(model: str, *, width_mm: float = 14.5, extra: str = "", out: str = "",
            roots: tuple[str, ...] = (), sets: dict[str, Any] | None = None) -> DryRun:
    # classify reads models and saves frames only inside allowed folders: this test's own
    # temporary folders are named as roots (skills.classify.*_roots).
    allowed = [str(Path(model).parent), *roots]
    cfg = load_config(None, [], {"sim.scene": [{"type": "sphere", "radius_mm": 8.0}], "sim.object": None,
                                 "skills.classify.model_roots": allowed,
                                 "skills.classify.save_roots": allowed, **(sets or {})})
    robot = make_robot(cfg.settings, now=lambda: 0.0)
    robot.connect()
    text = textwrap.dedent(f"""\
        name: classify_test
        root:
          sequence:
            children:
              - delay:
                  seconds: 1.0
                  child: {{skill: open_gripper, with: {{width_mm: {width_mm}, speed_mm_s: 50}}}}
              - skill: classify
                with: {{model: "{model}"{extra}}}
                {out}
        """)
    return DryRun.from_text(text, config=cfg.data, robot=robot)


def capture_reference(run: DryRun, dtype: Any = np.float32) -> None:
    """Averages the no-contact frames between 0.5 s and 0.9 s, as capture_reference does."""
    frames = []
    while run.time < 0.9:
        assert run.tick() is RUNNING
        if run.time >= 0.5:
            frames.append(run.runner.robot.tactile.latest().image.astype(np.float32))
    mean = np.mean(frames, axis=0)
    run.bb.set("tactile.reference", mean.astype(np.float32) if dtype is np.float32 else
               np.clip(np.rint(mean), 0, 255).astype(np.uint8))


def failed_in_classify(result: RunResult) -> bool:
    return result.outcome == "failure" and result.failure is not None and result.failure.skill == "classify"


@pytest.mark.parametrize("dtype", [np.float32, np.uint8])
def test_classify_names_the_held_ball(model_path: Path, dtype: Any) -> None:
    run = dry_run(str(model_path), out="out: {label: result.label}")
    capture_reference(run, dtype)
    run.run_until("classify", SUCCESS, max_ticks=300)
    assert run.status() is SUCCESS
    assert run.bb["result.label"] == "ball_8mm"
    confidence = run.bb["classification.confidence"]
    assert 0.5 < confidence <= 1.0
    probs = run.bb["classification.probabilities"]
    assert set(probs) == {"ball_8mm", "nut"}
    assert probs["ball_8mm"] == pytest.approx(confidence)
    assert "ball_8mm" in run.feedback("classify")


def test_without_a_reference_it_fails_and_says_what_to_run(model_path: Path) -> None:
    run = dry_run(str(model_path))
    assert failed_in_classify(run.run())
    assert "run capture_reference before classify" in run.failure_line()
    assert not run.bb.exists("classification.label")


@pytest.mark.parametrize("kind", ["features", "pixels"])
def test_with_nothing_on_the_gel_it_answers_no_contact(model_path: Path, pixel_model_path: Path,
                                                      kind: str) -> None:
    run = dry_run(str(model_path if kind == "features" else pixel_model_path), width_mm=30.0)
    capture_reference(run)
    assert failed_in_classify(run.run())
    assert "no contact visible in the tactile frame" in run.failure_line()
    assert run.bb["classification.label"] == "no_contact"


def test_low_confidence_answers_unknown_and_keeps_the_probabilities(model_path: Path) -> None:
    run = dry_run(str(model_path), extra=", min_confidence: 1.0")
    capture_reference(run)
    assert failed_in_classify(run.run())
    assert "below min_confidence 1" in run.failure_line()
    assert run.bb["classification.label"] == "unknown"
    probs = run.bb["classification.probabilities"]
    assert max(probs, key=probs.get) == "ball_8mm"
    assert run.bb["classification.confidence"] == pytest.approx(probs["ball_8mm"])


@pytest.mark.parametrize(("least", "label"), [(0.999999, "unknown"), (0.5, "ball_8mm")])
def test_the_threshold_comes_from_the_settings_where_the_node_says_none(
        pixel_model_path: Path, least: float, label: str) -> None:
    run = dry_run(str(pixel_model_path), sets={"skills.classify.min_confidence": least})
    capture_reference(run)
    run.run()
    assert run.bb["classification.label"] == label


def test_the_pixel_model_names_the_held_ball(pixel_model_path: Path) -> None:
    run = dry_run(str(pixel_model_path), out="out: {label: result.label}")
    capture_reference(run)
    run.run_until("classify", SUCCESS, max_ticks=300)
    assert run.bb["result.label"] == "ball_8mm"
    assert 0.5 < run.bb["classification.confidence"] <= 1.0


@pytest.mark.parametrize("keep", [True, False])
def test_keep_frames_puts_the_frame_and_its_reference_in_the_run_record(
        pixel_model_path: Path, tmp_path: Path, keep: bool) -> None:
    run = dry_run(str(pixel_model_path), sets={"skills.classify.keep_frames": keep})
    run.runner.ctx.run_dir = tmp_path / "run"
    capture_reference(run)
    run.run()
    kept = sorted(p.name for p in (tmp_path / "run" / "tactile").glob("*.png")) if keep else []
    assert len(kept) == (2 if keep else 0)
    assert not keep or (kept[0].endswith(".png") and kept[1] == kept[0].replace(".png", ".reference.png"))
    assert keep or not (tmp_path / "run").exists()


def test_a_missing_model_fails_at_start(tmp_path: Path) -> None:
    run = dry_run(str(tmp_path / "absent.json"))
    capture_reference(run)
    assert failed_in_classify(run.run())
    assert "cannot load the classifier model" in run.failure_line()
    assert "absent.json: model file not found" in run.failure_line()


def test_save_dir_collects_a_data_set_sample(model_path: Path, tmp_path: Path) -> None:
    run = dry_run(str(model_path), extra=f', save_dir: "{tmp_path / "data"}", save_label: golf_ball',
                  roots=(str(tmp_path),))
    capture_reference(run)
    assert run.run().outcome == "success", run.failure_line()
    samples = scan(tmp_path / "data")
    assert [s.label for s in samples] == ["golf_ball"]
    assert samples[0].reference_path.name.endswith(".reference.png")


def test_onnx_model_runs_through_the_same_skill(tmp_path: Path) -> None:
    onnx_test = pytest.importorskip("test_classify_onnx")
    path = onnx_test.build_onnx(tmp_path / "const.onnx", np.zeros((3, 2)), np.array([0.0, np.log(3.0)]))
    meta = {**onnx_test.BLUE_RED, "class_names": ["ball_8mm", "nut"]}
    path.with_name(path.name + ".json").write_text(json.dumps(meta))
    run = dry_run(str(path))
    capture_reference(run)
    assert run.run().outcome == "success", run.failure_line()
    assert run.bb["classification.label"] == "nut"
    assert run.bb["classification.confidence"] == pytest.approx(0.75, abs=1e-6)


def test_default_model_parameter_is_the_shipped_pixel_model() -> None:
    assert resolve_path(DEFAULT_MODEL_PARAM) == PIXEL_MODEL


def test_importing_the_skill_loads_no_heavy_library() -> None:
    code = "import sys, skills.classify; print(sorted(m for m in ('cv2', 'sklearn') if m in sys.modules))"
    root = Path(__file__).resolve().parent.parent
    out = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize(("param", "value"), [
    ("model", "/etc/hostname"),
    ("model", "bt_gripper/classify/models/../../../pyproject.toml"),
    ("save_dir", "/tmp"),
    ("save_dir", "../outside"),
])
def test_model_and_save_dir_are_confined_to_their_folders(model_path: Path, param: str,
                                                          value: str) -> None:
    cfg = load_config(None, [], {"sim.scene": [{"type": "sphere", "radius_mm": 8.0}],
                                 "sim.object": None})
    robot = make_robot(cfg.settings, now=lambda: 0.0)
    robot.connect()
    model = DEFAULT_MODEL_PARAM if param == "save_dir" else value
    extra = f', save_dir: "{value}"' if param == "save_dir" else ""
    text = f'name: t\nroot:\n  skill: classify\n  with: {{model: "{model}"{extra}}}\n'
    run = DryRun.from_text(text, config=cfg.data, robot=robot)
    run.runner.setup()
    run.bb.set("tactile.reference", np.zeros((240, 320, 3), np.float32))
    result = run.run(max_ticks=3)
    assert result.outcome == "failure" and result.failure is not None
    reason = result.failure.reason
    assert f"classify.{param} '{value}' is outside the allowed folders" in reason
    assert f"skills.classify.{'model' if param == 'model' else 'save'}_roots" in reason
