"""Hostile input to the pixel classifier: every case ends in one located error line and exit
status 2 (no traceback, within 5 s and 1 GiB), through ``main.py`` as a process.

``train-classifier``'s new options (``--arch``, ``--augment``, ``--components``,
``--seed-augment``, ``--from-runs``) NaN, infinite, negative, huge or unknown; run folders that
are no record, a trials report, keep no frames, do not say which object they held, or keep a
frame without its reference, cut short, not an image or claiming 20000 x 20000 px; pixel model
files with a version of the wrong type, wrong lengths, NaN, a bad gate, unknown keys.
"""

from __future__ import annotations

import json
import struct
import zlib
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hostile import cli, refused

from bt_gripper.classify.pixel_model import PixelModel
from bt_gripper.classify.pixels import feature_count

REAL = Path(__file__).parent / "data" / "real_gelsight" / "gelslam_balls"
PRESSES = ["ball_6.310mm_01.png", "ball_9.500mm_00.png"]

Setup = Callable[[Path], list[str]]


def _base_model() -> dict[str, object]:
    n = feature_count()
    model = PixelModel(("ball", "nut"), np.zeros(n), np.ones(n), np.zeros((n, 2)), np.zeros(2))
    return model.to_json_dict()


BASE = _base_model()


def pixel_model(**changes: object) -> bytes:
    """A valid pixel model's JSON with ``changes`` (``a.b`` for a nested key; None deletes)."""
    data = json.loads(json.dumps(BASE))
    for dotted, value in changes.items():
        target = data
        *parents, last = dotted.split(".")
        for part in parents:
            target = target[part]
        if value is None:
            del target[last]
        else:
            target[last] = value
    return json.dumps(data).encode()


def png_header(width: int, height: int) -> bytes:
    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    ihdr = struct.pack(">IIBBBBB", width, height, 1, 0, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\x00"))
            + chunk(b"IEND", b""))


def run_folder(root: Path, *, obj: str | None = "almond", backend: str = "sim", frames: int = 1) -> Path:
    """A run record folder (events, config) that kept ``frames`` tactile frames."""
    root.mkdir(parents=True)
    (root / "events.jsonl").write_text('{"tick": 0, "t": 0.0, "kind": "start"}\n')
    sim = f"sim: {{object: {obj}}}\n" if obj else ""
    (root / "config.yaml").write_text(f"backend: {backend}\n{sim}")
    if frames:
        (root / "tactile").mkdir()
    for i in range(frames):
        (root / "tactile" / f"{i:06d}.png").write_bytes((REAL / PRESSES[i % 2]).read_bytes())
        (root / "tactile" / f"{i:06d}.reference.png").write_bytes((REAL / "reference.png").read_bytes())
    return root


# -- train-classifier options ---------------------------------------------------------------------
OPTIONS: dict[str, tuple[list[str], str, str]] = {
    # name: (extra argv, place, gist)
    "arch mobilenet_v2": (["--arch", "mobilenet_v2"], "--arch", "needs PyTorch"),
    "arch unknown": (["--arch", "resnet"], "main.py train-classifier", "invalid choice: 'resnet'"),
    "augment nan": (["--augment", "nan"], "main.py train-classifier", "--augment"),
    "augment inf": (["--augment", "inf"], "main.py train-classifier", "--augment"),
    "augment negative": (["--augment", "-1"], "main.py train-classifier", "--augment"),
    "augment huge": (["--augment", "21"], "main.py train-classifier", "--augment"),
    "augment fraction": (["--augment", "1.5"], "main.py train-classifier", "--augment"),
    "augment word": (["--augment", "many"], "main.py train-classifier", "--augment"),
    "components zero": (["--components", "0"], "main.py train-classifier", "--components"),
    "components nan": (["--components", "nan"], "main.py train-classifier", "--components"),
    "components huge": (["--components", "1001"], "main.py train-classifier", "--components"),
    "components -inf": (["--components", "-inf"], "main.py train-classifier", "--components"),
    "seed negative": (["--seed-augment", "-1"], "main.py train-classifier", "--seed-augment"),
    "seed nan": (["--seed-augment", "nan"], "main.py train-classifier", "--seed-augment"),
    "seed beyond 32 bits": (["--seed-augment", "4294967296"], "main.py train-classifier", "--seed-augment"),
    "hidden for pixels": (["--hidden", "8"], "--hidden", "only for --arch features"),
    "alpha for pixels": (["--alpha", "0.5"], "--alpha", "only for --arch features"),
    "c nan": (["--c", "nan"], "main.py train-classifier", "--c"),
    "threshold inf": (["--threshold-grey", "inf"], "main.py train-classifier", "--threshold-grey"),
    "out not json": (["--out", "m.txt"], "m.txt", "must end in .json"),
    "out below a file": (["--out", "notes.txt/m.json"], "notes.txt/m.json", ""),
    "runs and data": (["--data", "data"], "main.py train-classifier", "not allowed with argument"),
    "rows above the array cap": (["--set", "inputs.array_mib=0.01"], "--augment",
                                 "above the cap of 0.01 MiB (inputs.array_mib; raise it with"),
}


