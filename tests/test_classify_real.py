"""The feature pipeline against a plain pixel baseline on real GelSight Mini frames.

Real presses of a 6.31 mm and a 9.5 mm steel ball (tests/data/real_gelsight, see SOURCES.md) at
many places on the gel, some partly off it: which ball is it? Both pipelines are trained on the
same half of the presses and tested on the other half; then tested again against a reference
captured "at another moment" (the LEDs a few grey levels brighter and a little uneven).
"""

from __future__ import annotations

import contextlib
from pathlib import Path

import cv2
import numpy as np
import pytest

from bt_gripper.classify.baseline import PixelBaseline
from bt_gripper.classify.features import FeatureParams, NoContactError
from bt_gripper.classify.train import feature_matrix, fit

BALLS = Path(__file__).parent / "data" / "real_gelsight" / "gelslam_balls"


def read(path: Path) -> np.ndarray:
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert image is not None, path
    return image


def later_reference(reference: np.ndarray) -> np.ndarray:
    """The reference as captured later: +4 grey levels, 3 % brighter on one side."""
    ramp = np.linspace(0.985, 1.015, reference.shape[1], dtype=np.float32)
    return np.clip(reference.astype(np.float32) * ramp[None, :, None] + 4.0, 0, 255).astype(np.uint8)


@pytest.fixture(scope="module")
def split() -> tuple[list, list]:
    reference = read(BALLS / "reference.png")
    frames = [(p.stem.split("_")[1], read(p), reference) for p in sorted(BALLS.glob("ball_*.png"))]
    by_label: dict[str, list] = {}
    for item in frames:
        by_label.setdefault(item[0], []).append(item)
    train, test = [], []
    for items in by_label.values():
        train += items[0::2]
        test += items[1::2]
    return train, test


def accuracy(predict, test: list, reference_of=lambda r: r) -> float:
    right = 0
    for label, frame, reference in test:
        with contextlib.suppress(NoContactError):  # no contact seen: counts as wrong
            right += predict(frame, reference_of(reference)) == label
    return right / len(test)


def test_features_beat_the_pixel_baseline_on_real_frames(split):
    train, test = split
    x, labels = feature_matrix(train, FeatureParams())
    model = fit(x, labels)
    baseline = PixelBaseline.fit(train)

    def ours(frame, ref):
        return model.classify(frame, ref).label

    def theirs(frame, ref):
        return baseline.predict([(frame, ref)])[0]

    ours_same, theirs_same = accuracy(ours, test), accuracy(theirs, test)
    assert ours_same > theirs_same, (ours_same, theirs_same)
    assert ours_same >= 0.8
    # Against a reference of another moment the features hold; raw pixels do not.
    ours_later = accuracy(ours, test, later_reference)
    theirs_later = accuracy(theirs, test, later_reference)
    assert ours_later > theirs_later, (ours_later, theirs_later)
    assert ours_later >= 0.7
