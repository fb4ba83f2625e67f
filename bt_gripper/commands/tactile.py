"""``tactile``: measure contact in saved tactile images, to tune the ``tactile:`` thresholds.

    python main.py tactile --reference REF.png [REF2.png ...] -- IMG.png [IMG2.png ...]
    python main.py tactile IMG.png ... --reference REF.png [REF2.png ...] [--save-mask DIR]

The reference images (no contact) are averaged; for every image it prints the contact area in
pixels and mm^2, the centroid and the moment ellipse, with ``--card`` also the card edges'
extent and whether the digit face is in contact. ``--save-mask DIR`` writes, per image,
``<name>_mask.png`` (the contact mask) and ``<name>_overlay.png`` (the image with the contact
outline, the ellipse and, with ``--card``, the card edges). Thresholds come from the
configuration (``--set tactile.contact.threshold_grey=15`` etc.). Exit status: 0 done, 2 bad
input (unreadable image, sizes that differ, bad configuration).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from bt_gripper.errors import ConfigFieldError
from bt_gripper.perception.card import CardDetector, CardEdges
from bt_gripper.perception.config import TactileConfig
from bt_gripper.perception.contact import ContactDetector, ContactMeasurement
from bt_gripper.perception.reference import Reference

EXIT_OK, EXIT_BAD_INPUT = 0, 2
_IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff"}


class _BadInputError(Exception):
    """A file or argument problem, reported on stderr with exit status 2."""


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Adds --reference, the images, --card and --save-mask."""
    parser.add_argument(
        "images", nargs="*", metavar="IMG", help="tactile images to measure (BGR, same size as the reference)"
    )
    parser.add_argument(
        "--reference",
        nargs="+",
        action="extend",
        required=True,
        metavar="REF",
        help="no-contact image(s) or a folder of them, averaged "
        "into the reference; put the images before --reference or after --",
    )
    parser.add_argument(
        "--card", action="store_true", help="also report card edges and whether the digit face touches"
    )
    parser.add_argument(
        "--save-mask", metavar="DIR", help="write <name>_mask.png and <name>_overlay.png per image into DIR"
    )


def run(args: argparse.Namespace, config: dict[str, Any]) -> int:
    """Measures every image; returns 0, or 2 on bad input."""
    try:
        tactile = TactileConfig.from_config(config)
    except ConfigFieldError as exc:
        print(f"tactile: bad configuration: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        if not args.images:
            raise _BadInputError(
                "no images to measure: give them before --reference or after "
                "'--' (e.g. --reference ref.png -- img.png)"
            )
        reference_paths = _expand(args.reference)
        reference = Reference.from_frames([_read(path) for path in reference_paths])
        images = [(Path(name), _read(Path(name))) for name in args.images]
        for path, image in images:
            if image.shape != reference.shape:
                raise _BadInputError(
                    f"{path}: size {image.shape[1]}x{image.shape[0]} differs from "
                    f"the reference's {reference.shape[1]}x{reference.shape[0]}"
                )
        out_dir = Path(args.save_mask) if args.save_mask else None
        if out_dir is not None:
            out_dir.mkdir(parents=True, exist_ok=True)
    except (_BadInputError, OSError, ValueError) as exc:
        print(f"tactile: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT

    height, width, _ = reference.shape
    print(f"reference: {reference.frames} frame(s), {width}x{height} px, {tactile.mm_per_px:g} mm/px")
    if (width, height) != (320, 240):
        print(
            f"note: mm/px {tactile.mm_per_px:g} is for 320x240 frames "
            f"(tactile.mm_per_px); these are {width}x{height}"
        )
    contact = ContactDetector(reference, tactile.contact, mm_per_px=tactile.mm_per_px)
    card = CardDetector(reference, tactile.card, drift_compensation=tactile.contact.drift_compensation)
    for path, image in images:
        measurement = contact.measure(image)
        print(f"{path.name}: {_describe(measurement)}")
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
                f"{'present' if digits.present else 'absent'} (confidence "
                f"{digits.confidence:.2f}, score {digits.score:+.2f})"
            )
        if out_dir is not None:
            try:
                _save(out_dir, path, image, measurement, edges)
            except OSError as exc:
                print(f"tactile: {exc}", file=sys.stderr)
                return EXIT_BAD_INPUT
    return EXIT_OK


def _expand(names: list[str]) -> list[Path]:
    paths: list[Path] = []
    for name in names:
        path = Path(name)
        if path.is_dir():
            found = sorted(p for p in path.iterdir() if p.suffix.lower() in _IMAGE_SUFFIXES)
            if not found:
                raise _BadInputError(f"{path}: no images in this folder")
            paths.extend(found)
        else:
            paths.append(path)
    return paths


def _read(path: Path) -> np.ndarray:
    if not path.is_file():
        raise _BadInputError(f"{path}: no such file")
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise _BadInputError(f"{path}: not an image OpenCV can read")
    return image


def _describe(m: ContactMeasurement) -> str:
    if m.area_px == 0 or m.ellipse is None or m.centroid_px is None:
        return f"no contact (peak change {m.peak_grey:.0f} grey levels)"
    (cx, cy), e = m.centroid_px, m.ellipse
    regions = "1 region" if m.blobs == 1 else f"{m.blobs} regions"
    return (
        f"contact {m.area_px} px = {m.area_mm2:.2f} mm^2, centre ({cx:.1f}, {cy:.1f}) px, "
        f"ellipse {e.axes_px[0]:.1f} x {e.axes_px[1]:.1f} px at {e.angle_deg:.1f} deg, "
        f"{regions}, peak change {m.peak_grey:.0f} grey levels"
    )


def _save(
    out_dir: Path, path: Path, image: np.ndarray, m: ContactMeasurement, edges: CardEdges | None
) -> None:
    stem = path.stem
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
        target = out_dir / name
        if not cv2.imwrite(str(target), picture):
            raise OSError(f"{target}: could not write")
