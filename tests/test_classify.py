"""Tactile classifier: features, the JSON model, data folders, training and evaluation commands.

Frames come from the simulated GelSight renderer pressing simple shapes (a small ball, an
elliptical "nut", a big dimpled ball) at seeded positions, angles and depths, so the tests need
no data files. ``synth_pair`` is shared with the other test_classify_* modules.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from bt_gripper.classify import DEFAULT_MODEL
from bt_gripper.classify.dataset import DatasetError, read_image, save_sample, scan, write_image
from bt_gripper.classify.features import (
    FeatureParams,
    NoContactError,
    contact_mask,
    extract_features,
    feature_names,
)
from bt_gripper.classify.model import FeatureModel, ModelError, load_model
from bt_gripper.classify.report import confusion_png, evaluate
from bt_gripper.classify.train import feature_matrix, fit
from bt_gripper.commands import _sim_frames as sim_frames_module
from bt_gripper.commands import evaluate_classifier, train_classifier
from bt_gripper.engine.config import Config, config_of
from drivers.sim import contact
from drivers.sim.gelsight import GelSightRenderer

SHAPE = (240, 320)
LABELS = ("dimpled_ball", "nut", "small_ball")


def dimpled(radius_mm: float, indent_mm: float, center: tuple[float, float], angle_deg: float,
            pitch_mm: float = 1.6, depth_mm: float = 0.12) -> np.ndarray:
    """A ball whose surface carries a grid of dimples (turned by ``angle_deg``)."""
    h = contact.sphere(radius_mm, indent_mm, center)
    x, y = contact.pixel_grid_mm()
    a = math.radians(angle_deg)
    u = (x - center[0]) * math.cos(a) - (y - center[1]) * math.sin(a)
    v = (x - center[0]) * math.sin(a) + (y - center[1]) * math.cos(a)
    dimples = depth_mm * np.clip(np.cos(2 * np.pi * u / pitch_mm) * np.cos(2 * np.pi * v / pitch_mm), 0, None)
    return np.where(h > 0, np.clip(h - dimples.astype(np.float32), 0, None), 0).astype(np.float32)


def height_map(label: str, rng: np.random.Generator) -> np.ndarray:
    center = (float(rng.uniform(-2.5, 2.5)), float(rng.uniform(-2.0, 2.0)))
    angle = float(rng.uniform(0, 180))
    if label == "small_ball":
        return contact.sphere(5.0, float(rng.uniform(0.4, 0.8)), center)
    if label == "nut":
        return contact.ellipsoid((7.0, 4.0, 5.0), float(rng.uniform(0.4, 0.8)), center, angle)
    if label == "dimpled_ball":
        return dimpled(20.0, float(rng.uniform(0.3, 0.6)), center, angle)
    raise ValueError(label)


def synth_pair(label: str, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A rendered frame of ``label`` and a no-contact reference (one frame, as saved by hand)."""
    renderer = GelSightRenderer(seed=seed)
    reference = renderer.render(np.zeros(SHAPE, np.float32))
    return renderer.render(height_map(label, np.random.default_rng(seed))), reference


def write_folder(root: Path, seeds: range) -> Path:
    """A data folder using all three reference rules: own file, per label, top level."""
    top_ref = GelSightRenderer(seed=999).render(np.zeros(SHAPE, np.float32))
    write_image(root / "reference.png", top_ref)
    for label in LABELS:
        for seed in seeds:
            frame, reference = synth_pair(label, seed * 7 + LABELS.index(label))
            if label == "nut":
                save_sample(root, label, f"{seed:03d}", frame, reference)
            else:
                write_image(root / label / f"{seed:03d}.png", frame)
                if label == "small_ball":
                    write_image(root / label / "reference.png", reference)
    return root


@pytest.fixture(scope="module")
def train_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_folder(tmp_path_factory.mktemp("train"), range(0, 14))


@pytest.fixture(scope="module")
def held_out_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_folder(tmp_path_factory.mktemp("held_out"), range(100, 108))


def args(**kw: object) -> argparse.Namespace:
    base = {"data": None, "from_sim": False, "hidden": [], "c": 1.0, "alpha": 1e-3, "objects": "all",
            "seeds": "0:2", "count": 1, "threshold_grey": None, "grain_share": 0.5, "out_dir": None,
            "min_accuracy": 0.0, "area": "perception", "area_range": "0.35:1.8", "trials": 0,
            "trial_seed": 7001, "tree": "singulation.yaml", "jobs": 1, "from_runs": None, "train": None,
            # the contact-feature model: the tests of this file are about it (the pixel model's
            # are in test_classify_pixels.py)
            "arch": "features", "augment": 3, "components": 96, "augment_seed": 0}
    base.update(kw)
    return argparse.Namespace(**base)


