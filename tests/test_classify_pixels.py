"""The default pixel pipeline earns its keep: at or above the plain pixel baseline on every
dataset at hand, trained on the same frames and tested on the same frames.

- simulated renders of the ten catalogue objects (grasp frames of the simulated cell);
- the real ball set (tests/data/real_gelsight and tests/data/real_gelsight_classify, see their
  SOURCES.md) as two classes, 6.31 mm against 9.5 mm, split by press; again against a
  reference captured "at another moment";
- the real digit sequence, contact against no contact (no contact learned as a class).

And what the model is: its one-matrix inference equals the scikit-learn pipeline it was folded
from, its file round-trips byte for byte, no contact is an answer, augmentations stay small.
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest
from test_classify_real import later_reference

from bt_gripper.classify.baseline import PixelBaseline
from bt_gripper.classify.features import NoContactError
from bt_gripper.classify.model import load_model
from bt_gripper.classify.pixel_model import NO_CONTACT, Gate, PixelModel, fit_pixels
from bt_gripper.classify.pixels import (
    GLOBAL_COUNT,
    Augmentation,
    augment,
    feature_count,
    half_difference,
    pixel_features,
    pixel_vector,
)
from bt_gripper.classify.train import pixel_matrix

DATA = Path(__file__).parent / "data"
FOLDERS = (DATA / "real_gelsight", DATA / "real_gelsight_classify")
Triple = tuple[str, np.ndarray, np.ndarray]


def read(path: Path) -> np.ndarray:
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert image is not None, path
    return image


def frames(subset: str, pattern: str) -> list[Path]:
    return sorted((p for folder in FOLDERS for p in (folder / subset).glob(pattern)), key=lambda p: p.name)


def by_press(items: list[Triple]) -> tuple[list[Triple], list[Triple]]:
    """Every other press of each label for training, the rest for testing."""
    train, test = [], []
    for label in sorted({label for label, _, _ in items}):
        mine = [item for item in items if item[0] == label]
        train += mine[0::2]
        test += mine[1::2]
    return train, test


def train_pixels(train: list[Triple], copies: int = 4, components: int = 32) -> PixelModel:
    x, labels = pixel_matrix(train, gate=Gate(), copies=copies)
    return fit_pixels(x, labels, components=components)


def score(predict: Callable[[np.ndarray, np.ndarray], str], test: list[Triple],
          reference_of: Callable[[np.ndarray], np.ndarray] = lambda r: r) -> float:
    right = 0
    for label, frame, reference in test:
        try:
            guess = predict(frame, reference_of(reference))
        except NoContactError:
            guess = NO_CONTACT
        right += guess == label
    return right / len(test)


def ours(model: PixelModel) -> Callable[[np.ndarray, np.ndarray], str]:
    return lambda frame, reference: model.classify(frame, reference).label


def theirs(baseline: PixelBaseline) -> Callable[[np.ndarray, np.ndarray], str]:
    return lambda frame, reference: baseline.predict([(frame, reference)])[0]


# --------------------------------------------------------------------------- the datasets


@pytest.fixture(scope="module")
def sim_split() -> tuple[list[Triple], list[Triple]]:
    """Grasp frames of the simulated cell's ten objects: seeds 0..5 to train, 1000..1002 to test."""
    from bt_gripper.commands import _classifier_data as data
    from bt_gripper.engine.config import load_config

    config = load_config().data
    objects = tuple(data.catalogue(config))
    assert len(objects) == 10

    def render(seeds: range) -> list[Triple]:
        request = data.SimRequest(objects, seeds, jobs=1)
        return list(data.sim_triples(request, config, []))

    return render(range(0, 6)), render(range(1000, 1003))


def test_pixels_at_or_above_the_baseline_on_simulated_renders(sim_split) -> None:
    train, test = sim_split
    model = train_pixels(train, copies=2)
    mine, base = score(ours(model), test), score(theirs(PixelBaseline.fit(train)), test)
    assert mine >= base and mine >= 0.3, (mine, base)  # ten classes from six grasps each: chance is 0.1


