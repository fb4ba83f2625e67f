"""Measure contact in saved tactile images, to tune the thresholds of the config's tactile section.

    python main.py tactile --reference REF.png IMG.png [IMG2.png ...]
    python main.py tactile IMG.png ... --reference REF.png [--reference REF2.png] [--save-mask DIR]
    python main.py tactile --reference REF_DIR -- IMG.png ...

``--reference`` takes one no-contact image or a folder of them; repeat it for more (all are
averaged). Images may come before or after it: the first value after ``--reference`` is the
reference, any further ones are images. For every image it prints the contact area in pixels
and mm^2, the centroid and the moment ellipse (and, with ``tactile.contact.method: depth``, the
deepest indentation), with ``--card`` also the card edges' extent and whether the digit face
is in contact. ``--save-mask DIR`` writes, per image, ``<name>_mask.png`` (the contact mask)
and ``<name>_overlay.png`` (the image with the contact outline, the ellipse and, with
``--card``, the card edges); images of the same name from different folders get their
folder's name in front (``<folder>_<name>_mask.png``), so no mask overwrites another.
Thresholds come from the configuration (``--set tactile.contact.threshold_grey=15`` etc.).
Every image's header is read before any is decoded or measured: an unreadable or missing
image, one too large (``inputs.image_pixels``) or smaller than 8 px a side, or one of another
size than the reference is one error line naming it, before the first result.
Exit status: 0 done, 2 bad input (unreadable image, sizes that differ, bad configuration, a
mask folder that cannot be made).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from bt_gripper import inputs
from bt_gripper.classify.dataset import read_frame
from bt_gripper.engine.config import Config
from bt_gripper.errors import InputError
from bt_gripper.perception.card import CardDetector, CardEdges
from bt_gripper.perception.contact import ContactMeasurement
from bt_gripper.tactile_files import check_size, contact_detector, image_files, read_reference

from . import reporting_input_errors

EXIT_OK, EXIT_BAD_INPUT = 0, 2
OPTION_GROUPS = ("config",)
EXIT_CODES = {
    EXIT_OK: "done",
    EXIT_BAD_INPUT: "bad input (an unreadable image, sizes that differ, a bad configuration, a mask folder "
    "that cannot be made)",
}


class _ReferenceAction(argparse.Action):
    """``--reference REF [IMG ...]``: the first value is a reference, the rest are images."""

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: Any, option_string: str | None = None) -> None:
        refs = list(getattr(namespace, self.dest, None) or [])
        refs.append(values[0])
        setattr(namespace, self.dest, refs)
        extra = list(getattr(namespace, "images_after_reference", None) or [])
        namespace.images_after_reference = extra + list(values[1:])


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Adds --reference, the images, --card and --save-mask."""
    parser.add_argument(
        "images", nargs="*", metavar="IMG", help="tactile images to measure (BGR, same size as the reference)"
    )
    parser.add_argument(
        "--reference",
        nargs="+",
        action=_ReferenceAction,
        required=True,
        metavar="REF",
        help="a no-contact image or a folder of them (repeat for more; all averaged); "
        "values after the first are images to measure",
    )
    parser.add_argument(
        "--card", action="store_true", help="also report card edges and whether the digit face touches"
    )
    parser.add_argument(
        "--save-mask", metavar="DIR", help="write <name>_mask.png and <name>_overlay.png per image into DIR"
    )


