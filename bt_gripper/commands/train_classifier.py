"""Train the tactile object classifier from labelled frames and write the model file.

    python main.py train-classifier --data DIR --out MODEL.json [--arch pixels] [--augment 3]
    python main.py train-classifier --from-runs RUN [RUN ...] --out MODEL.json
    python main.py train-classifier --from-sim --out MODEL.json [--object all] [--seeds 0:100]
                                    [--n 20] [--seed 7001] [--jobs J]

``--data DIR``: a folder with one sub-folder of frames per label and their no-contact
references (layout: bt_gripper/classify/dataset.py), rendered or from the real GelSight Mini.
A label folder named ``no_contact`` holds frames with nothing on the gel: the model learns
that answer as a class of its own.
``--from-runs RUN ...``: the tactile frames recorded runs kept (``tactile/`` in each run folder,
written by the ``classify`` skill with ``--set skills.classify.keep_frames=true``), labelled by
the run's object: the simulated object, or, for a trial of a ``trials`` report on the real
cell, the object the operator put there and confirmed held.
``--from-sim``: frames of the simulated cell for the object catalogue (as ``render-dataset``
would write them, without the files): grasp frames squeezed to the contact area the perception
measures (as the MPC regulates it), and the frames ``classify`` reads at the end of
singulation trials (after the rub: grains left, object rolled, fingers displaced); see
bt_gripper/commands/_classifier_data.py.

``--arch`` chooses what the model learns from:

- ``pixels`` (the default): the difference image's pixels (bt_gripper/classify/pixels.py:
  the centred difference at 32x24, gradient histograms, radial profiles, texture), each frame
  also in ``--augment N`` copies as another session might show it (the LEDs' level and a gain
  ramp, the press shifted and turned, markers moved by a pixel), standardised, projected on
  ``--components`` principal components and classified by logistic regression (``--c``),
  folded into one linear layer: inference is one matrix product.
- ``features``: the contact mask's shape, profile and texture descriptors (``--hidden`` adds
  ReLU layers, ``--alpha`` their L2): the pipeline before the pixel model; it needs a clean
  mask, and a frame whose mask misses is lost.
- ``mobilenet_v2`` (the paper's network) needs PyTorch to train, which this installation does
  not have: the option is refused, naming what is missing. A network trained elsewhere runs
  here as an ``.onnx`` file with its sidecar (bt_gripper/classify/onnx_model.py).

Frames without visible contact (outside a ``no_contact`` folder) are skipped and counted.
``--threshold-grey`` sets the contact threshold stored in the model (raise it for a real sensor
that is noisier than the 1.2 grey levels of the simulated one). The model records the frames it
was trained on (the data folder or the run folders, or the simulated request) in
``training.frames``, so that ``evaluate-classifier`` trains its baseline on the same frames.

The shipped models are regenerated with (the same code and renderer give the same bytes)

    python main.py train-classifier --from-sim --arch features --out bt_gripper/classify/models/default.json
    python main.py train-classifier --from-sim --out bt_gripper/classify/models/pixels.json

(``pixels.json``, the ``classify`` skill's default, is the pixel model; ``default.json`` the
same objects and frames learned by the contact-feature model. The defaults: grasp seeds 0:100 x 1
frame squeezed to 0.35..1.8 x the setpoint of the perception's contact area, and 20 trials per
object with series seed 7001; about 4 to 6 minutes on two cores, most of it rendering). Evaluate
them in trials with any other series seed, e.g. ``trials --seed 0`` or ``evaluate-classifier
--from-sim`` (series seed 0 by default).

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
from ._folder_data import run_triples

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
ARCHS = ("pixels", "features", "mobilenet_v2")
MAX_AUGMENT = 20  # copies of each frame: 20 x 2,500 frames already fill about 600 MB of rows
MAX_COMPONENTS = 1000


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Adds --data/--from-sim, --out and the model options."""
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--data", metavar="DIR", help="folder of labelled frames (one sub-folder per label)")
    source.add_argument(
        "--from-sim", action="store_true", help="render the frames with the simulated cell (object catalogue)"
    )
    source.add_argument("--from-runs", nargs="+", metavar="RUN",
                        help="run record folders whose kept tactile frames to learn from, labelled by "
                        "the run's object (keep them with --set skills.classify.keep_frames=true)")
    parser.add_argument("--out", required=True, metavar="MODEL", help="model file to write (.json)")
    parser.add_argument("--arch", choices=ARCHS, default="pixels",
                        help="what the model learns from: the difference image's pixels (default), the "
                        "contact mask's features, or mobilenet_v2 (needs PyTorch, not installed: refused)")
    parser.add_argument(
        "--augment",
        type=inputs.number_option(ge=0, le=MAX_AUGMENT, integer=True),
        default=3,
        metavar="N",
        help=f"pixels: augmented copies of each frame, 0..{MAX_AUGMENT} (default 3)",
    )
    parser.add_argument(
        "--components",
        type=inputs.number_option(ge=1, le=MAX_COMPONENTS, integer=True),
        default=96,
        metavar="K",
        help=f"pixels: principal components of the image block, 1..{MAX_COMPONENTS} (default 96)",
    )
    parser.add_argument(
        "--seed-augment",
        dest="augment_seed",
        type=inputs.number_option(ge=0, le=2**32 - 1, integer=True),
        default=0,
        metavar="S",
        help="pixels: seed of the augmentations (default 0)",
    )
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
        help=f"features: L2 strength of the hidden-layer network, [0, {MAX_ALPHA:g}] (default 0.001)",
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
    if args.arch == "mobilenet_v2":
        raise InputError.at("--arch", "mobilenet_v2 needs PyTorch (torch, torchvision) to train, and this "
                                      "installation has neither; train it elsewhere and run the exported "
                                      ".onnx with its .onnx.json sidecar, or use --arch pixels")
    out = Path(args.out)
    if out.suffix.lower() != ".json":
        raise InputError.at(str(out), "the model file must end in .json")
    inputs.writable_path(out, "model file")
    if len(args.hidden) > MAX_HIDDEN_LAYERS:
        raise InputError.at("--hidden", f"{len(args.hidden)} layers; at most {MAX_HIDDEN_LAYERS}")
    if args.arch == "pixels" and (args.hidden or args.alpha != 1e-3):
        raise InputError.at("--hidden" if args.hidden else "--alpha", "only for --arch features (the pixel "
                                                                      "model is linear)")
    skipped: list[str] = []
    names: list[str] = []  # of each frame, in order, for the skipped-frame report
    missing: list[tuple[str, str]] = []
    started = time.perf_counter()
    try:
        triples, training = _source(args, cfg, names, missing)
        model, x, labels = _fit(args, triples, training, lambda i, why: skipped.append(f"{names[i]}: {why}"))
    except LocatedError as exc:
        raise exc.input_error(COMMAND) from None
    except _TooLittleError as exc:
        print(InputError.at(_place(args), f"need contact frames of at least two labels, got {exc} "
                                          f"({len(skipped)} frames without contact)"), file=sys.stderr)
        return EXIT_FAILED
    except ValueError as exc:  # a frame and its reference that do not fit together
        raise error_at(names[-1] if names else _place(args), str(exc)) from None
    if isinstance(training.get("trials"), dict):
        training["trials"]["without_frame"] = len(missing)
    model.save(out)
    seconds = time.perf_counter() - started
    probs = model.predict_proba(x)
    predicted = [model.class_names[i] for i in np.argmax(probs, axis=1)]
    train_acc = float(np.mean([p == t for p, t in zip(predicted, labels, strict=True)]))
    augmented = args.arch == "pixels" and args.augment
    copies = f" (and {args.augment} augmented copies of each)" if augmented else ""
    print(
        f"{COMMAND}: {len(names) - len(skipped)} frames{copies} of {len(model.class_names)} labels, "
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


class _TooLittleError(Exception):
    """Fewer than two labels have frames to learn from (the message lists those that do)."""


def _place(args: argparse.Namespace) -> str:
    if args.from_sim:
        return "--from-sim"
    return "--from-runs" if args.from_runs else str(args.data)


def _source(args: argparse.Namespace, cfg: Config, names: list[str],
            missing: list[tuple[str, str]]) -> tuple[Any, dict[str, Any]]:
    """The training triples and what the model records about them (``training.frames``: where
    ``evaluate-classifier`` finds them again)."""
    if args.from_sim:
        request = sim_request(args, cfg.data)
        print(f"{COMMAND}: rendering {request.describe()}")
        triples = sim_triples(request, cfg.data, names, progress=True,
                              on_missing=lambda name, why: missing.append((name, why)))
        training: dict[str, Any] = request.training_metadata()
        training["frames"] = {"sim": True}
        return triples, training
    if args.from_runs:
        folders = [Path(f) for f in args.from_runs]
        triples = run_triples(folders, names, COMMAND)
        return triples, {"data": "recorded runs",
                         "frames": {"runs": [str(f.resolve()) for f in folders]}}
    triples = folder_triples(Path(args.data), names, COMMAND)
    return triples, {"data": Path(args.data).name, "frames": {"data": str(Path(args.data).resolve())}}


def _fit(args: argparse.Namespace, triples: Any, training: dict[str, Any],
         on_skip: Any) -> tuple[Any, np.ndarray, list[str]]:
    """The fitted model of ``--arch``, its training rows and their labels."""
    from bt_gripper.classify.features import FeatureParams
    from bt_gripper.classify.pixel_model import Gate, fit_pixels
    from bt_gripper.classify.train import feature_matrix, fit, pixel_matrix

    grey = {} if args.threshold_grey is None else {"threshold_grey": args.threshold_grey}
    if args.arch == "pixels":
        gate = Gate(**grey)
        x, labels = pixel_matrix(triples, gate=gate, copies=args.augment, seed=args.augment_seed,
                                 on_skip=on_skip, max_mib=inputs.CAPS.array_mib)
        _enough(labels)
        training["augment"] = {"copies": args.augment, "seed": args.augment_seed}
        return fit_pixels(x, labels, components=args.components, c=args.c, seed=args.augment_seed,
                          copies=args.augment, gate=gate, training=training), x, labels
    try:
        params = FeatureParams(**grey)
    except ValueError as exc:
        raise InputError.at("--threshold-grey", str(exc)) from None
    x, labels = feature_matrix(triples, params, on_skip=on_skip)
    _enough(labels)
    return fit(x, labels, params=params, hidden=args.hidden, c=args.c, alpha=args.alpha,
               training=training), x, labels


def _enough(labels: list[str]) -> None:
    if len(set(labels)) < 2:
        raise _TooLittleError(", ".join(inputs.printable(label) for label in sorted(set(labels))) or "none")