@pytest.fixture(scope="module")
def ball_split() -> tuple[list[Triple], list[Triple]]:
    reference = read(DATA / "real_gelsight" / "gelslam_balls" / "reference.png")
    items = [(p.stem.split("_")[1], read(p), reference) for p in frames("gelslam_balls", "ball_*.png")]
    assert len(items) == 67  # the whole set: 44 presses of the 6.31 mm ball, 23 of the 9.5 mm one
    return by_press(items)


def test_pixels_beat_the_baseline_on_the_real_balls(ball_split) -> None:
    train, test = ball_split
    model = train_pixels(train)
    baseline = PixelBaseline.fit(train)
    mine, base = score(ours(model), test), score(theirs(baseline), test)
    assert mine >= base and mine >= 0.95, (mine, base)
    # A reference captured at another moment (LEDs brighter, a ramp across): augmentation holds.
    mine_later = score(ours(model), test, later_reference)
    base_later = score(theirs(baseline), test, later_reference)
    assert mine_later >= base_later and mine_later >= 0.9, (mine_later, base_later)


@pytest.fixture(scope="module")
def digit_split() -> tuple[list[Triple], list[Triple]]:
    """The digit sequence: ``nocontact_00`` is the reference, every other frame is labelled
    ``contact`` or ``no_contact`` by its name (the frames pressing in or out are left out)."""
    reference = read(DATA / "real_gelsight" / "tactile_mnist_digit" / "nocontact_00.png")
    items = [("contact", read(p), reference) for p in frames("tactile_mnist_digit", "contact_*.png")]
    items += [(NO_CONTACT, read(p), reference) for p in frames("tactile_mnist_digit", "nocontact_*.png")
              if p.stem != "nocontact_00"]
    assert len(items) == 12 + 14
    return by_press(items)


def test_pixels_tell_contact_from_no_contact_on_the_real_digit(digit_split) -> None:
    train, test = digit_split
    model = train_pixels(train, components=8)
    assert NO_CONTACT in model.class_names  # learned as a class of its own
    mine, base = score(ours(model), test), score(theirs(PixelBaseline.fit(train)), test)
    assert mine >= base and mine == 1.0, (mine, base)


# --------------------------------------------------------------------------- the model


def test_one_matrix_equals_the_scikit_learn_pipeline(ball_split) -> None:
    from sklearn.decomposition import PCA
    from sklearn.linear_model import LogisticRegression

    train, test = ball_split
    x, labels = pixel_matrix(train, gate=Gate(), copies=1)
    model = fit_pixels(x, labels, components=12)
    # The same fit, step by step, as scikit-learn runs it.
    std = x.std(axis=0)
    xs = (x - x.mean(axis=0)) / np.where(std > 1e-6, std, 1.0)
    pca = PCA(12, svd_solver="randomized", random_state=0, whiten=True).fit(xs[:, GLOBAL_COUNT:])
    z = np.hstack([xs[:, :GLOBAL_COUNT], pca.transform(xs[:, GLOBAL_COUNT:])])
    y = [model.class_names.index(v) for v in labels]
    lr = LogisticRegression(C=1.0, max_iter=3000, tol=1e-5).fit(z, y)
    rows = np.vstack([pixel_features(f, r) for _, f, r in test])
    ts = (rows - x.mean(axis=0)) / np.where(std > 1e-6, std, 1.0)
    expected = lr.predict_proba(np.hstack([ts[:, :GLOBAL_COUNT], pca.transform(ts[:, GLOBAL_COUNT:])]))
    assert np.allclose(model.predict_proba(rows), expected, atol=1e-4)


def test_the_model_file_round_trips_and_training_is_deterministic(ball_split, tmp_path: Path) -> None:
    train, _ = ball_split
    first, second = tmp_path / "a.json", tmp_path / "b.json"
    model = train_pixels(train[::3], copies=1, components=4)
    model.save(first)
    train_pixels(train[::3], copies=1, components=4).save(second)
    assert first.read_bytes() == second.read_bytes()
    loaded = load_model(first)
    assert isinstance(loaded, PixelModel) and len(loaded.mean) == feature_count()
    rows = np.vstack([pixel_features(f, r) for _, f, r in train])
    assert np.allclose(loaded.predict_proba(rows), model.predict_proba(rows), atol=1e-5)
    assert loaded.class_names == model.class_names and loaded.gate == model.gate