@reporting_input_errors
def run(args: argparse.Namespace, cfg: Config) -> int:
    """Measures every image; returns 0, or 2 on bad input."""
    tactile = cfg.settings.tactile
    names = [*args.images, *(getattr(args, "images_after_reference", None) or [])]
    if not names:
        raise InputError.at("IMG", "no images to measure: give them before --reference or after "
                                   "'--' (e.g. --reference ref.png -- img.png)")
    reference = read_reference([p for name in args.reference for p in image_files(Path(name))])
    paths = [Path(name) for name in names]
    inputs.check_count(len(paths), "presses", "images to measure", "IMG")
    for path in paths:  # every header before any work: a bad image is found before the first line
        check_size(path, reference)
    out_dir = inputs.make_folder(args.save_mask, "mask folder") if args.save_mask else None
    try:
        contact = contact_detector(reference, tactile.contact, mm_per_px=tactile.mm_per_px)
    except ValueError as exc:
        raise InputError.at("tactile.contact.calibration", str(exc)) from None

    height, width, _ = reference.shape
    print(f"reference: {reference.frames} frame(s), {width}x{height} px, {tactile.mm_per_px:g} mm/px")
    if (width, height) != (320, 240):
        print(
            f"note: mm/px {tactile.mm_per_px:g} is for 320x240 frames "
            f"(tactile.mm_per_px); these are {width}x{height}"
        )
    stems = _output_stems(paths)
    card = CardDetector(reference, tactile.card, drift_compensation=tactile.contact.drift_compensation)
    for path in paths:  # one image in memory at a time
        image = read_frame(path)
        check_size(path, reference, (image.shape[1], image.shape[0]))
        measurement = contact.measure(image)
        print(f"{inputs.printable(path.name)}: {_describe(measurement)}")
        edges = None
        if args.card:
            edges = card.edges(image)
            digits = card.digits(image, edges)
            extent = (
                "no edges"
                if edges.top_px is None
                else f"x {edges.left_px}..{edges.right_px} px, y {edges.top_px}.."
                f"{edges.bottom_px} px (upper edge y={edges.upper_edge_y_px} px)"
            )
            print(
                f"  card: {edges.edge_px} edge px, {extent}; digits "
                f"{'present' if digits.present else 'absent'}"
                f"{' (a round, filled contact: a ball, not a card)' if digits.dome else ''} (confidence "
                f"{digits.confidence:.2f}, score {digits.score:+.2f})"
            )
        if out_dir is not None:
            _save(out_dir, stems[path], image, measurement, edges)
    return EXIT_OK


def _output_stems(paths: list[Path]) -> dict[Path, str]:
    """File stem per image for ``--save-mask``: the image's stem, with its folder's name in
    front when another image has the same stem (and a counter if even that repeats)."""
    by_stem: dict[str, list[Path]] = {}
    for path in paths:
        by_stem.setdefault(path.stem, []).append(path)
    stems: dict[Path, str] = {}
    taken: set[str] = set()
    for path in paths:
        stem = path.stem
        if len({p.resolve() for p in by_stem[stem]}) > 1:
            stem = f"{path.resolve().parent.name}_{stem}"
        unique, k = stem, 2
        while unique in taken:
            unique, k = f"{stem}_{k}", k + 1
        taken.add(unique)
        stems[path] = unique
    return stems


def _describe(m: ContactMeasurement) -> str:
    if m.area_px == 0 or m.ellipse is None or m.centroid_px is None:
        return f"no contact (peak change {m.peak_grey:.0f} grey levels)"
    (cx, cy), e = m.centroid_px, m.ellipse
    regions = "1 region" if m.blobs == 1 else f"{m.blobs} regions"
    return (
        f"contact {m.area_px} px = {m.area_mm2:.2f} mm^2, centre ({cx:.1f}, {cy:.1f}) px, "
        f"ellipse {e.axes_px[0]:.1f} x {e.axes_px[1]:.1f} px at {e.angle_deg:.1f} deg, "
        f"{regions}, peak change {m.peak_grey:.0f} grey levels"
        + ("" if m.max_depth_mm is None else f", deepest {m.max_depth_mm:.2f} mm")
    )


def _save(
    out_dir: Path, stem: str, image: np.ndarray, m: ContactMeasurement, edges: CardEdges | None
) -> None:
    overlay = image.copy()
    if edges is not None:
        overlay[edges.edges > 0] = (255, 0, 255)
        overlay[edges.outline > 0] = (255, 255, 0)
    contours, _ = cv2.findContours(m.mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    cv2.drawContours(overlay, contours, -1, (255, 255, 255), 1)
    if m.ellipse is not None:
        e = m.ellipse
        cv2.ellipse(
            overlay,
            (round(e.center_px[0]), round(e.center_px[1])),
            (round(e.axes_px[0] / 2), round(e.axes_px[1] / 2)),
            e.angle_deg,
            0,
            360,
            (0, 255, 255),
            1,
        )
    for name, picture in ((f"{stem}_mask.png", m.mask), (f"{stem}_overlay.png", overlay)):
        inputs.write_output(out_dir / name, cv2.imencode(".png", picture)[1].tobytes(), "mask image")
