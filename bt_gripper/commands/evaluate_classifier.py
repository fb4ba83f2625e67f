"""Evaluate a tactile classifier on labelled frames: its accuracy next to a plain baseline's
trained on the same frames, per-class recall of both, a confusion matrix figure.

    python main.py evaluate-classifier --data DIR --model MODEL [--train DIR] [--out DIR]
                                       [--min-accuracy A]
    python main.py evaluate-classifier --from-sim --model MODEL [--seeds 1000:1010] [--n 15]
                                       [--seed 0] [--jobs J] [--out DIR]

``--data DIR`` follows the layout of bt_gripper/classify/dataset.py (rendered or real frames);
``--from-sim`` renders frames with the simulated cell like ``render-dataset``: grasp frames of
``--seeds`` and the classify frames of ``--n`` singulation trials per object of series seed
``--seed`` (by default 15 trials with series seed 0: the scenes of ``trials --n 15``, so the
trial frames' confusion is the one that command reports for the trials that held the object).
Use seeds the model was not trained on (the shipped model: grasp seeds 0:100, series 7001).
``MODEL`` is a ``.json`` model (pixel or contact-feature) or an ``.onnx`` network with its
``.onnx.json`` sidecar. A frame without visible contact is answered ``no_contact``: right for
frames of a ``no_contact`` folder, wrong (and listed) for any other.

The **baseline** (:mod:`bt_gripper.classify.baseline`: PCA and logistic regression on the
downsampled difference pixels, nothing else) is trained on the model's own training frames:
``--train DIR``, or else those the model records (``training.frames``: its data folder, its run
folders, or its simulated frames, rendered again), and tested on the same frames as the model.
Both accuracies are printed with 95 % Wilson intervals, then per-class precision and recall of
the model and recall of the baseline. Writes ``confusion.png`` (a matplotlib figure) and
``evaluation.json`` (both accuracies with their intervals, labels, both matrices,
misclassified frames, and per kind of simulated frame its matrix) into ``--out DIR``, by
default into a new run folder ``runs/<UTC stamp>-evaluate-classifier`` (``records.dir``), never
next to the model. The model, the data, ``--train`` and the output folder are checked before
any frame is classified: a bad one is one error line naming it.
Exit status: 0 done, 1 accuracy below ``--min-accuracy``, 2 bad input.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from bt_gripper import inputs
from bt_gripper.classify.errors import LocatedError
from bt_gripper.errors import InputError
from bt_gripper.tactile_files import error_at

from ..engine.config import Config
from ..options import renamed
from . import reporting_input_errors
from ._classifier_data import (
    SOURCES,
    add_sim_arguments,
    folder_triples,
    print_missing,
    sim_request,
    sim_triples,
)

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2
OPTION_GROUPS = ("config",)
EXIT_CODES = {EXIT_OK: "done", EXIT_FAILED: "accuracy below --min-accuracy", EXIT_BAD_INPUT: "bad input"}
DEFAULT_HELD_OUT_SEEDS = "1000:1010"
DEFAULT_HELD_OUT_TRIALS = 15
DEFAULT_HELD_OUT_TRIAL_SEED = 0
NO_CONTACT = "no_contact"  # bt_gripper.classify.pixel_model.NO_CONTACT
WILSON_Z = 1.96  # 95 %
COMMAND = "evaluate-classifier"


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Adds --data/--from-sim, --model, --out (formerly --out-dir), --train, --min-accuracy and the
    simulated-data options."""
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--data", metavar="DIR", help="folder of labelled frames (one sub-folder per label)")
    source.add_argument(
        "--from-sim",
        action="store_true",
        help="render held-out frames with the simulated cell (object catalogue)",
    )
    parser.add_argument("--model", required=True, metavar="MODEL", help="model file (.json or .onnx)")
    out = parser.add_argument(
        "--out",
        dest="out_dir",
        metavar="DIR",
        help="where confusion.png and evaluation.json go (default: a new run folder under runs/)",
    )
    renamed(parser, out, "--out-dir")
    parser.add_argument(
        "--train",
        metavar="DIR",
        help="labelled frames to train the pixel baseline on; default: the frames the model "
        "records it was trained on (training.frames)",
    )
    parser.add_argument(
        "--min-accuracy",
        type=inputs.number_option(ge=0, le=1),
        default=0.0,
        metavar="A",
        help="exit 1 when the accuracy (0..1) is below this (default 0)",
    )
    add_sim_arguments(
        parser,
        DEFAULT_HELD_OUT_SEEDS,
        default_trials=DEFAULT_HELD_OUT_TRIALS,
        default_trial_seed=DEFAULT_HELD_OUT_TRIAL_SEED,
    )