@pytest.mark.parametrize("name", list(OPTIONS))
def test_train_classifier_options(tmp_path: Path, name: str) -> None:
    run_folder(tmp_path / "run")
    (tmp_path / "notes.txt").write_text("a file\n")
    extra, place, gist = OPTIONS[name]
    argv = ["train-classifier", "--from-runs", "run", *extra]
    if "--out" not in extra:
        argv += ["--out", "m.json"]
    refused(cli(tmp_path, *argv), place=place, contains=gist or None)
    assert not (tmp_path / "m.json").exists()


# -- --from-runs ------------------------------------------------------------------------------------
def _no_record(root: Path) -> list[str]:
    (root / "run").mkdir()
    return ["run"]


def _trials_report(root: Path) -> list[str]:
    (root / "run").mkdir()
    (root / "run" / "trials.jsonl").write_text("{}\n")
    return ["run"]


def _a_file(root: Path) -> list[str]:
    (root / "run").write_text("not a folder\n")
    return ["run"]


def _no_frames(root: Path) -> list[str]:
    run_folder(root / "run", frames=0)
    return ["run"]


def _real_without_object(root: Path) -> list[str]:
    run_folder(root / "run", obj=None, backend="real")
    return ["run"]


def _real_trial_not_held(root: Path) -> list[str]:
    run_folder(root / "report" / "records" / "singulation" / "almond-000", obj=None, backend="real")
    (root / "report" / "trials.jsonl").write_text(json.dumps(
        {"tree": "singulation", "object": "almond", "index": 0, "operator": {"held": False}}) + "\n")
    return ["report/records/singulation/almond-000"]


def _frame_without_reference(root: Path) -> list[str]:
    run_folder(root / "run")
    (root / "run" / "tactile" / "000000.reference.png").unlink()
    return ["run"]


def _frame(data: bytes) -> Setup:
    def setup(root: Path) -> list[str]:
        run_folder(root / "run")
        (root / "run" / "tactile" / "000000.png").write_bytes(data)
        return ["run"]
    return setup


def _reference(data: bytes) -> Setup:
    def setup(root: Path) -> list[str]:
        run_folder(root / "run")
        (root / "run" / "tactile" / "000000.reference.png").write_bytes(data)
        return ["run"]
    return setup


def _loop(root: Path) -> list[str]:
    run_folder(root / "run")
    (root / "run" / "tactile" / "loop").symlink_to("..", target_is_directory=True)
    return ["run"]


def _second_missing(root: Path) -> list[str]:
    run_folder(root / "run")
    return ["run", "gone"]


