"""Plot a run record: contact area, width vs the MPC's target, fingers, tick compute time.

python main.py plot runs/20261213T090000Z-singulation            # RUN_DIR/plots/run.png and .svg
python main.py plot RUN_DIR --out figures --format png

One figure of four panels over tree time, with the tree's phases (the root's children) shaded
and named. Records written before ticks.csv existed plot what their events hold.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

FORMATS = ("png", "svg")


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run", metavar="RUN_DIR", help="a run record folder (runs/<stamp>-<tree>)")
    parser.add_argument("--out", metavar="DIR", help="where the figures go (default: RUN_DIR/plots)")
    parser.add_argument("--format", default="png,svg", help="comma-separated: png, svg (default: both)")


def run(args: argparse.Namespace, config: dict[str, Any]) -> int:
    folder = Path(args.run)
    formats = [f.strip() for f in str(args.format).split(",") if f.strip()]
    bad = [f for f in formats if f not in FORMATS]
    if bad or not formats:
        print(f"--format: expected png and/or svg, got '{args.format}'", file=sys.stderr)
        return 2
    if not (folder / "events.jsonl").is_file():
        print(f"{folder}: error: not a run record (no events.jsonl)", file=sys.stderr)
        return 2
    from bt_gripper.plots import write_run_plots

    for path in write_run_plots(folder, Path(args.out) if args.out else folder / "plots", formats):
        print(f"wrote {path}")
    return 0
