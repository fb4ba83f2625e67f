"""Tactile perception benchmark: per-frame cost at 320x240 on real and simulated GelSight frames.

    python bench/perception.py [--repeats 2000] [--profile]

**Real frames** first (tests/data/real_gelsight: ball presses and a no-contact frame without
markers, the embossed digit, the cuboid on a marker gel against a reference of another
session): median and p99 of the default contact method and of the depth path (the shipped
Mini calibration: colour-to-slope table, DCT Poisson solve, depth > threshold), with the
gs_sdk-style colour-distance mask side by side. Goals (issue 11): default method <= 0.5 ms
median, depth path <= 3 ms median (gs_sdk's DCT Poisson alone takes about 3.4 ms).

Then **simulated frames** (``drivers/sim``: sigma 1.5 grey levels of noise, with and without
markers) with known ground truth. Printed, median and p99 per frame:

- contact area (:class:`~bt_gripper.perception.contact.ContactDetector.measure`: the
  half-size mask, area, centroid, ellipse; the full-size mask is made only when read) and,
  side by side in the same run on the same frames, the gs_sdk-style colour-distance mask
  (:func:`~bt_gripper.perception.colour_distance.colour_distance_mask`, mask and pixel count
  only), with the ratio, and both masks' area error against the truth;
- card edges (:meth:`~bt_gripper.perception.card.CardDetector.edges`) and digit presence
  (:meth:`~bt_gripper.perception.card.CardDetector.digits`: edges plus the integrated relief),
  with, side by side on the same frames, the relief as issue 4 computed it (half resolution,
  from the full-resolution difference; :func:`baseline_relief_score`) plus the same edges, and
  the ratio.

Goals (issue 4): contact area <= 0.3 ms median (now 0.5 ms: issue 11's method), card edges
<= 0.5 ms median; (issue 12): digit presence <= 1 ms median (it was 2.4 ms).

Last, the **classifier** (:func:`classify_time`): each shipped model's time per frame, from the
frame and its reference to the answer, on the real ball presses and on simulated presses.
Goal (issue 24): <= 5 ms median.

``--profile`` prints instead where the default method's time goes, stage by stage, on the
cuboid of the marker gel against the other session's reference (the dearest real frame: all
stages run) and on the simulated marker gel's presses: the median time of each stage as it runs
inside ``measure`` (stages nest: the difference holds the marker and drift stages).
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


import scipy.fft  # noqa: E402

from bt_gripper.perception.card import CardDetector  # noqa: E402
from bt_gripper.perception.colour_distance import colour_distance_mask  # noqa: E402
from bt_gripper.perception.config import TactileConfig  # noqa: E402
from bt_gripper.perception.contact import ContactDetector  # noqa: E402
from bt_gripper.perception.poisson import integrate, poisson_denominator  # noqa: E402
from bt_gripper.perception.reference import Reference  # noqa: E402
from bt_gripper.tactile_files import read_calibration  # noqa: E402
from drivers.sim import contact as shapes  # noqa: E402
from drivers.sim.gelsight import GelSightRenderer, GelSightSimConfig  # noqa: E402

EMPTY = np.zeros((240, 320), np.float32)
REAL = ROOT / "tests" / "data" / "real_gelsight"


def real_sets() -> list[tuple[str, np.ndarray, list[np.ndarray]]]:
    """(name, reference, frames) of the real frames shipped for the tests."""
    def read(path: Path) -> np.ndarray:
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is None:
            raise SystemExit(f"bench: cannot read {path}")
        return image

    balls = REAL / "gelslam_balls"
    digit = REAL / "tactile_mnist_digit"
    markers = REAL / "feats_markers"
    return [
        ("balls (no markers)", read(balls / "reference.png"),
         [read(p) for p in sorted(balls.glob("ball_*.png"))] + [read(balls / "reference.png")]),
        ("embossed digit", read(digit / "nocontact_00.png"),
         [read(digit / n) for n in ("contact_42.png", "transition_34.png", "nocontact_55.png")]),
        ("cuboid, marker gel", read(markers / "reference_other_session.png"),
         [read(markers / "cuboid_pressed.png")]),
    ]


def real_frames(config: TactileConfig, repeats: int) -> None:
    depth_params = config.contact.model_copy(update={"method": "depth", "calibration": "default"})
    calibration = read_calibration("default")
    print("\nreal GelSight Mini frames (tests/data/real_gelsight)")
    all_default, all_depth = [], []
    for name, ref_image, frames in real_sets():
        reference = Reference.from_frames([ref_image])
        default = ContactDetector(reference, config.contact, mm_per_px=config.mm_per_px)
        depth = ContactDetector(reference, depth_params, mm_per_px=config.mm_per_px, calibration=calibration)
        default_us = timed(default.measure, frames, repeats)
        depth_us = timed(depth.measure, frames, max(100, repeats // 4))
        base_us = timed(lambda f, r=reference: cv2.countNonZero(colour_distance_mask(f, r)),
                        frames, repeats)
        all_default.append(default_us)
        all_depth.append(depth_us)
        print(f"  {name} ({len(frames)} frames)")
        print("    " + line("default method (difference)", default_us) + goal(default_us, 500.0))
        print("    " + line("depth path (calibrated)", depth_us))
        print("    " + line("gs_sdk-style colour-distance mask", base_us))
    default_all, depth_all = np.concatenate(all_default), np.concatenate(all_depth)
    print("  all real frames:")
    print("    " + line("default method", default_all) + goal(default_all, 500.0))
    print("    " + line("depth path", depth_all) + goal(depth_all, 3000.0))


def presses() -> dict[str, np.ndarray]:
    return {
        "ball r4 0.5": shapes.sphere(4.0, 0.5, (1.0, -0.5)),
        "ball r10 1.0": shapes.sphere(10.0, 1.0, (1.0, -1.0)),
        "seed ellipsoid": shapes.ellipsoid((6.0, 3.0, 5.0), 0.6, (1.0, -1.0), 30.0),
        "rounded box": shapes.box((6.0, 4.0), 0.4, edge_radius_mm=0.5),
        "empty": EMPTY,
    }


def baseline_relief_score(card: CardDetector, frame: np.ndarray) -> float:
    """The relief score as issue 4 computed it: the signed full-resolution difference shrunk to
    half resolution, Poisson-integrated there, high-passed with sigma 6 px, numpy's skewness."""
    diff = card.difference.signed(frame)
    h, w = frame.shape[0] // 2, frame.shape[1] // 2
    half = cv2.resize(diff, (w, h), interpolation=cv2.INTER_AREA)
    slopes = cv2.transform(half, card._slope_from_bgr)
    denominator = _BASELINE_DENOMINATOR.setdefault((h, w), poisson_denominator((h, w)))
    height = integrate(slopes[:, :, 0], slopes[:, :, 1], denominator)
    relief = height - cv2.GaussianBlur(height, (0, 0), 6.0)
    spread = float(relief.std())
    if spread < 1e-6:
        return 0.0
    return float(np.mean((relief / spread) ** 3)) * card.params.digit_polarity