@reporting_input_errors
def run(args: argparse.Namespace, cfg: Config) -> int:
    """Evaluates the model; 0 done, 1 below --min-accuracy, 2 bad input (before any frame is
    classified: the model, the data, the baseline's training folder and the output folder are
    all checked first)."""
    from bt_gripper.classify.baseline import pixels
    from bt_gripper.classify.features import NoContactError
    from bt_gripper.classify.model import load_model
    from bt_gripper.classify.report import confusion_png, evaluate

    model_path = Path(args.model)
    names: list[str] = []
    true: list[str] = []
    predicted: list[str] = []
    missing: list[dict[str, Any]] = []
    sources: list[str] = []
    no_frame: list[tuple[str, str]] = []
    rows: list[np.ndarray] = []  # the baseline's pixels of each frame (not the frame)
    try:
        model = load_model(model_path)
        print(f"{COMMAND}: {model.describe()}")
        if args.from_sim:
            request = sim_request(args, cfg.data)
            print(f"{COMMAND}: rendering {request.describe()}")
            triples = sim_triples(
                request, cfg.data, names, sources=sources, on_missing=lambda n, why: no_frame.append((n, why))
            )
        else:
            triples = folder_triples(Path(args.data), names, COMMAND)
        train, train_how = _baseline_frames(args, cfg, model)
        out_dir = _output_folder(args, cfg)
        for label, frame, reference in triples:
            rows.append(pixels(frame, reference))
            try:
                guess = model.classify(frame, reference).label
            except NoContactError as exc:
                guess = NO_CONTACT
                if label != NO_CONTACT:
                    missing.append({"frame": names[-1], "true": label, "reason": str(exc)})
            true.append(label)
            predicted.append(guess)
    except LocatedError as exc:
        raise exc.input_error(COMMAND) from None
    except ValueError as exc:  # a frame and its reference that do not fit together
        raise error_at(names[-1] if names else args.data, str(exc)) from None
    if not true:
        raise InputError.at(COMMAND, "no frames to evaluate")
    try:
        baseline_guesses = _baseline(train, rows)
    except LocatedError as exc:
        raise exc.input_error(COMMAND) from None
    except ValueError as exc:  # the training frames are of one label only
        raise InputError.at(str(args.train or args.model), f"baseline: {exc}") from None
    labels = list(dict.fromkeys([*model.class_names, *sorted(set(true) - set(model.class_names)),
                                 *sorted(set(predicted) - set(model.class_names))]))
    ev = evaluate(true, predicted, labels)
    correct = int(np.trace(ev.matrix))
    accuracy = correct / len(true)
    without = f"; {len(missing)} without visible contact count as wrong" if missing else ""
    summary = f"accuracy {_with_interval(correct, len(true))} ({correct} of {len(true)} frames{without})"
    print(summary)
    base_ev = None
    if baseline_guesses is None:
        print(f"  baseline (PCA + logistic regression on pixels): not trained: {train_how}")
    else:
        base_ev = evaluate(true, baseline_guesses, sorted(set(labels) | set(baseline_guesses)))
        right = int(np.trace(base_ev.matrix))
        verdict = "the model is better" if correct > right else "the baseline is as good or better"
        print(f"  baseline (PCA + logistic regression on pixels, trained on {train_how}): "
              f"{_with_interval(right, len(true))} ({right} of {len(true)}) -> {verdict}")
    by_source = _accuracy_by_source(true, predicted, sources)
    for source, (right, total) in by_source.items():
        print(f"  {source} frames: {100 * right / total:.1f}% ({right} of {total})")
    print_missing(no_frame)
    print(_table(ev, base_ev))
    unknown = sorted(set(true) - set(model.class_names) - {NO_CONTACT})
    if unknown:
        shown = ", ".join(inputs.printable(u) for u in unknown[:20]) + (" ..." if len(unknown) > 20 else "")
        print(f"labels the model does not know (always wrong): {shown}")
    title = f"{model_path.name} on {'simulated frames' if args.from_sim else Path(args.data).name}"
    footer = summary if base_ev is None else (
        f"{summary}; baseline {100 * base_ev.accuracy:.1f}%")
    picture = confusion_png(ev, title, footer)
    png = inputs.write_output(out_dir / "confusion.png", picture, "confusion matrix")
    wrong = [
        {"frame": n, "true": t, "predicted": p}
        for n, t, p in zip(names, true, predicted, strict=True)
        if t != p and p != NO_CONTACT
    ]
    report = {
        "model": str(model_path),
        "accuracy": accuracy,
        "accuracy_95": list(wilson(correct, len(true))),
        "baseline": _baseline_report(base_ev, train_how),
        "frames": len(true),
        "labels": labels,
        "matrix": ev.matrix.tolist(),
        "precision": _nan_none(ev.precision()),
        "recall": _nan_none(ev.recall()),
        "by_source": {
            kind: {
                "correct": right,
                "frames": total,
                "matrix": _matrix_of(kind, true, predicted, sources, labels),
            }
            for kind, (right, total) in by_source.items()
        },
        "misclassified": wrong,
        "no_contact": missing,
    }
    report_path = inputs.write_output(out_dir / "evaluation.json", json.dumps(report, indent=1) + "\n",
                                      "evaluation report")
    print(f"wrote {png} and {report_path}")
    if accuracy < args.min_accuracy:
        print(
            f"{COMMAND}: accuracy {accuracy:.3f} is below --min-accuracy {args.min_accuracy:g}",
            file=sys.stderr,
        )
        return EXIT_FAILED
    return EXIT_OK


