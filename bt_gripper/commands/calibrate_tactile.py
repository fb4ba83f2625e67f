"""``calibrate-tactile``: fit a GelSight sensor's colour-to-slope table from ball presses.

    python main.py calibrate-tactile --reference BG.png --balls DIR --diameter-mm D --out CAL.npz
                                     [--pattern 'ball_*.png'] [--shrink-px 1]

``--reference`` is a no-contact frame (or several, or a folder of them: averaged); ``--balls``
a folder (or files) of presses of one ball of ``--diameter-mm``, at many places on the gel,
each fully or partly on it (partial presses are skipped). The table goes to ``--out``; select
it with ``tactile.contact.method: depth`` and ``tactile.contact.calibration: CAL.npz``. It
prints every press's contact circle, its reconstructed deepest point, and how far the depth
falls from there to the circle against the ball's cap over the circle (1.00 is right). See
docs/tactile.md. Exit status: 0 done, 2 bad input (unreadable images, too few usable presses).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from bt_gripper.fields import ConfigFieldError
from bt_gripper.perception.calibration import fit_calibration
from bt_gripper.perception.config import TactileConfig
from bt_gripper.perception.reference import Reference

from ._tactile_io import image_files, read_image, write_calibration

EXIT_OK, EXIT_BAD_INPUT = 0, 2


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Adds --reference, --balls, --diameter-mm, --out, --pattern and --shrink-px."""
    parser.add_argument("--reference", nargs="+", required=True, metavar="BG",
                        help="no-contact frame(s) or a folder of them, averaged")
    parser.add_argument("--balls", nargs="+", required=True, metavar="DIR",
                        help="folder(s) or files of presses of the ball")
    parser.add_argument("--diameter-mm", type=float, required=True, metavar="D",
                        help="the ball's diameter, mm")
    parser.add_argument("--out", required=True, metavar="CAL.npz", help="calibration file to write")
    parser.add_argument("--pattern", default="*", metavar="GLOB",
                        help="only the images of --balls folders whose name matches (e.g. 'ball_6.310mm_*')")
    parser.add_argument("--shrink-px", type=float, default=1.0, metavar="PX",
                        help="contact circles are shrunk by this much to stay on the ball (default 1)")


def run(args: argparse.Namespace, config: dict[str, Any]) -> int:
    """Fits and writes the calibration; 0 done, 2 bad input."""
    try:
        tactile = TactileConfig.from_config(config)
    except ConfigFieldError as exc:
        print(f"calibrate-tactile: bad configuration: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        if not args.diameter_mm > 0:
            raise ValueError(f"--diameter-mm: expected a value > 0, got {args.diameter_mm:g}")
        refs = [p for name in args.reference for p in image_files(Path(name))]
        reference = Reference.from_frames([read_image(p) for p in refs])
        paths = [p for name in args.balls for p in _matching(Path(name), args.pattern)]
        if not paths:
            raise ValueError(f"--balls: no images match {args.pattern!r}")
        presses = [read_image(p) for p in paths]
        for path, image in zip(paths, presses, strict=True):
            if image.shape != reference.shape:
                raise ValueError(f"{path}: size {image.shape[1]}x{image.shape[0]} differs from the "
                                 f"reference's {reference.shape[1]}x{reference.shape[0]}")
        result = fit_calibration(reference, presses, diameter_mm=args.diameter_mm,
                                 mm_per_px=tactile.mm_per_px, params=tactile.contact,
                                 shrink_px=args.shrink_px)
        out = Path(args.out)
        write_calibration(out, result.calibration)
    except (ValueError, OSError) as exc:
        print(f"calibrate-tactile: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    checks = {c.index: (c, ratio, deepest) for c, ratio, deepest
              in zip(result.contacts, result.depth_ratio, result.max_depth_mm, strict=True)}
    print(f"calibrate-tactile: {len(paths)} images, ball {args.diameter_mm:g} mm, "
          f"{tactile.mm_per_px:g} mm/px")
    found = {c.index: c for c in result.circles}
    rejected = dict(result.rejected)
    for index, path in enumerate(paths):
        circle = found.get(index)
        if circle is None:
            print(f"  {path.name}: no press found")
            continue
        if index in rejected:
            print(f"  {path.name}: {rejected[index]}; skipped")
            continue
        if index not in checks:
            (cx, cy), r = circle.center_px, circle.radius_px
            print(f"  {path.name}: region ({cx:.1f}, {cy:.1f}) px, radius {r:.1f} px; "
                  "partly off the gel, skipped")
            continue
        contact, ratio, deepest = checks[index]
        (cx, cy), r = contact.center_px, contact.radius_px
        print(f"  {path.name}: contact circle ({cx:.1f}, {cy:.1f}) px, radius {r:.1f} px; deepest "
              f"{deepest:.2f} mm; depth drop to the circle {ratio:.2f} x the ball's cap")
    ratios = sorted(result.depth_ratio)
    print(f"{result.calibration.presses} presses used; depth drop / cap median "
          f"{ratios[len(ratios) // 2]:.2f} (range {ratios[0]:.2f}..{ratios[-1]:.2f})")
    print(f"wrote {out}")
    return EXIT_OK


def _matching(path: Path, pattern: str) -> list[Path]:
    if path.is_dir():
        return [p for p in image_files(path) if p.match(pattern)]
    return [path]
