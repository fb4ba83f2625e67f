"""Render labelled tactile frames of the simulated cell's objects into a data folder.

    python main.py render-dataset --out DIR [--objects all|NAME,NAME] [--seeds 0:40]
                                  [--count 2] [--grain-share 0.5]

For each object of the catalogue (``objects:`` in configs/objects.yaml) and each seed of the
range (Python-style ``START:STOP``, STOP excluded), the simulated cell grasps the object
(``drivers.sim.objects`` ``grasp_images``) and renders ``--count`` frames with their
no-contact references; in a ``--grain-share`` of the grasps (chosen by seed, deterministic)
residual rice grains stay between gel and object, as after a short rub. The folder follows the
layout of :mod:`bt_gripper.classify.dataset` (``DIR/<object>/s<seed>_<k>.png`` plus
``.reference.png``), so ``train-classifier --data`` and ``evaluate-classifier --data`` read it.
Exit status: 0 done, 2 bad input.

The same frames feed ``train-classifier --from-sim`` directly (without files), which is how the
shipped default model is made.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ._classifier_data import (
    DEFAULT_TRAIN_SEEDS,
    SimDataError,
    add_sim_arguments,
    print_progress,
    sim_request,
    sim_samples,
)

EXIT_OK, EXIT_BAD_INPUT = 0, 2


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Adds --out and the simulated-data options."""
    parser.add_argument("--out", required=True, metavar="DIR", help="data folder to write (created)")
    add_sim_arguments(parser, DEFAULT_TRAIN_SEEDS)


def run(args: argparse.Namespace, config: dict[str, Any]) -> int:
    """Renders the frames into ``--out``; 0 done, 2 bad input."""
    from bt_gripper.classify.dataset import save_sample

    try:
        request = sim_request(args, config)
        out = Path(args.out)
        print(f"render-dataset: {request.describe()} -> {out}")
        counts: dict[str, int] = {}
        for label, seed, k, frame, reference in sim_samples(request, config, progress=print_progress):
            save_sample(out, label, f"s{seed:05d}_{k}", frame, reference)
            counts[label] = counts.get(label, 0) + 1
    except (SimDataError, ValueError, OSError) as exc:
        print(f"render-dataset: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    _print_counts(counts)
    return EXIT_OK


def _print_counts(counts: dict[str, int]) -> None:
    for label, n in counts.items():
        print(f"  {label}: {n} frames")