def wilson(right: int, total: int, z: float = WILSON_Z) -> tuple[float, float]:
    """The Wilson score interval of ``right`` successes in ``total`` trials (95 % by default)."""
    if total <= 0:
        return (0.0, 1.0)
    p = right / total
    centre = (p + z * z / (2 * total)) / (1 + z * z / total)
    half = z * math.sqrt(p * (1 - p) / total + z * z / (4 * total * total)) / (1 + z * z / total)
    return (max(0.0, centre - half), min(1.0, centre + half))


def _with_interval(right: int, total: int) -> str:
    lo, hi = wilson(right, total)
    return f"{100 * right / total:.1f}% (95% CI {100 * lo:.1f}-{100 * hi:.1f}%)"


def _baseline_report(base_ev: Any, how: str) -> dict[str, Any]:
    if base_ev is None:
        return {"accuracy": None, "how": how}
    right = int(np.trace(base_ev.matrix))
    return {"accuracy": base_ev.accuracy, "accuracy_95": list(wilson(right, base_ev.total)), "how": how,
            "labels": list(base_ev.labels), "matrix": base_ev.matrix.tolist(),
            "recall": _nan_none(base_ev.recall())}


def _table(ev: Any, base_ev: Any) -> str:
    """The model's per-class table with the baseline's recall beside it."""
    lines = ev.table().splitlines()
    if base_ev is None:
        return "\n".join(lines)
    recall = dict(zip(base_ev.labels, base_ev.recall(), strict=True))
    out = [f"{lines[0]}  baseline recall"]
    for name, line in zip(ev.labels, lines[1:], strict=True):
        r = recall.get(name, float("nan"))
        out.append(f"{line}  {'-' if np.isnan(r) else f'{100 * r:.1f}%':>15}")
    return "\n".join(out)


def _output_folder(args: argparse.Namespace, cfg: Config) -> Path:
    """``--out`` (made now), or a new run folder under ``records.dir``: before any work, so that
    a place that cannot be written is found before the frames are classified."""
    if args.out_dir:
        return inputs.make_folder(args.out_dir, "output folder")
    from bt_gripper.engine.records import new_run_dir

    root = Path(cfg.settings.records.dir)
    try:
        return new_run_dir(root, COMMAND)
    except OSError as exc:
        raise InputError.at(str(root), f"cannot create the run folder: {exc.strerror or exc}") from None


