"""Render labelled tactile frames of the simulated cell's objects into a data folder.

    python main.py render-dataset --out DIR [--object all|NAME,NAME] [--seeds 0:100]
                                  [--frames-per-grasp 1] [--grain-share 0.5] [--area perception]
                                  [--n 20] [--seed 7001] [--jobs J]

For each object of the catalogue (``objects:`` in configs/objects.yaml) and each seed of the
range (Python-style ``START:STOP``, STOP excluded, or ``none``), the simulated cell grasps the
object (``drivers.sim.objects`` ``grasp_images``) and renders ``--frames-per-grasp`` frames with their
no-contact references, squeezed until the contact area the perception measures reaches the
MPC's setpoint; in a ``--grain-share`` of the grasps (chosen by seed, deterministic) residual
rice grains stay between gel and object. With ``--n N`` it also runs N singulation trials per
object (series seed ``--seed``, as ``trials --n N --seed S``) and keeps the frame ``classify``
reads in each trial that held the object (see
bt_gripper/commands/_classifier_data.py). The folder follows the layout of
:mod:`bt_gripper.classify.dataset` (``DIR/<object>/s<seed>_<k>.png`` for grasp frames,
``DIR/<object>/t<trial>_<seed>.png`` for trial frames, each with its ``.reference.png``), so
``train-classifier --data`` and ``evaluate-classifier --data`` read it.
Exit status: 0 done, 2 bad input.

The same frames feed ``train-classifier --from-sim`` directly (without files), which is how the
shipped default model is made.
"""

from __future__ import annotations

import argparse

from bt_gripper import inputs
from bt_gripper.classify.errors import LocatedError
from bt_gripper.engine.config import Config

from . import reporting_input_errors
from ._classifier_data import (
    DEFAULT_TRAIN_SEEDS,
    add_sim_arguments,
    print_missing,
    sim_frames,
    sim_request,
)

EXIT_OK, EXIT_BAD_INPUT = 0, 2
OPTION_GROUPS = ("config",)
EXIT_CODES = {EXIT_OK: "done", EXIT_BAD_INPUT: "bad input (an option, the catalogue, the data folder)"}


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Adds --out and the simulated-data options."""
    parser.add_argument("--out", required=True, metavar="DIR", help="data folder to write (created)")
    add_sim_arguments(parser, DEFAULT_TRAIN_SEEDS)


@reporting_input_errors
def run(args: argparse.Namespace, cfg: Config) -> int:
    """Renders the frames into ``--out``; 0 done, 2 bad input (the options and ``--out`` are
    checked before the first frame is rendered)."""
    from bt_gripper.classify.dataset import save_sample

    try:
        request = sim_request(args, cfg.data)
        out = inputs.make_folder(args.out, "data folder")
        print(f"render-dataset: {request.describe()} -> {out}")
        counts: dict[str, int] = {}
        missing: list[tuple[str, str]] = []
        for item in sim_frames(
            request, cfg.data, progress=True, on_missing=lambda n, why: missing.append((n, why))
        ):
            save_sample(out, item.label, item.stem, item.frame, item.reference)
            counts[item.label] = counts.get(item.label, 0) + 1
    except LocatedError as exc:
        raise exc.input_error("render-dataset") from None
    _print_counts(counts)
    print_missing(missing)
    return EXIT_OK


def _print_counts(counts: dict[str, int]) -> None:
    for label, n in counts.items():
        print(f"  {inputs.printable(label)}: {n} frames")
