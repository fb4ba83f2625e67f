"""Fit a GelSight sensor's colour-to-slope table from ball presses.

    python main.py calibrate-tactile --reference BG.png --balls DIR --diameter-mm D --out CAL.npz
                                     [--pattern 'ball_*.png'] [--shrink-px 1]
    python main.py calibrate-tactile --from-sim [--n 40] [--seed S] --diameter-mm D --out CAL.npz

``--reference`` is a no-contact frame (or several, or a folder of them: averaged); ``--balls``
a folder (or files) of presses of one ball of ``--diameter-mm``, at many places on the gel,
each fully or partly on it (partial presses are skipped). The table goes to ``--out``; select
it with ``tactile.contact.method: depth`` and ``tactile.contact.calibration: CAL.npz``. It
prints every press's contact circle, its reconstructed deepest point, and how far the depth
falls from there to the circle against the ball's cap over the circle (1.00 is right).
``--from-sim`` renders the reference and the presses with the simulated cell's sensor (the
``sim.tactile`` configuration) instead: the shipped ``calibration: sim`` is made so. See
docs/tactile.md. Every image's header and ``--out`` are checked before the fit. A fitted table
that could not work (every colour change mapped to one slope, slopes or a slope gain no sensor
has, e.g. from a ``--shrink-px`` that leaves no pixel inside the contact circles) is refused
and nothing is written. Exit status: 0 done, 2 bad input (unreadable images, too few usable
presses, an unusable fit, an ``--out`` that cannot be written).
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from bt_gripper import inputs
from bt_gripper.classify.dataset import read_frame
from bt_gripper.engine.config import Config
from bt_gripper.errors import InputError
from bt_gripper.options import renamed
from bt_gripper.perception.calibration import fit_calibration
from bt_gripper.perception.reference import Reference
from bt_gripper.tactile_files import check_size, image_files, read_reference, write_calibration

from . import reporting_input_errors

EXIT_OK, EXIT_BAD_INPUT = 0, 2
OPTION_GROUPS = ("config", "seed")  # --seed: of the simulated sensor's noise and presses (--from-sim)
EXIT_CODES = {
    EXIT_OK: "done",
    EXIT_BAD_INPUT: "bad input (unreadable images, too few usable presses, an unusable fit, an --out that "
    "cannot be written)",
}
MIN_PRESSES = 3
MAX_DIAMETER_MM = 100.0  # larger than the gel is long (the Mini's: 20 mm)
MAX_SHRINK_PX = 50.0  # more than the radius of any contact circle on a 320x240 frame


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Adds --reference, --balls (or --from-sim, --n: formerly --presses), --diameter-mm, --out,
    --pattern and --shrink-px."""
    parser.add_argument("--reference", nargs="+", metavar="BG",
                        help="no-contact frame(s) or a folder of them, averaged")
    parser.add_argument("--balls", nargs="+", metavar="DIR",
                        help="folder(s) or files of presses of the ball")
    parser.add_argument("--from-sim", action="store_true",
                        help="render the reference and the presses with the simulated sensor instead")
    presses = parser.add_argument(
        "--n", dest="presses", type=inputs.number_option(ge=MIN_PRESSES, integer=True), default=40,
        metavar="N",
        help="with --from-sim: how many presses to render (default 40; at most inputs.presses)",
    )
    renamed(parser, presses, "--presses")
    parser.add_argument("--diameter-mm", type=inputs.number_option(gt=0, le=MAX_DIAMETER_MM), required=True,
                        metavar="D", help=f"the ball's diameter, mm (0 to {MAX_DIAMETER_MM:g})")
    parser.add_argument("--out", required=True, metavar="CAL.npz", help="calibration file to write")
    parser.add_argument("--pattern", default="*", metavar="GLOB",
                        help="only the images of --balls folders whose name matches (e.g. 'ball_6.310mm_*')")
    parser.add_argument("--shrink-px", type=inputs.number_option(ge=0, le=MAX_SHRINK_PX), default=1.0,
                        metavar="PX", help="contact circles are shrunk by this much to stay on the ball "
                        f"(default 1, at most {MAX_SHRINK_PX:g})")


