"""Evaluate a tactile classifier on labelled frames: accuracy, per-class table, confusion PNG.

    python main.py evaluate-classifier --data DIR --model MODEL [--out-dir DIR] [--min-accuracy A]
    python main.py evaluate-classifier --from-sim --seeds 1000:1010 --model MODEL [--out-dir DIR]

``--data DIR`` follows the layout of bt_gripper/classify/dataset.py (rendered or real frames);
``--from-sim`` renders frames with the simulated cell like ``render-dataset`` (use seeds the
model was not trained on). ``MODEL`` is a ``.json`` feature model or an ``.onnx`` network with
its ``.onnx.json`` sidecar. A frame without visible contact counts as wrong and is listed.

Prints the accuracy and a per-class precision/recall table, and writes ``confusion.png`` and
``evaluation.json`` (accuracy, labels, matrix, misclassified frames) into ``--out-dir``, by
default next to the model as ``<model name>.confusion.png`` and ``<model name>.evaluation.json``.
Exit status: 0 done, 1 accuracy below ``--min-accuracy``, 2 bad input.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from ._classifier_data import SimDataError, add_sim_arguments, folder_triples, sim_request, sim_triples

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2
DEFAULT_HELD_OUT_SEEDS = "1000:1010"
NO_CONTACT = "(no contact)"


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Adds --data/--from-sim, --model, --out-dir, --min-accuracy and the simulated-data options."""
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--data", metavar="DIR", help="folder of labelled frames (one sub-folder per label)")
    source.add_argument(
        "--from-sim",
        action="store_true",
        help="render held-out frames with the simulated cell (object catalogue)",
    )
    parser.add_argument("--model", required=True, metavar="MODEL", help="model file (.json or .onnx)")
    parser.add_argument(
        "--out-dir",
        metavar="DIR",
        help="where confusion.png and evaluation.json go (default: next to the model)",
    )
    parser.add_argument(
        "--min-accuracy",
        type=float,
        default=0.0,
        metavar="A",
        help="exit 1 when the accuracy (0..1) is below this (default 0)",
    )
    add_sim_arguments(parser, DEFAULT_HELD_OUT_SEEDS)


def run(args: argparse.Namespace, config: dict[str, Any]) -> int:
    """Evaluates the model; 0 done, 1 below --min-accuracy, 2 bad input."""
    import cv2

    from bt_gripper.classify.dataset import DatasetError
    from bt_gripper.classify.features import NoContactError
    from bt_gripper.classify.model import ModelError, load_model
    from bt_gripper.classify.report import confusion_image, evaluate

    model_path = Path(args.model)
    names: list[str] = []
    true: list[str] = []
    predicted: list[str] = []
    missing: list[dict[str, Any]] = []
    try:
        model = load_model(model_path)
        print(f"evaluate-classifier: {model.describe()}")
        if args.from_sim:
            request = sim_request(args, config)
            print(f"evaluate-classifier: rendering {request.describe()}")
            triples = sim_triples(request, config, names)
        else:
            triples = folder_triples(Path(args.data), names, "evaluate-classifier")
        for label, frame, reference in triples:
            try:
                guess = model.classify(frame, reference).label
            except NoContactError as exc:
                guess = NO_CONTACT
                missing.append({"frame": names[-1], "true": label, "reason": str(exc)})
            true.append(label)
            predicted.append(guess)
    except (DatasetError, ModelError, SimDataError) as exc:
        print(f"evaluate-classifier: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except ValueError as exc:  # a frame and its reference that do not fit together
        print(f"evaluate-classifier: {names[-1] if names else args.data}: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if not true:
        print("evaluate-classifier: no frames to evaluate", file=sys.stderr)
        return EXIT_BAD_INPUT
    labels = list(model.class_names) + sorted(set(true) - set(model.class_names))
    scored = [(t, p) for t, p in zip(true, predicted, strict=True) if p != NO_CONTACT]
    ev = evaluate([t for t, _ in scored], [p for _, p in scored], labels)
    correct = int(np.trace(ev.matrix))
    accuracy = correct / len(true)
    without = f"; {len(missing)} without visible contact count as wrong" if missing else ""
    summary = f"accuracy {100 * accuracy:.1f}% ({correct} of {len(true)} frames{without})"
    print(summary)
    print(ev.table())
    unknown = sorted(set(true) - set(model.class_names))
    if unknown:
        print(f"labels the model does not know (always wrong): {', '.join(unknown)}")
    out_dir = Path(args.out_dir) if args.out_dir else model_path.parent
    prefix = "" if args.out_dir else f"{model_path.name}."
    out_dir.mkdir(parents=True, exist_ok=True)
    png = out_dir / f"{prefix}confusion.png"
    title = f"{model_path.name} on {'simulated frames' if args.from_sim else Path(args.data).name}"
    cv2.imwrite(str(png), confusion_image(ev, title, summary))
    wrong = [
        {"frame": n, "true": t, "predicted": p}
        for n, t, p in zip(names, true, predicted, strict=True)
        if t != p and p != NO_CONTACT
    ]
    report = {
        "model": str(model_path),
        "accuracy": accuracy,
        "frames": len(true),
        "labels": labels,
        "matrix": ev.matrix.tolist(),
        "precision": _nan_none(ev.precision()),
        "recall": _nan_none(ev.recall()),
        "misclassified": wrong,
        "no_contact": missing,
    }
    report_path = out_dir / f"{prefix}evaluation.json"
    report_path.write_text(json.dumps(report, indent=1) + "\n", encoding="utf-8")
    print(f"wrote {png} and {report_path}")
    if accuracy < args.min_accuracy:
        print(
            f"evaluate-classifier: accuracy {accuracy:.3f} is below --min-accuracy {args.min_accuracy:g}",
            file=sys.stderr,
        )
        return EXIT_FAILED
    return EXIT_OK


def _nan_none(values: np.ndarray) -> list[float | None]:
    return [None if np.isnan(v) else float(v) for v in values]