def _baseline_frames(args: argparse.Namespace, cfg: Config, model: Any) -> tuple[Any, str]:
    """The baseline's training triples (None when there are none) and where they come from:
    ``--train``, or the frames the model records in ``training.frames``."""
    from ._folder_data import run_triples

    if getattr(args, "train", None):
        return folder_triples(Path(args.train), [], COMMAND), inputs.printable(str(args.train))
    training = getattr(model, "training", None)
    frames = training.get("frames") if isinstance(training, dict) else None
    if not isinstance(frames, dict):
        return None, "the model does not record its training frames: give them with --train DIR"
    if isinstance(frames.get("data"), str):
        folder = Path(frames["data"])
        if not folder.is_dir():
            return None, (f"the model's training folder {inputs.printable(str(folder))} is gone: "
                          "give it with --train DIR")
        shown = inputs.printable(str(folder))
        return folder_triples(folder, [], COMMAND), f"the model's training folder {shown}"
    runs = frames.get("runs")
    if isinstance(runs, list) and runs and all(isinstance(r, str) for r in runs):
        return run_triples([Path(r) for r in runs], [], COMMAND), f"the model's {len(runs)} training run(s)"
    if frames.get("sim") is True:
        request = _training_request(training, args)
        print(f"{COMMAND}: rendering the model's training frames for the baseline: {request.describe()}")
        return sim_triples(request, cfg.data, []), "the model's simulated training frames"
    return None, "the model's training.frames names no frames: give them with --train DIR"


def _training_request(training: dict[str, Any], args: argparse.Namespace) -> Any:
    """The simulated request a model records (``SimRequest.training_metadata``)."""
    from ._classifier_data import SimDataError, SimRequest, parse_area_range, parse_seeds

    try:
        trials = training.get("trials") or {}
        return SimRequest(
            objects=tuple(str(o) for o in training["objects"]),
            seeds=parse_seeds(str(training["seeds"])),
            count=int(training["count"]),
            grain_share=float(training["grain_share"]),
            area=str(training["area"]),
            area_range=parse_area_range(str(training["area_range"])),
            trials=int(trials.get("per_object", 0)),
            trial_seed=int(trials.get("series_seed", 0)),
            tree=str(trials.get("tree", "singulation.yaml")),
            jobs=getattr(args, "jobs", 1) or 1,
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise SimDataError(str(args.model), f"training: the simulated request it records is incomplete "
                                            f"({exc}): give the baseline's frames with --train DIR") from None


def _baseline(train: Any, rows: list[np.ndarray]) -> list[str] | None:
    """The pixel baseline's guess for each evaluated frame's ``rows``, trained on ``train``
    (triples); None without training frames."""
    from bt_gripper.classify.baseline import PixelBaseline

    if train is None:
        return None
    return PixelBaseline.fit(train).predict_rows(rows)


def _accuracy_by_source(
    true: list[str], predicted: list[str], sources: list[str]
) -> dict[str, tuple[int, int]]:
    """(correct, frames) per kind of simulated frame, when there are frames of several kinds."""
    if len(sources) != len(true) or len(set(sources)) < 2:
        return {}
    out = {}
    for kind in SOURCES:
        pairs = [(t, p) for t, p, s in zip(true, predicted, sources, strict=True) if s == kind]
        if pairs:
            out[kind] = (sum(t == p for t, p in pairs), len(pairs))
    return out


def _matrix_of(
    kind: str, true: list[str], predicted: list[str], sources: list[str], labels: list[str]
) -> list[list[int]]:
    """The confusion matrix (rows true, columns predicted, in ``labels`` order) of one kind of frame."""
    index = {label: i for i, label in enumerate(labels)}
    matrix = np.zeros((len(labels), len(labels)), int)
    for t, p, s in zip(true, predicted, sources, strict=True):
        if s == kind and p in index:
            matrix[index[t], index[p]] += 1
    return matrix.tolist()


def _nan_none(values: np.ndarray) -> list[float | None]:
    return [None if np.isnan(v) else float(v) for v in values]