@reporting_input_errors
def run(args: argparse.Namespace, cfg: Config) -> int:
    """Fits and writes the calibration; 0 done, 2 bad input (nothing written)."""
    tactile = cfg.settings.tactile
    out = inputs.writable_path(args.out, "calibration")
    mm_per_px = tactile.mm_per_px
    if args.from_sim:
        reference, paths, presses, mm_per_px = _from_sim(args, cfg.settings)
    else:
        reference, paths, presses = _from_files(args)
    try:
        result = fit_calibration(reference, presses, diameter_mm=args.diameter_mm, mm_per_px=mm_per_px,
                                 params=tactile.contact, shrink_px=args.shrink_px)
    except ValueError as exc:  # too few usable presses
        raise InputError.at("--from-sim" if args.from_sim else "--balls", str(exc)) from None
    write_calibration(out, result.calibration)
    checks = {c.index: (c, ratio, deepest) for c, ratio, deepest
              in zip(result.contacts, result.depth_ratio, result.max_depth_mm, strict=True)}
    print(f"calibrate-tactile: {len(paths)} images, ball {args.diameter_mm:g} mm, "
          f"{mm_per_px:g} mm/px")
    found = {c.index: c for c in result.circles}
    rejected = dict(result.rejected)
    for index, path in enumerate(paths):
        name = inputs.printable(path.name)
        circle = found.get(index)
        if circle is None:
            print(f"  {name}: no press found")
            continue
        if index in rejected:
            print(f"  {name}: {rejected[index]}; skipped")
            continue
        if index not in checks:
            (cx, cy), r = circle.center_px, circle.radius_px
            print(f"  {name}: region ({cx:.1f}, {cy:.1f}) px, radius {r:.1f} px; "
                  "partly off the gel, skipped")
            continue
        contact, ratio, deepest = checks[index]
        (cx, cy), r = contact.center_px, contact.radius_px
        print(f"  {name}: contact circle ({cx:.1f}, {cy:.1f}) px, radius {r:.1f} px; deepest "
              f"{deepest:.2f} mm; depth drop to the circle {ratio:.2f} x the ball's cap")
    ratios = sorted(result.depth_ratio)
    print(f"{result.calibration.presses} presses used; depth drop / cap median "
          f"{ratios[len(ratios) // 2]:.2f} (range {ratios[0]:.2f}..{ratios[-1]:.2f})")
    print(f"wrote {out}")
    return EXIT_OK


def _from_files(args: argparse.Namespace) -> tuple[Reference, list[Path], Iterator[np.ndarray]]:
    """The reference, the press images' paths (headers checked) and their frames, read one at
    a time."""
    for option, value in (("--reference", args.reference), ("--balls", args.balls)):
        if not value:
            raise InputError.at(option, f"{option} is needed (or --from-sim)")
    reference = read_reference([p for name in args.reference for p in image_files(Path(name))])
    paths = [p for name in args.balls for p in _matching(Path(name), args.pattern)]
    if not paths:
        raise InputError.at("--balls", f"no images match {inputs.printable(args.pattern)!r}")
    inputs.check_count(len(paths), "presses", "ball press images", "--balls")
    for path in paths:  # every header before the fit: a bad image is found in a second, not minutes
        check_size(path, reference)
    return reference, paths, (read_frame(p) for p in paths)


def _from_sim(args: argparse.Namespace,
              settings: Any) -> tuple[Reference, list[Path], list[np.ndarray], float]:
    """The simulated sensor's reference, presses (named ``sim_press_NN`` in the printout) and
    scale (``sim.tactile.mm_per_px``: the one it renders at), of the sensor the settings
    describe (``sim.tactile``, and ``seed``: --seed)."""
    from drivers.sim.ball_presses import ball_presses
    from drivers.sim.gelsight import GelSightRenderer

    if args.reference or args.balls:
        raise InputError.at("--from-sim", "--from-sim renders its own frames: give no --reference or --balls")
    inputs.check_count(args.presses, "presses", "presses to render", "--n")
    renderer = GelSightRenderer(settings.sim.tactile.render, seed=settings.seed)
    references, presses = ball_presses(renderer, diameter_mm=args.diameter_mm, count=args.presses,
                                       seed=settings.seed)
    paths = [Path(f"sim_press_{i:02d}") for i in range(len(presses))]
    return Reference.from_frames(references), paths, presses, settings.sim.tactile.mm_per_px


def _matching(path: Path, pattern: str) -> list[Path]:
    if path.is_dir():
        return [p for p in image_files(path) if p.match(pattern)]
    return [path]