def test_no_contact_is_the_gate_s_answer_with_numbers(ball_split) -> None:
    train, _ = ball_split
    reference = train[0][2]
    model = train_pixels(train[::3], copies=0, components=4)
    noise = np.random.default_rng(1).normal(0, 1.2, reference.shape)
    noisy = np.clip(reference + noise, 0, 255).astype(np.uint8)
    with pytest.raises(NoContactError, match=r"px changed \(need 150\)"):
        model.classify(noisy, reference)
    with pytest.raises(NoContactError, match="changed lighting"):
        model.classify(np.clip(reference.astype(np.int16) + 40, 0, 255).astype(np.uint8), reference)
    # A faint press the old contact mask had to see whole still counts: a few hundred pixels.
    faint = reference.astype(np.float32)
    faint[100:120, 150:175] += 8.0
    model.gate.check(np.abs(half_difference(faint, reference)).sum(axis=2))


def test_augmentation_draws_session_changes_but_keeps_the_press(ball_split) -> None:
    def off_centre(item: Triple) -> float:  # a press well inside the gel, that no shift pushes off
        m = cv2.moments(np.abs(half_difference(item[1], item[2])).sum(axis=2))
        return float(np.hypot(m["m10"] / m["m00"] - 80, m["m01"] / m["m00"] - 60))

    _, frame, reference = min(ball_split[0], key=off_centre)
    plain = half_difference(frame, reference)
    none = Augmentation(level_grey=0.0, gain=0.0, shift_px=0.0, turn_deg=0.0, marker_px=0.0)
    rng = np.random.default_rng(0)
    assert np.allclose(augment(frame, reference, rng, none), plain, atol=0.2)
    moved = augment(frame, reference, rng)
    assert not np.allclose(moved, plain, atol=1.0)
    # The press is as large as before (shifted and turned, not lost), and the features centre it.
    big = np.abs(plain).sum(axis=2) > 30
    assert abs(int((np.abs(moved).sum(axis=2) > 30).sum()) - int(big.sum())) < 0.15 * big.sum()
    near = np.corrcoef(pixel_vector(moved), pixel_vector(plain))[0, 1]
    assert near > 0.8


def test_a_pixel_model_of_another_feature_version_is_refused(ball_split, tmp_path: Path) -> None:
    from bt_gripper.classify.common import ModelError

    path = tmp_path / "m.json"
    train_pixels(ball_split[0][::4], copies=0, components=2).save(path)
    data = json.loads(path.read_text())
    data["pixel_version"] = 99
    path.write_text(json.dumps(data))
    with pytest.raises(ModelError, match="retrain it with train-classifier"):
        load_model(path)


def test_no_press_left_unscored() -> None:
    # Every frame of the two real sets is read by the tests above (none is lost to a glob).
    assert len(frames("gelslam_balls", "ball_*.png")) == 67
    assert {p.stem for p in frames("tactile_mnist_digit", "contact_*.png")} == {
        f"contact_{i}" for i in range(37, 49)}
    with contextlib.suppress(FileNotFoundError):
        assert not (DATA / "real_gelsight_classify" / "gelslam_balls" / "reference.png").exists()


@pytest.mark.parametrize(("frame", "match"), [
    (np.zeros((240, 320)), r"frame: expected an HxWx3 BGR image, got an array of shape \(240, 320\)"),
    (np.zeros((4, 4, 3), np.uint8), r"shape \(4, 4, 3\)"),
    ("a path", "expected an HxWx3 BGR image array, got str"),
    (np.zeros((240, 320, 3), bool), "expected uint8 or float pixels, got bool"),
    (np.zeros((120, 160, 3), np.uint8), "frame and reference differ in size"),
])
def test_bad_images_are_refused_saying_what_is_wrong(frame: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        pixel_features(frame, np.zeros((240, 320, 3), np.uint8))  # type: ignore[arg-type]