_BASELINE_DENOMINATOR: dict[tuple[int, int], np.ndarray] = {}
assert scipy.fft  # the baseline's DCT, imported before timing


def timed(function: Callable[[np.ndarray], object], frames: list[np.ndarray],
          repeats: int) -> np.ndarray:
    """Per-call wall time in microseconds, cycling through ``frames``."""
    for frame in frames:   # warm-up: buffers, caches
        function(frame)
    out = np.empty(repeats)
    for i in range(repeats):
        frame = frames[i % len(frames)]
        start = time.perf_counter_ns()
        function(frame)
        out[i] = (time.perf_counter_ns() - start) / 1e3
    return out


def goal(us: np.ndarray, limit_us: float) -> str:
    """`` (goal <= N us median: met)`` or ``... NOT met``."""
    return f"   (goal <= {limit_us:.0f} us median: {'met' if np.median(us) <= limit_us else 'NOT met'})"


def line(name: str, us: np.ndarray) -> str:
    return f"{name:34s} median {np.median(us):7.1f} us  p99 {np.percentile(us, 99):7.1f} us"


_STAGES = (  # (label, object attribute path, method): the stages of ContactDetector.measure
    ("difference (all of it)", "", "_difference"),
    ("  marker mask", "_markers", "mask"),
    ("  marker fill", "_markers", "fill_u8"),
    ("  drift", "_drift", "remove"),
    ("smoothing", "", "_smoothed"),
    ("magnitude", "", "_abs_sum"),
    ("noise floor", "", "_floor"),
    ("colour-change mask", "", "_difference_mask"),
    ("texture cue (all of it)", "", "_texture_mask"),
    ("  texture energy", "", "texture"),
    ("regions (close, fill, moments)", "", "_measurement"),
)