@pytest.fixture(scope="module")
def trained_model(train_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("model") / "model.json"
    assert train_classifier.run(args(data=str(train_dir), out=str(out)), Config({})) == 0
    return out


# --------------------------------------------------------------------------- features


def test_contact_mask_covers_the_pressed_area() -> None:
    frame, reference = synth_pair("small_ball", 1)
    h = height_map("small_ball", np.random.default_rng(1))
    found = contact_mask(frame, reference)
    true_px = np.count_nonzero(h > 0)
    assert found.blobs == 1
    assert found.area_px == pytest.approx(true_px, rel=0.25)
    # Most of the true contact lies inside the mask.
    assert np.count_nonzero((h > 0) & (found.mask > 0)) >= 0.9 * true_px


@pytest.mark.parametrize("blank", ["no_contact", "black"])
def test_no_contact_is_reported_with_numbers(blank: str) -> None:
    renderer = GelSightRenderer(seed=3)
    reference = renderer.render(np.zeros(SHAPE, np.float32))
    frame = renderer.render(np.zeros(SHAPE, np.float32))
    if blank == "black":  # the camera's first frames; all change, no contact shape at all
        frame = np.zeros_like(frame)
    why = r"100% of the image changed" if blank == "black" else r"contact px \(need 150\)"
    with pytest.raises(NoContactError, match=r"no contact visible.*" + why):
        extract_features(frame, reference)


def test_features_do_not_depend_on_position_or_angle() -> None:
    renderer = GelSightRenderer(seed=5)
    reference = renderer.render(np.zeros(SHAPE, np.float32))
    a = extract_features(renderer.render(contact.ellipsoid((7, 4, 5), 0.6, (-2, -1), 10)), reference)
    b = extract_features(renderer.render(contact.ellipsoid((7, 4, 5), 0.6, (2, 1.5), 75)), reference)
    other = extract_features(renderer.render(contact.sphere(5, 0.6, (-2, -1))), reference)
    names = feature_names()
    for key in ("area_frac", "axis_ratio", "major_frac", "mag_p90"):
        i = names.index(key)
        assert b[i] == pytest.approx(a[i], rel=0.08), key
    i = names.index("axis_ratio")
    assert abs(other[i] - a[i]) > 0.2  # a ball is round, the nut is not


def test_other_frame_sizes_are_resized_and_float_references_accepted() -> None:
    frame, reference = synth_pair("nut", 11)
    base = extract_features(frame, reference)
    big = extract_features(cv2.resize(frame, (640, 480)), cv2.resize(reference, (640, 480)))
    as_float = extract_features(frame, reference.astype(np.float32))
    assert as_float == pytest.approx(base)
    names = feature_names()
    for key in ("area_frac", "axis_ratio"):
        assert big[names.index(key)] == pytest.approx(base[names.index(key)], rel=0.1)


@pytest.mark.parametrize(("frame", "reference", "match"), [
    (np.zeros((240, 320, 3), np.uint8), np.zeros((120, 160, 3), np.uint8), "differ in size"),
    (np.zeros((240, 320), np.uint8), np.zeros((240, 320), np.uint8), "HxWx3"),
    ("frame.png", np.zeros((240, 320, 3), np.uint8), "image array"),
])
def test_bad_images_are_rejected(frame: object, reference: np.ndarray, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        extract_features(frame, reference)  # type: ignore[arg-type]


def test_feature_params_check_their_values() -> None:
    with pytest.raises(ValueError, match=r"features.threshold_grey: expected > 0, got -1"):
        FeatureParams(threshold_grey=-1)
    with pytest.raises(ValueError, match=r"features.speed: unknown feature parameter"):
        FeatureParams.from_dict({"speed": 1})


# --------------------------------------------------------------------------- data folders


def test_scan_finds_frames_and_their_references(train_dir: Path) -> None:
    samples = scan(train_dir)
    assert [s.label for s in samples].count("nut") == 14
    by_label = {s.label: s for s in samples}
    assert by_label["nut"].reference_path.name.endswith(".reference.png")  # its own
    assert by_label["small_ball"].reference_path == train_dir / "small_ball" / "reference.png"
    assert by_label["dimpled_ball"].reference_path == train_dir / "reference.png"
    assert not any("reference" in s.frame_path.name for s in samples)


def test_scan_explains_what_is_missing(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="not a folder"):
        scan(tmp_path / "absent")
    with pytest.raises(DatasetError, match="no label folders"):
        scan(tmp_path)
    (tmp_path / "almond").mkdir()
    with pytest.raises(DatasetError, match=r"almond: no frames"):
        scan(tmp_path)
    frame, _ = synth_pair("nut", 1)
    write_image(tmp_path / "almond" / "session_1" / "a.png", frame)
    with pytest.raises(DatasetError, match=r"a.png: no reference image: put a no-contact frame"):
        scan(tmp_path)
    (tmp_path / "almond" / "session_1" / "b.png").write_bytes(b"not an image")
    write_image(tmp_path / "almond" / "reference.png", frame)
    samples = scan(tmp_path)  # the reference one folder up serves the session
    assert len(samples) == 2
    with pytest.raises(DatasetError, match=r"b.png: the image is not an image file that can be read"):
        read_image(samples[1].frame_path)


# --------------------------------------------------------------------------- training, model file


def test_trained_model_classifies_held_out_frames(trained_model: Path, held_out_dir: Path,
                                                  tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    status = evaluate_classifier.run(args(data=str(held_out_dir), model=str(trained_model),
                                          out_dir=str(tmp_path), min_accuracy=0.9), Config({}))
    out = capsys.readouterr().out
    assert status == 0, out
    report = json.loads((tmp_path / "evaluation.json").read_text())
    assert report["accuracy"] >= 0.9
    assert report["frames"] == 24
    assert report["labels"] == list(LABELS)
    assert "precision  recall" in out and "accuracy" in out
    # The pixel baseline beside the model, cross-validated on the same frames.
    assert "baseline (PCA + logistic regression on pixels" in out
    assert report["baseline"]["how"]
    png = cv2.imread(str(tmp_path / "confusion.png"))
    assert png is not None and png.shape[0] > 100


def test_evaluation_below_min_accuracy_fails(trained_model: Path, tmp_path: Path) -> None:
    # Every frame of the "nut" folder relabelled as an unknown object: at best 2/3 right.
    data = tmp_path / "data"
    for label, seed in (("nut", 1), ("pebble", 2), ("small_ball", 3)):
        frame, reference = synth_pair("nut" if label == "pebble" else label, seed)
        save_sample(data, label, "x", frame, reference)
    runs = tmp_path / "runs"
    status = evaluate_classifier.run(args(data=str(data), model=str(trained_model), min_accuracy=0.9),
                                     config_of({"records": {"dir": str(runs)}}))
    assert status == 1
    # Default output place: a new run folder, never next to the model.
    assert not list(trained_model.parent.glob("*.confusion.png"))
    (run,) = runs.glob("*-evaluate-classifier")
    assert (run / "confusion.png").is_file()
    report = json.loads((run / "evaluation.json").read_text())
    assert "pebble" in report["labels"]
    assert any(m["true"] == "pebble" for m in report["misclassified"])


def test_training_is_deterministic_and_the_file_round_trips(train_dir: Path, trained_model: Path,
                                                            tmp_path: Path) -> None:
    again = tmp_path / "again.json"
    assert train_classifier.run(args(data=str(train_dir), out=str(again)), Config({})) == 0
    assert again.read_bytes() == trained_model.read_bytes()
    model = load_model(trained_model)
    assert isinstance(model, FeatureModel)
    assert model.class_names == LABELS
    frame, reference = synth_pair("nut", 4242)
    p = model.classify(frame, reference)
    assert p.label == "nut"
    assert sum(p.probabilities.values()) == pytest.approx(1.0)
    assert p.confidence == max(p.probabilities.values())


@pytest.mark.parametrize("hidden", [(), (12,)])
def test_numpy_inference_matches_scikit_learn(hidden: tuple[int, ...]) -> None:
    from sklearn.linear_model import LogisticRegression
    from sklearn.neural_network import MLPClassifier
    from sklearn.preprocessing import StandardScaler

    rng = np.random.default_rng(0)
    n = len(feature_names())
    x = rng.normal(size=(60, n))
    labels = ["a" if v > 0 else "b" for v in x[:, 0] + 0.3 * x[:, 1]]  # two classes: one logit
    model = fit(x, labels, hidden=hidden, c=2.0, alpha=1e-2, seed=3)
    xs = StandardScaler().fit_transform(x)
    if hidden:
        ref = MLPClassifier(hidden_layer_sizes=hidden, alpha=1e-2, max_iter=3000, random_state=3, tol=1e-5,
                            n_iter_no_change=30)
    else:
        ref = LogisticRegression(C=2.0, max_iter=5000, tol=1e-6)
    ref.fit(xs, [0 if v == "a" else 1 for v in labels])
    assert model.predict_proba(x) == pytest.approx(ref.predict_proba(xs), abs=1e-9)


def test_features_skip_frames_without_contact() -> None:
    frame, reference = synth_pair("nut", 1)
    skipped: list[int] = []
    x, labels = feature_matrix([("nut", frame, reference), ("nut", reference, reference)], FeatureParams(),
                               on_skip=lambda i, why: skipped.append(i))
    assert x.shape == (1, len(feature_names())) and labels == ["nut"] and skipped == [1]


def _model_json(trained_model: Path) -> dict[str, object]:
    return json.loads(trained_model.read_text())


@pytest.mark.parametrize(("change", "match"), [
    ({"format": "something"}, "not a bt-gripper tactile classifier"),
    ({"format_version": 9}, "format_version 9 is not supported"),
    ({"feature_version": 0}, "retrain it with train-classifier"),
    ({"class_names": ["a", "b"]}, "the last layer has 3 outputs for 2 class_names"),
    ({"normalisation": {"mean": [0.0], "scale": [1.0]}},
     r"normalisation.mean: expected \d+ numbers \(one per feature\), got a list of 1"),
    ({"layers": [{"weights": [[1.0]], "bias": [0.0], "activation": "softmax"}]},
     r"layers\[0\].weights: expected \d+ rows \(one per input\), got a list of 1"),
    ({"features": {"threshold_grey": "high"}}, "features.threshold_grey: expected a number"),
])
def test_bad_model_files_are_refused_with_the_field(trained_model: Path, tmp_path: Path,
                                                    change: dict[str, object], match: str) -> None:
    data = _model_json(trained_model)
    data.update(change)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    with pytest.raises(ModelError, match=match):
        load_model(bad)


def test_unreadable_model_files(tmp_path: Path) -> None:
    with pytest.raises(ModelError, match="model file not found"):
        load_model(tmp_path / "absent.json")
    (tmp_path / "broken.json").write_text("{")
    with pytest.raises(ModelError, match=r"broken.json:1:2: the model file is not valid JSON"):
        load_model(tmp_path / "broken.json")
    (tmp_path / "model.pkl").write_bytes(b"\x80\x04")
    with pytest.raises(ModelError, match="unknown model type"):
        load_model(tmp_path / "model.pkl")


def test_training_needs_two_labels_and_a_json_name(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    frame, reference = synth_pair("nut", 1)
    save_sample(tmp_path / "one", "nut", "a", frame, reference)
    none = Config({})  # reading a data folder, the command reads no configuration
    assert train_classifier.run(args(data=str(tmp_path / "one"), out=str(tmp_path / "m.json")), none) == 1
    assert "at least two labels" in capsys.readouterr().err
    assert train_classifier.run(args(data=str(tmp_path / "one"), out=str(tmp_path / "m.npz")), none) == 2
    assert train_classifier.run(args(data=str(tmp_path / "absent"), out=str(tmp_path / "m.json")), none) == 2
    assert "not a folder" in capsys.readouterr().err
    bad = args(data=str(tmp_path / "one"), out=str(tmp_path / "m.json"), threshold_grey=-2.0)
    assert train_classifier.run(bad, Config({})) == 2
    err = capsys.readouterr().err
    assert "--threshold-grey: error: features.threshold_grey: expected > 0, got -2.0" in err


def test_shipped_model_knows_the_ten_objects_from_held_out_grasps() -> None:
    from bt_gripper.commands._classifier_data import perception_area
    from bt_gripper.engine.config import load_config
    from drivers.sim.objects.grasp_dataset import grasp_images

    model = load_model(DEFAULT_MODEL)
    cfg = load_config()
    config = cfg.data
    assert sorted(model.class_names) == sorted(config["objects"])
    assert model.training.get("data") == "simulated cell"
    assert model.training.get("seeds") == "0:100"  # the seeds below are held out
    assert model.training.get("area") == "perception"
    measure = perception_area(config)
    wrong = []
    for name in model.class_names:
        for seed in (5000, 5001):
            (frame, reference), = grasp_images(name, seed=seed, settings=cfg.settings,
                                               target_area_px=config["mpc"]["c_desired_px"], grains=0,
                                               count=1, measure_area=measure)
            p = model.classify(frame, reference)
            if p.label != name:
                wrong.append(f"{name} seed {seed} as {p.label} ({p.confidence:.2f})")
    assert len(wrong) <= 2, wrong  # held-out grasps in any pose: about 92 % right


# --------------------------------------------------------------------------- report


def test_confusion_matrix_precision_recall_and_picture() -> None:
    ev = evaluate(["a", "a", "b", "b", "b"], ["a", "b", "b", "b", "a"], ["a", "b", "c"])
    assert ev.matrix.tolist() == [[1, 1, 0], [1, 2, 0], [0, 0, 0]]
    assert ev.accuracy == pytest.approx(3 / 5)
    assert ev.precision()[:2] == pytest.approx([0.5, 2 / 3])
    assert ev.recall()[:2] == pytest.approx([0.5, 2 / 3])
    assert math.isnan(ev.precision()[2]) and " - " in ev.table().splitlines()[3] + " "
    with pytest.raises(ValueError, match="'d' is not among"):
        evaluate(["a"], ["d"], ["a", "b"])


def _picture(labels: list[str]) -> np.ndarray:
    """The confusion PNG of a perfect classification over ``labels``, decoded (BGR)."""
    img = cv2.imdecode(np.frombuffer(confusion_png(evaluate(labels, labels, labels), "title"), np.uint8),
                       cv2.IMREAD_COLOR)
    assert img is not None
    return img


def test_the_confusion_picture_is_sized_for_its_classes_and_shaded_in_viridis() -> None:
    two = _picture(["a", "b"])
    ten = _picture([f"object_{i}" for i in range(10)])
    long = _picture(["a", "an object with a very long name indeed"])
    assert min(two.shape[:2]) >= 400  # readable at 100 %: 10 pt text, cells of 1.5 in
    assert ten.shape[0] > two.shape[0] and ten.shape[1] > two.shape[1]
    assert long.shape[0] > two.shape[0]  # the turned long name is drawn whole, below the matrix
    # A diagonal of 100 %: viridis' yellow end (253, 231, 37 in RGB); no red of the old picture.
    yellow = np.all(np.abs(two.astype(int) - (37, 231, 253)) < 12, axis=2)
    assert yellow.sum() > 10_000
    red = (two[:, :, 2] > 200) & (two[:, :, 1] < 80) & (two[:, :, 0] < 80)
    assert not red.any()


def test_matplotlib_is_imported_only_to_draw() -> None:
    import subprocess
    import sys

    code = ("import sys; import bt_gripper.commands.evaluate_classifier, bt_gripper.classify.report; "
            "print('matplotlib' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=Path(__file__).resolve().parents[1]).stdout
    assert out.strip() == "False"


# --------------------------------------------------------------------------- simulated data source


def fake_grasp_images(object_name: str, *, seed: int, config: dict[str, object],
                      target_area_px: float = 5500.0, grains: int = 0, count: int = 1,
                      measure_area: object = None) -> list[tuple[np.ndarray, np.ndarray]]:
    """Stands in for the simulated cell's grasp_images (same signature)."""
    assert "objects" in config and target_area_px > 0
    pairs = [synth_pair(object_name, seed * 31 + k) for k in range(count)]
    if measure_area is not None:  # what the squeeze would be set by: a press measures > 0 px
        assert callable(measure_area) and all(measure_area(f, r) > 0 for f, r in pairs)
    return pairs


@pytest.fixture
def fake_sim(monkeypatch: pytest.MonkeyPatch) -> Config:

    monkeypatch.setattr(sim_frames_module, "grasp_images_function", lambda: fake_grasp_images)
    return Config({"objects": {label: {} for label in LABELS}, "mpc": {"c_desired_px": 5500.0}})


def test_render_dataset_writes_a_folder_that_scan_reads(fake_sim: Config, tmp_path: Path) -> None:
    from bt_gripper.commands import render_dataset

    out = tmp_path / "sim"
    status = render_dataset.run(args(out=str(out), objects="nut,small_ball", seeds="3:6", count=2), fake_sim)
    assert status == 0
    samples = scan(out)
    assert [s.label for s in samples] == ["nut"] * 6 + ["small_ball"] * 6
    assert samples[0].frame_path.name == "s00003_0.png"
    frame, reference = fake_grasp_images("nut", seed=3, config=fake_sim.data)[0]
    assert np.array_equal(read_image(samples[0].frame_path), frame)
    assert np.array_equal(read_image(samples[0].reference_path), reference)


@pytest.mark.parametrize(("kw", "says"), [
    ({"objects": "nut,pebble"},
     "--object: error: unknown object 'pebble'; known: dimpled_ball, nut, small_ball"),
    ({"seeds": "5:5"}, "--seeds: error: '5:5': expected 0 <= START < STOP"),
    ({"seeds": "a:b"}, "expected START:STOP with integers"),
    ({"area_range": "nan"}, "--area-range: error: 'nan': expected LO:HI"),
])
def test_simulated_data_options_are_checked(fake_sim: Config, tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str], kw: dict[str, object],
                                            says: str) -> None:
    from bt_gripper.commands import render_dataset

    assert render_dataset.run(args(out=str(tmp_path / "x"), **kw), fake_sim) == 2
    assert says in capsys.readouterr().err


def test_train_and_evaluate_from_sim(fake_sim: Config, tmp_path: Path) -> None:
    out = tmp_path / "sim_model.json"
    assert train_classifier.run(args(from_sim=True, out=str(out), seeds="0:8"), fake_sim) == 0
    meta = json.loads(out.read_text())["training"]
    assert meta["data"] == "simulated cell" and meta["seeds"] == "0:8"
    assert meta["samples_per_class"] == {label: 8 for label in LABELS}
    status = evaluate_classifier.run(args(from_sim=True, model=str(out), seeds="50:54", min_accuracy=0.9,
                                          out_dir=str(tmp_path)), fake_sim)
    assert status == 0
    assert json.loads((tmp_path / "evaluation.json").read_text())["frames"] == 12


def test_grains_are_drawn_per_object_and_seed() -> None:
    from bt_gripper.commands._classifier_data import grains_for

    draws = [grains_for("almond", seed, 0.5) for seed in range(400)]
    assert draws == [grains_for("almond", seed, 0.5) for seed in range(400)]
    with_grains = [g for g in draws if g]
    assert 0.4 < len(with_grains) / len(draws) < 0.6
    assert min(with_grains) == 1 and max(with_grains) == 3
    assert all(grains_for("almond", seed, 0.0) == 0 for seed in range(50))


def test_the_command_line_runs_evaluate_classifier(trained_model: Path, held_out_dir: Path, tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    from bt_gripper.cli import main

    status = main(["evaluate-classifier", "--data", str(held_out_dir), "--model", str(trained_model),
                   "--out", str(tmp_path)])
    assert status == 0
    assert "accuracy" in capsys.readouterr().out
    assert (tmp_path / "confusion.png").is_file()
    missing = str(tmp_path / "x.onnx")
    assert main(["evaluate-classifier", "--data", str(held_out_dir), "--model", missing]) == 2
    assert "model file not found" in capsys.readouterr().err


def test_baseline_trained_on_the_training_folder(trained_model: Path, train_dir: Path, held_out_dir: Path,
                                                  tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    status = evaluate_classifier.run(args(data=str(held_out_dir), model=str(trained_model),
                                          train=str(train_dir), out_dir=str(tmp_path)), Config({}))
    out = capsys.readouterr().out
    assert status == 0, out
    report = json.loads((tmp_path / "evaluation.json").read_text())
    assert report["baseline"]["how"] == str(train_dir)
    assert 0.0 <= report["baseline"]["accuracy"] <= 1.0
    lo, hi = report["baseline"]["accuracy_95"]
    assert lo <= report["baseline"]["accuracy"] <= hi
    assert f"trained on {train_dir}): " in out
    # Without --train the baseline learns from the frames the model records: the same ones.
    assert evaluate_classifier.run(args(data=str(held_out_dir), model=str(trained_model),
                                        out_dir=str(tmp_path / "own")), Config({})) == 0
    own = json.loads((tmp_path / "own" / "evaluation.json").read_text())
    assert own["baseline"]["how"] == f"the model's training folder {train_dir.resolve()}"
    assert own["baseline"]["accuracy"] == report["baseline"]["accuracy"]
    assert own["baseline"]["matrix"] == report["baseline"]["matrix"]
    assert own["accuracy"] == report["accuracy"] and "baseline recall" in capsys.readouterr().out


def test_wilson_interval() -> None:
    from bt_gripper.commands.evaluate_classifier import wilson

    lo, hi = wilson(564, 818)  # the 0.689
    assert (round(lo, 3), round(hi, 3)) == (0.657, 0.720)
    assert wilson(10, 10)[1] == 1.0 and 0.69 < wilson(10, 10)[0] < 0.73
    assert wilson(0, 0) == (0.0, 1.0)
