"""Evaluate a tactile classifier on labelled frames: accuracy next to a plain baseline's,
per-class table, confusion PNG.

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
``MODEL`` is a ``.json`` feature model or an ``.onnx`` network with its ``.onnx.json``
sidecar. A frame without visible contact counts as wrong and is listed.

Prints the accuracy (and, for simulated frames, that of each kind) and, beside it, that of a
plain baseline (:mod:`bt_gripper.classify.baseline`: PCA and logistic regression on the
downsampled difference pixels): trained on ``--train DIR`` (give the folder the model was
trained on: the same split), or else cross-validated on the evaluated frames themselves (two
folds, each trial or session folder wholly in one fold), which favours the baseline. Then a
per-class table. Writes ``confusion.png`` and ``evaluation.json`` (accuracy, the baseline's,
labels, matrix, misclassified frames, and per kind of simulated frame its matrix) into
``--out DIR``, by default into a new run folder ``runs/<UTC stamp>-evaluate-classifier``
(``records.dir``), never next to the model. The model, the data, ``--train`` and the output
folder are checked before any frame is classified: a bad one is one error line naming it.
Exit status: 0 done, 1 accuracy below ``--min-accuracy``, 2 bad input.
"""

from __future__ import annotations

import argparse
import json
import re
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
NO_CONTACT = "(no contact)"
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
        help="labelled frames to train the pixel baseline on (the model's training folder); "
        "default: cross-validate it on the evaluated frames",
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
    rows: list[tuple[str, np.ndarray]] = []  # the baseline's pixels of each frame (not the frame)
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
        train = folder_triples(Path(args.train), [], COMMAND) if getattr(args, "train", None) else None
        out_dir = _output_folder(args, cfg)
        for label, frame, reference in triples:
            rows.append((label, pixels(frame, reference)))
            try:
                guess = model.classify(frame, reference).label
            except NoContactError as exc:
                guess = NO_CONTACT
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
        baseline_accuracy, baseline_how = _baseline(args, train, rows, names)
    except LocatedError as exc:
        raise exc.input_error(COMMAND) from None
    except ValueError as exc:  # --train holds frames of one label only
        raise InputError.at(str(args.train), f"baseline: {exc}") from None
    labels = list(model.class_names) + sorted(set(true) - set(model.class_names))
    scored = [(t, p) for t, p in zip(true, predicted, strict=True) if p != NO_CONTACT]
    ev = evaluate([t for t, _ in scored], [p for _, p in scored], labels)
    correct = int(np.trace(ev.matrix))
    accuracy = correct / len(true)
    without = f"; {len(missing)} without visible contact count as wrong" if missing else ""
    summary = f"accuracy {100 * accuracy:.1f}% ({correct} of {len(true)} frames{without})"
    print(summary)
    if baseline_accuracy is None:
        print(f"  baseline (PCA + logistic regression on pixels): {baseline_how}")
    else:
        better = accuracy > baseline_accuracy
        verdict = "the model is better" if better else "the baseline is as good or better"
        print(f"  baseline (PCA + logistic regression on pixels, {baseline_how}): "
              f"{100 * baseline_accuracy:.1f}% -> {verdict}")
    by_source = _accuracy_by_source(true, predicted, sources)
    for source, (right, total) in by_source.items():
        print(f"  {source} frames: {100 * right / total:.1f}% ({right} of {total})")
    print_missing(no_frame)
    print(ev.table())
    unknown = sorted(set(true) - set(model.class_names))
    if unknown:
        shown = ", ".join(inputs.printable(u) for u in unknown[:20]) + (" ..." if len(unknown) > 20 else "")
        print(f"labels the model does not know (always wrong): {shown}")
    title = f"{model_path.name} on {'simulated frames' if args.from_sim else Path(args.data).name}"
    picture = confusion_png(ev, title, summary)
    png = inputs.write_output(out_dir / "confusion.png", picture, "confusion matrix")
    wrong = [
        {"frame": n, "true": t, "predicted": p}
        for n, t, p in zip(names, true, predicted, strict=True)
        if t != p and p != NO_CONTACT
    ]
    report = {
        "model": str(model_path),
        "accuracy": accuracy,
        "baseline": {"accuracy": baseline_accuracy, "how": baseline_how},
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


def _baseline(args: argparse.Namespace, train: Any, rows: list[tuple[str, np.ndarray]],
              names: list[str]) -> tuple[float | None, str]:
    """The pixel baseline's accuracy on the evaluated frames' ``rows`` and how it was trained:
    on ``train`` (triples of ``--train``) or cross-validated on the rows themselves."""
    from bt_gripper.classify.baseline import PixelBaseline

    labels = [label for label, _ in rows]
    if train is not None:
        guesses = PixelBaseline.fit(train).predict_rows([row for _, row in rows])
        right = sum(g == label for g, label in zip(guesses, labels, strict=True))
        return right / len(rows), f"trained on {inputs.printable(str(args.train))}"
    folds = _two_folds([_group(name) for name in names], labels)
    if folds is None:
        return None, "too few frames or trials per label to cross-validate"
    right = 0
    for held in (0, 1):
        fit = [r for r, fold in zip(rows, folds, strict=True) if fold != held]
        test = [r for r, fold in zip(rows, folds, strict=True) if fold == held]
        if len({label for label, _ in fit}) < 2:
            return None, "too few labels in a fold to cross-validate"
        baseline = PixelBaseline.fit_rows([row for _, row in fit], [label for label, _ in fit])
        guesses = baseline.predict_rows([row for _, row in test])
        right += sum(g == label for g, (label, _) in zip(guesses, test, strict=True))
    return right / len(rows), "2-fold cross-validated on these frames, split by trial"


def _group(name: str) -> str:
    """The trial or session a frame belongs to: a simulated grasp's object and seed, a
    simulated trial, or a file's folder plus its ``s<seed>``/``t<trial>`` prefix (the names
    render-dataset writes); any other file is its own group."""
    if " frame " in name:
        return name.split(" frame ")[0]
    if " trial " in name:
        return name
    path = Path(name)
    prefix = path.stem.split("_")[0] if re.fullmatch(r"[st]\d+_\d+", path.stem) else path.stem
    return f"{path.parent}/{prefix}"


def _two_folds(groups: list[str], labels: list[str]) -> list[int] | None:
    """Fold 0 or 1 per frame; every group wholly in one fold, alternating within each label."""
    fold_of: dict[tuple[str, str], int] = {}
    count: dict[str, int] = {}
    for group, label in zip(groups, labels, strict=True):
        key = (label, group)
        if key not in fold_of:
            fold_of[key] = count.get(label, 0) % 2
            count[label] = count.get(label, 0) + 1
    if any(n < 2 for n in count.values()):
        return None
    return [fold_of[(label, group)] for group, label in zip(groups, labels, strict=True)]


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