def _stage_timer(function: Callable[..., object], out: list[float]) -> Callable[..., object]:
    """``function``, appending each call's wall time (us) to ``out``."""
    def timed_stage(*args: object) -> object:
        start = time.perf_counter_ns()
        result = function(*args)
        out.append((time.perf_counter_ns() - start) / 1e3)
        return result
    return timed_stage


def stage_profile(config: TactileConfig, repeats: int) -> None:
    """Median time of each stage of ``measure`` as it runs there (the stages' methods wrapped
    on one detector; the wrapping itself adds about a microsecond per stage)."""
    markers = REAL / "feats_markers"
    renderer = GelSightRenderer(GelSightSimConfig(markers=True, noise_sigma=1.5), seed=3)
    cases = [
        ("cuboid, marker gel, other session's reference",
         Reference.from_frames([cv2.imread(str(markers / "reference_other_session.png"))]),
         [cv2.imread(str(markers / "cuboid_pressed.png"))]),
        ("simulated marker gel (the presses of the area figures)",
         Reference.from_frames([renderer.render(EMPTY) for _ in range(10)]),
         [renderer.render(height) for height in presses().values()]),
    ]
    for name, reference, frames in cases:
        detector = ContactDetector(reference, config.contact, mm_per_px=config.mm_per_px)
        spent: dict[str, list[float]] = {label: [] for label, _, _ in _STAGES}
        for label, path, method in _STAGES:
            owner = getattr(detector, path) if path else detector
            if owner is not None:
                setattr(owner, method, _stage_timer(getattr(owner, method), spent[label]))
        total = timed(detector.measure, frames, repeats)
        print(f"\n{name}: measure median {np.median(total):7.1f} us (stages wrapped)")
        for label, values in spent.items():
            if values:
                calls = len(values) / (repeats + len(frames))
                print(f"  {label:32s} median {np.median(values):7.1f} us  ({calls:.2f} per frame)")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2000, help="timed calls per figure")
    parser.add_argument("--profile", action="store_true",
                        help="only the default method's time per stage (cuboid and sim marker gel)")
    args = parser.parse_args()
    config = TactileConfig()
    print(f"tactile perception bench: 320x240 frames; Python {platform.python_version()}, "
          f"OpenCV {cv2.__version__} ({cv2.getNumThreads()} threads), numpy {np.__version__}")
    if args.profile:
        stage_profile(config, args.repeats)
        return 0
    real_frames(config, args.repeats)
    print("\nsimulated frames (drivers/sim)")
    for markers in (False, True):
        renderer = GelSightRenderer(GelSightSimConfig(markers=markers, noise_sigma=1.5), seed=3)
        reference = Reference.from_frames([renderer.render(EMPTY) for _ in range(10)])
        contact = ContactDetector(reference, config.contact, mm_per_px=config.mm_per_px)
        card = CardDetector(reference, config.card)
        cases = presses()
        frames = {name: renderer.render(height) for name, height in cases.items()}
        print(f"\n{'with' if markers else 'without'} markers")

        print("  area vs truth (ours | gs_sdk-style mask):")
        for name, height in cases.items():
            true_px = int(np.count_nonzero(height > 0))
            ours = contact.measure(frames[name]).area_px
            theirs = cv2.countNonZero(colour_distance_mask(frames[name], reference))
            if true_px:
                print(f"    {name:16s} true {true_px:6d} px: ours {ours:6d} "
                      f"({100 * (ours - true_px) / true_px:+5.1f} %) | baseline {theirs:6d} "
                      f"({100 * (theirs - true_px) / true_px:+5.1f} %)")
            else:
                print(f"    {name:16s} true      0 px: ours {ours:6d} | baseline {theirs:6d}")

        press_frames = list(frames.values())
        ours_us = timed(contact.measure, press_frames, args.repeats)
        base_us = timed(lambda f, r=reference: cv2.countNonZero(colour_distance_mask(f, r)),
                        press_frames, args.repeats)
        print("  " + line("contact area (ours)", ours_us))
        print("  " + line("gs_sdk-style colour-distance mask", base_us))
        print(f"  ratio baseline / ours: median {np.median(base_us) / np.median(ours_us):.1f}x,"
              f" p99 {np.percentile(base_us, 99) / np.percentile(ours_us, 99):.1f}x")

        card_frames = [renderer.render(shapes.embossed_card(face, (dx, 0.0)))
                       for face in ("digits", "back") for dx in (-20.0, 0.0, 20.0)]
        edges_us = timed(card.edges, card_frames, args.repeats)
        digits_us = timed(card.digits, card_frames, max(200, args.repeats // 4))
        base_digits_us = timed(lambda f, c=card: (c.edges(f), baseline_relief_score(c, f)), card_frames,
                               max(200, args.repeats // 4))
        print("  " + line("card edges", edges_us) + goal(edges_us, 500.0))
        print("  " + line("digit presence (edges + relief)", digits_us) + goal(digits_us, 1000.0))
        print("  " + line("  baseline: edges + issue 4's relief", base_digits_us))
        print(f"  ratio baseline / ours: median {np.median(base_digits_us) / np.median(digits_us):.1f}x")
        same = all((baseline_relief_score(card, f) > 0) == (card.relief_score(f) > 0) for f in card_frames)
        print(f"  same sign of the relief score as the baseline on every card frame: {same}")
    classify_time(args.repeats)
    return 0


def classify_time(repeats: int) -> None:
    """Per-frame time of each shipped classifier model (bt_gripper/classify/models: the pixel
    model, features of the difference image and one matrix product, and the contact-feature
    model) on the real ball presses and on simulated presses, from the frame and its reference
    to the answer, as the ``classify`` skill calls it. Goal (issue 24): <= 5 ms median."""
    from bt_gripper.classify import DEFAULT_MODEL
    from bt_gripper.classify.model import load_model

    balls = REAL / "gelslam_balls"
    reference = cv2.imread(str(balls / "reference.png"), cv2.IMREAD_COLOR)
    real = [cv2.imread(str(p), cv2.IMREAD_COLOR) for p in sorted(balls.glob("ball_*.png"))]
    renderer = GelSightRenderer(GelSightSimConfig(noise_sigma=1.2), seed=5)
    sim_reference = renderer.render(EMPTY)
    sim = [renderer.render(shapes.sphere(r, 0.8, (0.5, -0.5))) for r in (3.0, 5.0, 8.0, 12.0)]
    sets = (("real ball presses", reference, real), ("simulated presses", sim_reference, sim))
    for path in sorted(DEFAULT_MODEL.parent.glob("*.json")):
        model = load_model(path)
        print(f"\nclassify, {path.name}: {model.describe()}")
        for name, ref, frames in sets:
            def answer(frame: np.ndarray, ref: np.ndarray = ref, model: object = model) -> object:
                return model.classify(frame, ref)  # type: ignore[attr-defined]

            us = timed(answer, frames, max(1, repeats // 4))
            print("  " + line(f"per frame, {name}", us) + goal(us, 5000.0))


if __name__ == "__main__":
    sys.exit(main())
