"""Plot a run record: singulation, card insertion or a trial's record, over tree time.

python main.py plot runs/20261213T090000Z-singulation            # RUN_DIR/plots/run.png and .svg
python main.py plot RUN_DIR --out figures --format png

One figure over tree time with the tree's phases (the root's children) shaded and named. A
singulation shows contact area, gripper width against the MPC's target, finger extensions and
angles and tick compute time; a card insertion which skill ran when, the digits' edge against
its targets, pushes per axis, grip width and tick compute time. A record without ticks.csv (a
trial's, an old one) draws what its events hold and says what it lacks; a crashed record's cut
or garbage lines are skipped with a warning.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from bt_gripper.engine.config import Config
from bt_gripper.errors import InputError

FORMATS = ("png", "svg")
OPTION_GROUPS = ("config",)
EXIT_CODES = {
    0: "plotted",
    2: "bad input (a folder that is no run record, a figure folder that cannot be written)",
}


def formats(text: str) -> list[str]:
    """``--format``: comma-separated, of png and svg."""
    chosen = [f.strip() for f in text.split(",") if f.strip()]
    if not chosen or any(f not in FORMATS for f in chosen):
        raise argparse.ArgumentTypeError(f"expected png and/or svg (comma-separated), got '{text}'")
    return list(dict.fromkeys(chosen))


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run", metavar="RUN_DIR", help="a run record folder (runs/<stamp>-<tree>)")
    parser.add_argument("--out", metavar="DIR", help="where the figures go (default: RUN_DIR/plots; "
                                                      "its parent folder must exist)")
    parser.add_argument("--format", type=formats, default="png,svg",
                        help="comma-separated: png, svg (default: both)")


def _out_folder(args: argparse.Namespace, folder: Path) -> Path:
    """The figures' folder, checked before any work: its parent must be a folder."""
    out = Path(args.out) if args.out else folder / "plots"
    parent = out.parent
    if not out.exists() and not parent.is_dir():
        why = "does not exist" if not parent.exists() else "is not a folder"
        raise InputError.at(str(out), f"cannot create the figure folder: '{parent}' {why}")
    if out.exists() and not out.is_dir():
        raise InputError.at(str(out), "cannot write the figures here: it is a file, not a folder")
    return out


def run(args: argparse.Namespace, cfg: Config) -> int:
    from bt_gripper.engine.records import check_record_folder
    from bt_gripper.inputs import writable_path
    from bt_gripper.plots import load_run, save_run_figure

    folder = Path(args.run)
    check_record_folder(folder)
    out = _out_folder(args, folder)
    if out.is_dir():  # a folder where a figure goes is refused before the work
        for fmt in args.format:
            writable_path(out / f"run.{fmt}", "figure")
    series = load_run(folder)
    for note in series.notes:
        print(note, file=sys.stderr)
    for path in save_run_figure(series, out, args.format):
        print(f"wrote {path}")
    return 0