REAL_PNG = (REAL / PRESSES[0]).read_bytes()
RUNS: dict[str, tuple[Setup, str, str]] = {
    # name: (setup -> run folders, place, gist)
    "not a record": (_no_record, "run", "not a run record (no events.jsonl)"),
    "a trials report": (_trials_report, "run", "a trials report, not a run record"),
    "a file": (_a_file, "run", "not a folder"),
    "missing": (lambda root: ["nowhere"], "nowhere", "no such folder"),
    "second missing": (_second_missing, "gone", "no such folder"),
    "kept no frames": (_no_frames, "run", "no run kept a tactile frame"),
    "real run, no object": (_real_without_object, "run", "which object this run held is not recorded"),
    "real trial not held": (_real_trial_not_held, "report/records/singulation/almond-000",
                            "which object this run held is not recorded"),
    "frame without reference": (_frame_without_reference, "run/tactile/000000.png", "no reference beside it"),
    "frame not an image": (_frame(b"GIF89a not really"), "run/tactile/000000.png", ""),
    "frame cut short": (_frame(REAL_PNG[: len(REAL_PNG) // 2]), "run/tactile/000000.png", ""),
    "frame empty": (_frame(b""), "run/tactile/000000.png", ""),
    "frame 20000 x 20000": (_frame(png_header(20000, 20000)), "run/tactile/000000.png", "pixels"),
    "frame 4 x 4": (_frame(png_header(4, 4)), "run/tactile/000000.png", ""),
    "reference cut short": (_reference(REAL_PNG[:100]), "run/tactile/000000.reference.png", ""),
    "a symbolic-link loop": (_loop, "run/tactile/loop/tactile", "symbolic link leads back"),
}


@pytest.mark.parametrize("name", list(RUNS))
def test_from_runs_refuses_bad_run_folders(tmp_path: Path, name: str) -> None:
    setup, place, gist = RUNS[name]
    folders = setup(tmp_path)
    outcome = cli(tmp_path, "train-classifier", "--from-runs", *folders, "--out", "m.json")
    refused(outcome, place=place, contains=gist or None)
    assert not (tmp_path / "m.json").exists()


def test_from_runs_trains_on_kept_frames_labelled_by_object(tmp_path: Path) -> None:
    run_folder(tmp_path / "a", obj="almond", frames=2)
    run_folder(tmp_path / "b", obj="peanut", frames=2)
    # A trial of a report on the real cell: the operator confirmed it held the golf ball.
    report = tmp_path / "report"
    run_folder(report / "records" / "singulation" / "golf_ball-003", obj=None, backend="real", frames=2)
    (report / "trials.jsonl").write_text(json.dumps(
        {"tree": "singulation", "object": "golf_ball", "index": 3, "operator": {"held": True}}) + "\n")
    empty = run_folder(tmp_path / "c", frames=0)
    trial = str(report / "records" / "singulation" / "golf_ball-003")
    outcome = cli(tmp_path, "train-classifier", "--from-runs", "a", "b", trial, str(empty),
                  "--out", "m.json", "--augment", "1", "--components", "2")
    assert outcome.code == 0, outcome.describe()
    assert "c: warning: no kept frames" in outcome.err
    model = json.loads((tmp_path / "m.json").read_text())
    assert model["kind"] == "pixels"
    assert model["class_names"] == ["almond", "golf_ball", "peanut"]
    assert model["training"]["samples_per_class"] == {"almond": 2, "golf_ball": 2, "peanut": 2}
    assert model["training"]["frames"]["runs"][0] == str((tmp_path / "a").resolve())
    # evaluate-classifier trains its baseline on those same runs' frames.
    data = tmp_path / "data"
    for label in ("almond", "peanut"):
        (data / label).mkdir(parents=True)
        (data / label / "f.png").write_bytes((REAL / PRESSES[0]).read_bytes())
    (data / "reference.png").write_bytes((REAL / "reference.png").read_bytes())
    outcome = cli(tmp_path, "evaluate-classifier", "--data", "data", "--model", "m.json", "--out", "ev")
    assert outcome.code == 0, outcome.describe()
    report = json.loads((tmp_path / "ev" / "evaluation.json").read_text())
    assert report["baseline"]["how"] == "the model's 4 training run(s)"
    assert report["baseline"]["matrix"] and "baseline recall" in outcome.out


# -- pixel model files ------------------------------------------------------------------------------
N = feature_count()
MODELS: dict[str, tuple[bytes, str]] = {
    # name: (model file, gist of the message after the file's name)
    "version a string": (pixel_model(pixel_version="1"), "pixel_version: expected an integer"),
    "version a boolean": (pixel_model(pixel_version=True),
                          "pixel_version: expected an integer, got a boolean"),
    "another version": (pixel_model(pixel_version=99), "retrain it with train-classifier"),
    "feature count off": (pixel_model(feature_count=N - 1), "retrain it with train-classifier"),
    "gate threshold zero": (pixel_model(**{"gate.threshold_grey": 0}),
                            "gate.threshold_grey: expected in (0, 765]"),
    "gate threshold huge": (pixel_model(**{"gate.threshold_grey": 1e400}), "gate.threshold_grey"),
    "gate min px fraction": (pixel_model(**{"gate.min_contact_px": 1.5}),
                             "gate.min_contact_px: expected an integer"),
    "gate min px zero": (pixel_model(**{"gate.min_contact_px": 0}), "gate.min_contact_px"),
    "gate fraction zero": (pixel_model(**{"gate.max_contact_fraction": 0}), "gate.max_contact_fraction"),
    "gate unknown key": (pixel_model(**{"gate.sigma": 1}), "gate.sigma: unknown key"),
    "gate a list": (pixel_model(gate=[1, 2]), "gate: expected a JSON object, got a list of 2"),
    "one class": (pixel_model(class_names=["ball"]), "class_names: expected a list of 2 to"),
    "twice the same class": (pixel_model(class_names=["ball", "ball"]), "expected distinct names"),
    "a class of no name": (pixel_model(class_names=["ball", ""]), "class_names[1]"),
    "mean too short": (pixel_model(**{"normalisation.mean": [0.0]}),
                       f"normalisation.mean: expected {N} numbers"),
    "scale zero": (pixel_model(**{"normalisation.scale": [0.0] * N}),
                   "normalisation.scale[0]: expected a number > 0"),
    "mean a string": (pixel_model(**{"normalisation.mean": ["0"] * N}),
                      "normalisation.mean[0]: expected a finite"),
    "normalisation missing": (pixel_model(normalisation=None), "normalisation: missing"),
    "weights one row": (pixel_model(weights=[[0.0, 0.0]]), f"weights: expected {N} rows"),
    "weights three columns": (pixel_model(weights=[[0.0, 0.0, 0.0]] * N), "weights: 3 numbers a row for 2"),
    "weights a word": (pixel_model(weights=[["w", 0.0]] + [[0.0, 0.0]] * (N - 1)), "weights[0][0]"),
    "weights ragged": (pixel_model(weights=[[0.0, 0.0]] + [[0.0]] * (N - 1)),
                       "weights[1]: expected 2 numbers"),
    "bias too long": (pixel_model(bias=[0.0, 0.0, 0.0]), "bias: expected 2 numbers"),
    "bias missing": (pixel_model(bias=None), "bias: missing"),
    "unknown key": (pixel_model(layers=[]), "layers: unknown key"),
    "training a list": (pixel_model(training=[1]), "training: expected a JSON object"),
    "nan weight": (pixel_model().replace(b'"bias": [0.0, 0.0]', b'"bias": [NaN, 0.0]'), "bias"),
    "deep training": (pixel_model().replace(b'"training": {}', b'"training": ' + b"[" * 200 + b"]" * 200),
                      "nest"),
    "not utf-8": (pixel_model().replace(b'"ball"', b'"b\xffll"'), "UTF-8"),
    "cut short": (pixel_model()[:5000], ""),
}


@pytest.mark.parametrize("name", list(MODELS))
def test_bad_pixel_model_files_are_refused_with_the_field(tmp_path: Path, name: str) -> None:
    data, gist = MODELS[name]
    (tmp_path / "m.json").write_bytes(data)
    refused(cli(tmp_path, "evaluate-classifier", "--data", "data", "--model", "m.json", "--out", "ev"),
            place="m.json", contains=gist or None)
    assert not (tmp_path / "ev").exists()


def test_the_base_pixel_model_itself_loads(tmp_path: Path) -> None:
    """The cases above change one thing of a model that is fine as it is."""
    from bt_gripper.classify.model import load_model

    (tmp_path / "m.json").write_bytes(pixel_model())
    assert isinstance(load_model(tmp_path / "m.json"), PixelModel)
