"""Train the tactile object classifier from labelled frames and write the model file.

    python main.py train-classifier --data DIR --out MODEL.json [--hidden 32] [--c 1.0]
    python main.py train-classifier --from-sim --out MODEL.json [--object all] [--seeds 0:100]
                                    [--n 20] [--seed 7001] [--jobs J]

``--data DIR``: a folder with one sub-folder of frames per label and their no-contact
references (layout: bt_gripper/classify/dataset.py), rendered or from the real GelSight Mini.
``--from-sim``: frames of the simulated cell for the object catalogue (as ``render-dataset``
would write them, without the files): grasp frames squeezed to the contact area the perception
measures (as the MPC regulates it), and the frames ``classify`` reads at the end of
singulation trials (after the rub: grains left, object rolled, fingers displaced); see
bt_gripper/commands/_classifier_data.py. Frames without visible contact are skipped and
counted. The model is multinomial logistic regression on the tactile features (``--hidden N
[N ...]`` adds ReLU layers); it is a JSON file that loading never executes.
``--threshold-grey`` sets the contact threshold stored in the model (raise it for a real sensor
that is noisier than the 1.2 grey levels of the simulated one).

The shipped default model is regenerated, byte for byte, with

    python main.py train-classifier --from-sim --out bt_gripper/classify/models/default.json

(the defaults: grasp seeds 0:100 x 1 frame squeezed to 0.35..1.8 x the setpoint of the
perception's contact area, and 20 trials per object with series seed 7001; about 3 minutes on
two cores). Evaluate it in trials with any other series seed,
e.g. ``trials --seed 0`` or ``evaluate-classifier --from-sim`` (series seed 0 by default).

Exit status: 0 trained, 1 too little data (fewer than two labels with contact frames), 2 bad
input (folder layout, unreadable image, options).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from bt_gripper import inputs
from bt_gripper.classify.errors import LocatedError
from bt_gripper.engine.config import Config
from bt_gripper.errors import InputError
from bt_gripper.tactile_files import error_at

from . import reporting_input_errors
from ._classifier_data import (
    DEFAULT_TRAIN_SEEDS,
    add_sim_arguments,
    folder_triples,
    print_missing,
    sim_request,
    sim_triples,
)

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2
OPTION_GROUPS = ("config",)
EXIT_CODES = {
    EXIT_OK: "trained",
    EXIT_FAILED: "too little data (fewer than two labels with contact frames)",
    EXIT_BAD_INPUT: "bad input (folder layout, unreadable image, options)",
}
COMMAND = "train-classifier"
MAX_HIDDEN_WIDTH = 512
MAX_HIDDEN_LAYERS = 4
"""Bounds of ``--hidden``: 4 layers of 512 already make a model file of about 10 MB (more would
not load within inputs.file_mib) for a few dozen features."""
MAX_C = 1e6  # beyond this logistic regression is unregularised: larger values change nothing
MAX_ALPHA = 1e3  # beyond this every weight of the network is zero
MAX_THRESHOLD_GREY = 765.0  # the change summed over B, G, R never exceeds 3 x 255


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Adds --data/--from-sim, --out and the model options."""
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--data", metavar="DIR", help="folder of labelled frames (one sub-folder per label)")
    source.add_argument(
        "--from-sim", action="store_true", help="render the frames with the simulated cell (object catalogue)"
    )
    parser.add_argument("--out", required=True, metavar="MODEL", help="model file to write (.json)")
    parser.add_argument(
        "--hidden",
        type=inputs.number_option(ge=1, le=MAX_HIDDEN_WIDTH, integer=True),
        nargs="*",
        default=[],
        metavar="N",
        help=f"hidden ReLU layer sizes, each 1..{MAX_HIDDEN_WIDTH}, at most {MAX_HIDDEN_LAYERS} layers "
        "(default none: logistic regression)",
    )
    parser.add_argument(
        "--c",
        type=inputs.number_option(gt=0, le=MAX_C),
        default=1.0,
        metavar="C",
        help=f"inverse L2 strength of logistic regression, (0, {MAX_C:g}] (default 1.0)",
    )
    parser.add_argument(
        "--alpha",
        type=inputs.number_option(ge=0, le=MAX_ALPHA),
        default=1e-3,
        metavar="A",
        help=f"L2 strength of the hidden-layer network, [0, {MAX_ALPHA:g}] (default 0.001)",
    )
    parser.add_argument(
        "--threshold-grey",
        type=inputs.number_option(gt=0, le=MAX_THRESHOLD_GREY),
        default=None,
        metavar="G",
        help="least change (sum over B, G, R of the smoothed frame-reference difference) that counts "
        "as contact; raise it for a noisier sensor (default 6, stored in the model)",
    )
    add_sim_arguments(parser, DEFAULT_TRAIN_SEEDS)


