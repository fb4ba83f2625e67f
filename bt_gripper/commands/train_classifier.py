"""Train the tactile object classifier from labelled frames and write the model file.

    python main.py train-classifier --data DIR --out MODEL.json [--hidden 32] [--c 1.0]
    python main.py train-classifier --from-sim --out MODEL.json [--objects all] [--seeds 0:100]
                                    [--trials 20] [--trial-seed 7001] [--jobs J]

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

from ._classifier_data import (
    DEFAULT_TRAIN_SEEDS,
    SimDataError,
    add_sim_arguments,
    folder_triples,
    print_missing,
    sim_request,
    sim_triples,
)

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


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
        type=int,
        nargs="*",
        default=[],
        metavar="N",
        help="hidden ReLU layer sizes (default none: logistic regression)",
    )
    parser.add_argument(
        "--c",
        type=float,
        default=1.0,
        metavar="C",
        help="inverse L2 strength of logistic regression (default 1.0)",
    )
    parser.add_argument(
        "--alpha",
        type=float,
        default=1e-3,
        metavar="A",
        help="L2 strength of the hidden-layer network (default 0.001)",
    )
    parser.add_argument(
        "--threshold-grey",
        type=float,
        default=None,
        metavar="G",
        help="least change (sum over B, G, R of the smoothed frame-reference difference) that counts "
        "as contact; raise it for a noisier sensor (default 6, stored in the model)",
    )
    add_sim_arguments(parser, DEFAULT_TRAIN_SEEDS)


def run(args: argparse.Namespace, config: dict[str, Any]) -> int:
    """Trains and writes the model; 0 done, 1 too little data, 2 bad input."""
    from bt_gripper.classify.dataset import DatasetError
    from bt_gripper.classify.features import FeatureParams
    from bt_gripper.classify.train import feature_matrix, fit

    out = Path(args.out)
    if out.suffix.lower() != ".json":
        print(f"train-classifier: --out {out}: the model file must end in .json", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.c <= 0 or args.alpha < 0 or any(n < 1 for n in args.hidden):
        print("train-classifier: --c must be > 0, --alpha >= 0, --hidden sizes >= 1", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        thresholds = {} if args.threshold_grey is None else {"threshold_grey": args.threshold_grey}
        params = FeatureParams(**thresholds)
    except ValueError as exc:
        print(f"train-classifier: --threshold-grey: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    skipped: list[str] = []
    names: list[str] = []  # of each frame, in order, for the skipped-frame report
    missing: list[tuple[str, str]] = []
    started = time.perf_counter()
    try:
        if args.from_sim:
            request = sim_request(args, config)
            print(f"train-classifier: rendering {request.describe()}")
            triples = sim_triples(
                request,
                config,
                names,
                progress=True,
                on_missing=lambda name, why: missing.append((name, why)),
            )
            training: dict[str, Any] = request.training_metadata()
        else:
            triples = folder_triples(Path(args.data), names, "train-classifier")
            training = {"data": Path(args.data).name}
        x, labels = feature_matrix(
            triples, params, on_skip=lambda i, why: skipped.append(f"{names[i]}: {why}")
        )
    except (DatasetError, SimDataError) as exc:
        print(f"train-classifier: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except ValueError as exc:  # a frame and its reference that do not fit together
        print(f"train-classifier: {names[-1] if names else args.data}: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if len(set(labels)) < 2:
        print(
            f"train-classifier: need contact frames of at least two labels, got {sorted(set(labels))} "
            f"({len(skipped)} frames without contact)",
            file=sys.stderr,
        )
        return EXIT_FAILED
    if isinstance(training.get("trials"), dict):
        training["trials"]["without_frame"] = len(missing)
    model = fit(x, labels, params=params, hidden=args.hidden, c=args.c, alpha=args.alpha, training=training)
    out.parent.mkdir(parents=True, exist_ok=True)
    model.save(out)
    seconds = time.perf_counter() - started
    probs = model.predict_proba(x)
    predicted = [model.class_names[i] for i in np.argmax(probs, axis=1)]
    train_acc = float(np.mean([p == t for p, t in zip(predicted, labels, strict=True)]))
    print(
        f"train-classifier: {len(labels)} frames of {len(model.class_names)} labels, "
        f"{len(skipped)} without contact skipped, {seconds:.1f} s"
    )
    for name, n in model.training["samples_per_class"].items():
        print(f"  {name}: {n}")
    print_missing(missing)
    for line in skipped[:10]:
        print(f"  skipped {line}")
    if len(skipped) > 10:
        print(f"  ... {len(skipped) - 10} more skipped")
    print(
        f"training-set accuracy {100 * train_acc:.1f}% (evaluate on held-out frames with evaluate-classifier)"
    )
    print(f"wrote {out} ({model.describe()})")
    return EXIT_OK