@reporting_input_errors
def run(args: argparse.Namespace, cfg: Config) -> int:
    """Trains and writes the model; 0 done, 1 too little data, 2 bad input (the options, the
    data and ``--out`` are checked before any frame is read)."""
    from bt_gripper.classify.features import FeatureParams
    from bt_gripper.classify.train import feature_matrix, fit

    out = Path(args.out)
    if out.suffix.lower() != ".json":
        raise InputError.at(str(out), "the model file must end in .json")
    inputs.writable_path(out, "model file")
    if len(args.hidden) > MAX_HIDDEN_LAYERS:
        raise InputError.at("--hidden", f"{len(args.hidden)} layers; at most {MAX_HIDDEN_LAYERS}")
    try:
        thresholds = {} if args.threshold_grey is None else {"threshold_grey": args.threshold_grey}
        params = FeatureParams(**thresholds)
    except ValueError as exc:
        raise InputError.at("--threshold-grey", str(exc)) from None
    skipped: list[str] = []
    names: list[str] = []  # of each frame, in order, for the skipped-frame report
    missing: list[tuple[str, str]] = []
    started = time.perf_counter()
    try:
        if args.from_sim:
            request = sim_request(args, cfg.data)
            print(f"{COMMAND}: rendering {request.describe()}")
            triples = sim_triples(
                request,
                cfg.data,
                names,
                progress=True,
                on_missing=lambda name, why: missing.append((name, why)),
            )
            training: dict[str, Any] = request.training_metadata()
        else:
            triples = folder_triples(Path(args.data), names, COMMAND)
            training = {"data": Path(args.data).name}
        x, labels = feature_matrix(
            triples, params, on_skip=lambda i, why: skipped.append(f"{names[i]}: {why}")
        )
    except LocatedError as exc:
        raise exc.input_error(COMMAND) from None
    except ValueError as exc:  # a frame and its reference that do not fit together
        raise error_at(names[-1] if names else args.data, str(exc)) from None
    if len(set(labels)) < 2:
        found = ", ".join(inputs.printable(label) for label in sorted(set(labels))) or "none"
        place = "--from-sim" if args.from_sim else str(args.data)
        print(InputError.at(place, f"need contact frames of at least two labels, got {found} "
                                   f"({len(skipped)} frames without contact)"), file=sys.stderr)
        return EXIT_FAILED
    if isinstance(training.get("trials"), dict):
        training["trials"]["without_frame"] = len(missing)
    model = fit(x, labels, params=params, hidden=args.hidden, c=args.c, alpha=args.alpha, training=training)
    model.save(out)
    seconds = time.perf_counter() - started
    probs = model.predict_proba(x)
    predicted = [model.class_names[i] for i in np.argmax(probs, axis=1)]
    train_acc = float(np.mean([p == t for p, t in zip(predicted, labels, strict=True)]))
    print(
        f"{COMMAND}: {len(labels)} frames of {len(model.class_names)} labels, "
        f"{len(skipped)} without contact skipped, {seconds:.1f} s"
    )
    for name, n in model.training["samples_per_class"].items():
        print(f"  {inputs.printable(name)}: {n}")
    print_missing(missing)
    for line in skipped[:10]:
        print(f"  skipped {inputs.printable(line, 300)}")
    if len(skipped) > 10:
        print(f"  ... {len(skipped) - 10} more skipped")
    print(
        f"training-set accuracy {100 * train_acc:.1f}% (evaluate on held-out frames with evaluate-classifier)"
    )
    print(f"wrote {out} ({model.describe()})")
    return EXIT_OK
