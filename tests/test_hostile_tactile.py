"""Hostile input to the tactile and classifier commands: every case ends in one located error
line and exit status 2 (no traceback, within 5 s and 1 GiB), through ``main.py`` as a process.

``tactile``, ``calibrate-tactile``, ``train-classifier``, ``evaluate-classifier`` and
``render-dataset`` are given images that are too small, cut short, not images or claim 20000 x
20000 px in their header; calibrations with NaN, infinite, zero or huge slope gains, an all-zero
or one-slope table, wrong shapes and dtypes, pickles, an archive member claiming GBs; model files
with a boolean version, string weights, wrong lengths, deep nesting, unknown keys, not JSON or
not UTF-8; every numeric option NaN, infinite, negative or huge; outputs below a file, on a
folder, in a missing folder or on /dev/full; data folders with symbolic-link loops; labels with
control characters (printed escaped).
"""

from __future__ import annotations

import io
import json
import struct
import zlib
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest
from hostile import cli, refused

from bt_gripper.classify import DEFAULT_MODEL
from bt_gripper.tactile_files import DEFAULT_CALIBRATION

REAL = Path(__file__).parent / "data" / "real_gelsight" / "gelslam_balls"
# Presses fully on the gel (calibrate-tactile uses them all).
PRESSES = ["ball_6.310mm_01.png", "ball_6.310mm_08.png", "ball_6.310mm_10.png", "ball_6.310mm_14.png"]
SHIPPED_CALIBRATION = {k: v for k, v in np.load(DEFAULT_CALIBRATION).items()}
SHIPPED_MODEL = json.loads(DEFAULT_MODEL.read_text(encoding="utf-8"))
ESC = "\x1b"

Setup = Callable[[Path], list[str]]


@pytest.fixture
def cell(tmp_path: Path) -> Path:
    """A folder with a real reference frame, real ball presses and a file (to write below)."""
    (tmp_path / "ref.png").write_bytes((REAL / "reference.png").read_bytes())
    for name in PRESSES:
        (tmp_path / name).write_bytes((REAL / name).read_bytes())
    (tmp_path / "notes.txt").write_text("a file, not a folder\n")
    return tmp_path


# -- crafted files ------------------------------------------------------------------------------
def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def png_header(width: int, height: int) -> bytes:
    """A PNG whose header claims ``width`` x ``height`` 1-bit grey pixels (a few dozen bytes:
    its pixel data is one empty row; a decoder that trusted the header would allocate it all)."""
    ihdr = struct.pack(">IIBBBBB", width, height, 1, 0, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", zlib.compress(b"\x00"))
            + _chunk(b"IEND", b""))


def png(image: np.ndarray) -> bytes:
    return cv2.imencode(".png", image)[1].tobytes()


def npz(arrays: dict[str, object]) -> bytes:
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)  # type: ignore[arg-type]
    return buffer.getvalue()


def calibration(**changes: object) -> bytes:
    """The shipped calibration's arrays with ``changes`` (None drops an array)."""
    arrays = dict(SHIPPED_CALIBRATION)
    for key, value in changes.items():
        if value is None:
            arrays.pop(key)
        else:
            arrays[key] = value
    return npz(arrays)


def zip_bomb() -> bytes:
    """An .npz whose table member claims 3.2 GB uncompressed in the archive's directory (the
    archive itself is a few kB)."""
    data = bytearray(calibration())
    claimed = struct.pack("<I", 3_200_000_000)
    start = 0
    while (at := data.find(b"PK\x01\x02", start)) >= 0:  # central directory entries
        name_len = struct.unpack_from("<H", data, at + 28)[0]
        if data[at + 46: at + 46 + name_len] == b"table.npy":
            data[at + 24: at + 28] = claimed
        start = at + 4
    return bytes(data)


def model(**changes: object) -> bytes:
    """The shipped model's JSON with ``changes`` (keys of the top level, or ``path.to.key``
    strings; a list index as a number)."""
    data = json.loads(json.dumps(SHIPPED_MODEL))
    for dotted, value in changes.items():
        target = data
        *parents, last = dotted.split(".")
        for part in parents:
            target = target[int(part)] if isinstance(target, list) else target[part]
        if isinstance(target, list):
            target[int(last)] = value
        else:
            target[last] = value
    return json.dumps(data).encode()


def weights_with(row: int, col: int, value: object) -> list[list[object]]:
    weights = json.loads(json.dumps(SHIPPED_MODEL["layers"][0]["weights"]))
    weights[row][col] = value
    return weights


def data_folder(root: Path, labels: dict[str, list[str]]) -> Path:
    """A data folder: one sub-folder per label holding the real presses named, and the
    reference at the top."""
    root.mkdir()
    (root / "reference.png").write_bytes((REAL / "reference.png").read_bytes())
    for label, names in labels.items():
        (root / label).mkdir()
        for name in names:
            (root / label / name).write_bytes((REAL / name).read_bytes())
    return root


def write(path: Path, data: bytes) -> str:
    path.write_bytes(data)
    return path.name


# -- images -------------------------------------------------------------------------------------
def _tactile(image: str) -> list[str]:
    return ["tactile", "--reference", "ref.png", "--", image]


TINY = {  # images too small for a tactile frame: (height, width)
    "1xN": (1, 50), "Nx1": (50, 1), "2x2": (2, 2), "7x300": (7, 300),
}
IMAGES: dict[str, tuple[Callable[[], bytes | None], str]] = {
    **{kind: (lambda shape=shape: png(np.zeros((*shape, 3), np.uint8)),
              f"size {shape[1]}x{shape[0]} differs from the reference's 320x240")
       for kind, shape in TINY.items()},
    "0-byte": (lambda: b"", "not an image file that can be read"),
    "truncated PNG": (lambda: (REAL / PRESSES[0]).read_bytes()[:30000],
                      "the image is cut short or damaged (image file is truncated"),
    "truncated JPEG": (lambda: cv2.imencode(".jpg", cv2.imread(str(REAL / PRESSES[0])))[1].tobytes()[:9000],
                       "the image is cut short or damaged (image file is truncated"),
    "not an image": (lambda: b"this is not an image at all", "not an image file that can be read"),
    "a PPM header that lies": (lambda: b"P6 this is not a PPM", "cannot read the image's header"),
    "20000x20000 header": (lambda: png_header(20000, 20000), "size 20000x20000 differs from the reference's"),
    "above the pixel cap": (lambda: png_header(6000, 5000), "size 6000x5000 differs from the reference's"),
    "a folder": (lambda: None, "it is a folder"),
}


@pytest.mark.parametrize("kind", list(IMAGES))
def test_a_bad_image_to_measure(cell: Path, kind: str) -> None:
    make, says = IMAGES[kind]
    name = "bad.png"
    data = make()
    if data is None:
        (cell / name).mkdir()
    else:
        (cell / name).write_bytes(data)
    refused(cli(cell, *_tactile(name)), place=name, contains=says)


@pytest.mark.parametrize("kind", [*TINY, "truncated PNG", "20000x20000 header", "above the pixel cap",
                                  "0-byte"])
def test_a_bad_reference_image(cell: Path, kind: str) -> None:
    """A reference is decoded at once, so a tiny one is refused for its size, before any image."""
    make, says = IMAGES[kind]
    (cell / "badref.png").write_bytes(make() or b"")
    if kind in TINY:
        height, width = TINY[kind]
        says = f"the reference image is {width}x{height} px; it needs at least 8 px on each side"
    elif kind in ("above the pixel cap", "20000x20000 header"):
        width, height = (6000, 5000) if kind == "above the pixel cap" else (20000, 20000)
        says = f"the reference image is {width}x{height} px, above the cap of 25000000 px (inputs.image_"
    refused(cli(cell, "tactile", "--reference", "badref.png", "--", PRESSES[0]), place="badref.png",
            contains=says.replace("the image", "the reference image"))


def test_a_missing_image(cell: Path) -> None:
    refused(cli(cell, *_tactile("absent.png")), place="absent.png", contains="No such file or directory")


def test_dev_full_as_an_image(cell: Path) -> None:
    refused(cli(cell, *_tactile("/dev/full")), place="/dev/full", contains="not an image file")


def test_an_empty_reference_folder(cell: Path) -> None:
    (cell / "refs").mkdir()
    refused(cli(cell, "tactile", "--reference", "refs", "--", PRESSES[0]), place="refs",
            contains="no images in this folder")


def test_no_image_to_measure(cell: Path) -> None:
    refused(cli(cell, "tactile", "--reference", "ref.png"), place="IMG", contains="no images to measure")


def test_a_bad_image_is_found_before_any_result(cell: Path) -> None:
    """Every header is read first: nothing is printed for the good images before the bad one."""
    (cell / "bad.png").write_bytes(png_header(20000, 20000))
    outcome = cli(cell, "tactile", "--reference", "ref.png", "--", PRESSES[0], PRESSES[1], "bad.png")
    refused(outcome, place="bad.png", contains="size 20000x20000 differs from the reference's")
    assert "contact" not in outcome.out


def test_a_ball_press_image_of_calibrate_tactile(cell: Path) -> None:
    (cell / "balls").mkdir()
    (cell / "balls" / "ball_x.png").write_bytes(png(np.zeros((1, 40, 3), np.uint8)))
    outcome = cli(cell, "calibrate-tactile", "--reference", "ref.png", "--balls", "balls", "--diameter-mm",
                  "6.31", "--out", "cal.npz")
    refused(outcome, place="balls/ball_x.png", contains="size 40x1 differs from the reference's 320x240")
    assert not (cell / "cal.npz").exists()


def test_a_file_name_with_a_newline_is_named_on_one_line(cell: Path) -> None:
    (cell / "balls").mkdir()
    (cell / "balls" / "ball\n7.png").write_bytes(b"not an image")
    outcome = cli(cell, "calibrate-tactile", "--reference", "ref.png", "--balls", "balls", "--diameter-mm",
                  "6.31", "--out", "cal.npz")
    refused(outcome, place="balls/ball\\n7.png", contains="not an image file that can be read")


def test_no_ball_press_matches_the_pattern(cell: Path) -> None:
    (cell / "balls").mkdir()
    outcome = cli(cell, "calibrate-tactile", "--reference", "ref.png", "--balls", *PRESSES[:1], "balls",
                  "--pattern", "zzz*", "--diameter-mm", "6.31", "--out", "cal.npz")
    refused(outcome, place="balls", contains="no images in this folder")


def test_from_sim_with_images_is_refused(cell: Path) -> None:
    outcome = cli(cell, "calibrate-tactile", "--from-sim", "--balls", "x", "--diameter-mm", "6.31", "--out",
                  "cal.npz")
    refused(outcome, place="--from-sim", contains="give no --reference or --balls")


def test_a_frame_of_a_data_folder_too_small(cell: Path) -> None:
    data = data_folder(cell / "data", {"nut": [PRESSES[0]]})
    (data / "nut" / "tiny.png").write_bytes(png(np.zeros((2, 2, 3), np.uint8)))
    outcome = cli(cell, "evaluate-classifier", "--data", "data", "--model", str(DEFAULT_MODEL), "--out", "ev")
    refused(outcome, place="data/nut/tiny.png", contains="needs at least 8 px")


# -- calibrations (read by the configuration check, before a command does anything) ---------------
CALIBRATIONS: dict[str, tuple[Callable[[], bytes], str]] = {
    "gain_coef NaN": (lambda: calibration(gain_coef=np.full(4, np.nan)),
                      "gain_coef: holds values that are not finite"),
    "gain_coef inf": (lambda: calibration(gain_coef=np.array([np.inf, 0, 0, 0])), "gain_coef: holds values"),
    "gain_coef huge": (lambda: calibration(gain_coef=np.array([1e9, 0.0, 0.0, 0.0])),
                       "slope gain's coefficients"),
    "gain_range zero": (lambda: calibration(gain_range=np.array([0.0, 0.0])), "expected 0 < low <= high"),
    "gain_range tiny": (lambda: calibration(gain_range=np.array([1e-9, 1e-9])),
                        "the slope gain ranges 1e-09..1e-09"),
    "gain_range huge": (lambda: calibration(gain_range=np.array([1e9, 1e9])),
                        "the slope gain ranges 1e+09..1e+09"),
    "gain_range NaN": (lambda: calibration(gain_range=np.array([np.nan, 1.0])), "gain_range: holds values"),
    "gain_range reversed": (lambda: calibration(gain_range=np.array([2.0, 1.0])), "expected 0 < low <= high"),
    "gain_range shape": (lambda: calibration(gain_range=np.ones(3)),
                         "gain_range: expected shape (2,), got (3,)"),
    "gain_coef shape": (lambda: calibration(gain_coef=np.zeros(2)),
                        "gain_coef: expected shape (4,), got (2,)"),
    "all-zero table": (lambda: calibration(table=np.zeros((48, 48, 48, 2), np.float16)),
                       "maps every colour change to the same slope (0, 0)"),
    "one-slope table": (lambda: calibration(table=np.full((48, 48, 48, 2), 0.3, np.float16)),
                        "maps every colour change to the same slope (0.3, 0.3)"),
    "huge slopes": (lambda: calibration(table=np.full((48, 48, 48, 2), 1e4, np.float32)),
                    "the table holds slopes up to 1e+04"),
    "NaN table": (lambda: calibration(table=np.full((48, 48, 48, 2), np.nan, np.float16)),
                  "table: holds values"),
    "table shape": (lambda: calibration(table=np.zeros((3, 3))),
                    "expected shape (48, 48, 48, 2), got (3, 3)"),
    "table of ints": (lambda: calibration(table=np.ones((48, 48, 48, 2), np.int16)),
                      "table: expected float16, float32 or float64 slopes, got int16 values"),
    "table of bools": (lambda: calibration(table=np.ones((48, 48, 48, 2), bool)),
                       "table: expected float16, float32 or float64 slopes, got bool"),
    "table of complex": (lambda: calibration(table=np.ones((48, 48, 48, 2), np.complex64)),
                         "table: expected float16, float32 or float64 slopes, got complex64"),
    "table of strings": (lambda: calibration(table=np.array(["a", "b"])), "slopes, got <U1"),
    "pickled object array": (lambda: calibration(table=np.array([{"a": 1}], dtype=object)),
                             "Object arrays cannot be loaded"),
    "zip bomb member": (zip_bomb, "array 'table' is 3052 MiB uncompressed, above the cap of 256 MiB"),
    "truncated": (lambda: calibration()[:5000], "not the .npz archive calibrate-tactile writes"),
    "not a zip": (lambda: b"not a calibration at all", "not the .npz archive calibrate-tactile writes"),
    "one .npy": (lambda: b"\x93NUMPY" + b"\x00" * 100, "not the .npz archive"),
    "missing table": (lambda: calibration(table=None), "missing table"),
    "mm_per_px NaN": (lambda: calibration(mm_per_px=np.array(np.nan)),
                      "mm_per_px: holds values that are not finite"),
    "mm_per_px array": (lambda: calibration(mm_per_px=np.ones(3)), "mm_per_px: expected one number"),
    "bin_grey zero": (lambda: calibration(bin_grey=np.array(0.0)), "bin_grey: expected a value > 0, got 0.0"),
    "one bin": (lambda: calibration(range_grey=np.array(2.0), table=np.zeros((1, 1, 1, 2), np.float16)),
                "give 1 bins per colour; expected 2 to 256"),
    "version bool": (lambda: calibration(version=np.array(True)), "version: expected integers, got bool"),
    "version float": (lambda: calibration(version=np.array(2.5)), "version: expected integers, got float64"),
    "version 7": (lambda: calibration(version=np.array(7)), "tactile calibration version 7"),
    "ball diameter NaN": (lambda: calibration(ball_diameter_mm=np.array(np.nan)),
                          "ball_diameter_mm: holds values"),
    "ball diameter -1": (lambda: calibration(ball_diameter_mm=np.array(-1.0)),
                         "ball_diameter_mm: expected a value > 0"),
}


def _depth(cal: str) -> list[str]:
    return ["tactile", "--set", "tactile.contact.method=depth", "--set", f"tactile.contact.calibration={cal}",
            "--reference", "ref.png", "--", PRESSES[0]]


@pytest.mark.parametrize("kind", list(CALIBRATIONS))
def test_a_bad_calibration_is_refused_when_loaded(cell: Path, kind: str) -> None:
    make, says = CALIBRATIONS[kind]
    (cell / "cal.npz").write_bytes(make())
    match = refused(cli(cell, *_depth("cal.npz")), place="--set tactile.contact.calibration=cal.npz",
                    contains=says)
    assert "tactile.contact.calibration: cal.npz: " in match["message"]


@pytest.mark.parametrize("kind", ["a folder", "missing", "/dev/full"])
def test_a_calibration_that_is_no_file(cell: Path, kind: str) -> None:
    name = {"a folder": "cal.npz", "missing": "absent.npz", "/dev/full": "/dev/full"}[kind]
    if kind == "a folder":
        (cell / name).mkdir()
    says = {"a folder": "(it is a folder)", "missing": "no such calibration file",
            "/dev/full": "(it is not a regular file)"}
    refused(cli(cell, *_depth(name)), place=f"--set tactile.contact.calibration={name}", contains=says[kind])


def test_the_shipped_calibration_still_loads(cell: Path) -> None:
    outcome = cli(cell, *_depth("sim"))
    assert outcome.code == 0, outcome.describe()
    assert f"{PRESSES[0]}: " in outcome.out


# -- model files (read before the data) ---------------------------------------------------------
MODELS: dict[str, tuple[Callable[[], bytes], str]] = {
    "format_version true": (lambda: model(format_version=True),
                            "format_version: expected an integer, got a boolean (true)"),
    "format_version string": (lambda: model(format_version="1"),
                              "format_version: expected an integer, got a string"),
    "format_version 9": (lambda: model(format_version=9), "format_version 9 is not supported"),
    "feature_version true": (lambda: model(feature_version=True),
                             "feature_version: expected an integer, got a boolean"),
    "feature_names short": (lambda: model(feature_names=["area_frac"]), "retrain it with train-classifier"),
    "format other": (lambda: model(format="other"), "not a bt-gripper tactile classifier"),
    "kind sparse": (lambda: model(kind="sparse"), "kind: expected 'dense', got a string ('sparse')"),
    "class_names string": (lambda: model(class_names="almond"),
                           "class_names: expected a list of 2 to 1000 names"),
    "class_names one": (lambda: model(class_names=["almond"]),
                        "class_names: expected a list of 2 to 1000 names"),
    "class_names twice": (lambda: model(class_names=["nut"] * 10), "class_names: expected distinct names"),
    "class_names 1001": (lambda: model(class_names=[f"c{i}" for i in range(1001)]), "got a list of 1001"),
    "class name a number": (lambda: model(**{"class_names.3": 7}),
                            "class_names[3]: expected a name of 1 to 255"),
    "class name too long": (lambda: model(**{"class_names.0": "x" * 300}), "class_names[0]: expected a name"),
    "weights string": (lambda: model(**{"layers.0.weights": weights_with(3, 2, "0.5")}),
                       "layers[0].weights[3][2]: expected a finite number, got a string ('0.5')"),
    "weights bool": (lambda: model(**{"layers.0.weights": weights_with(5, 0, False)}),
                     "layers[0].weights[5][0]: expected a finite number, got a boolean (false)"),
    "weights NaN": (lambda: model(**{"layers.0.weights": weights_with(0, 1, float("nan"))}),
                    "layers[0].weights[0][1]: expected a finite number, got the number nan"),
    "weights 1e400": (lambda: model(**{"layers.0.weights": weights_with(0, 0, 10**400)}),
                      "layers[0].weights[0][0]: expected a finite number"),
    "weights row short": (lambda: model(**{"layers.0.weights.4": [0.0] * 9}),
                          "layers[0].weights[4]: expected 10 numbers (as in row 0), got a list of 9"),
    "weights rows": (lambda: model(**{"layers.0.weights": [[0.0] * 10] * 3}),
                     "layers[0].weights: expected 60 rows (one per input), got a list of 3"),
    "weights outputs": (lambda: model(**{"layers.0.weights": [[0.0] * 9] * 60}),
                        "the last layer has 9 outputs for 10 class_names"),
    "bias length": (lambda: model(**{"layers.0.bias": [0.0] * 3}),
                    "layers[0].bias: expected 10 numbers (one per output), got a list of 3"),
    "bias object": (lambda: model(**{"layers.0.bias": {"a": 1}}), "layers[0].bias: expected 10 numbers"),
    "activation tanh": (lambda: model(**{"layers.0.activation": "tanh"}),
                        "layers[0].activation: expected 'softmax'"),
    "layer unknown key": (lambda: model(**{"layers.0.dropout": 0.5}), "layers[0].dropout: unknown key"),
    "layer missing bias": (lambda: model(layers=[{"weights": SHIPPED_MODEL["layers"][0]["weights"],
                                                  "activation": "softmax"}]), "layers[0].bias: missing"),
    "no layers": (lambda: model(layers=[]), "layers: expected a list of 1 to 16 layers, got a list of 0"),
    "layers object": (lambda: model(layers={"0": 1}),
                      "layers: expected a list of 1 to 16 layers, got an object"),
    "mean short": (lambda: model(**{"normalisation.mean": [0.0]}),
                   "normalisation.mean: expected 60 numbers (one per feature), got a list of 1"),
    "scale zero": (lambda: model(**{"normalisation.scale": [0.0] * 60}),
                   "normalisation.scale[0]: expected a number > 0, got the number 0.0"),
    "normalisation extra": (lambda: model(**{"normalisation.shift": [0.0]}),
                            "normalisation.shift: unknown key"),
    "features NaN": (lambda: model(**{"features.threshold_grey": float("nan")}),
                     "features.threshold_grey: expected"),
    "features unknown": (lambda: model(**{"features.speed": 1}), "features.speed: unknown feature parameter"),
    "features fraction": (lambda: model(**{"features.min_contact_px": 1.5}),
                          "expected a whole number of pixels"),
    "training a list": (lambda: model(training=[1, 2]), "training: expected a JSON object, got a list of 2"),
    "unknown key": (lambda: model(extra=1), "extra: unknown key (known: format, format_version"),
    "deep nesting": (lambda: model(training={"x": json.loads("[" * 500 + "]" * 500)}),
                     "nests deeper than 100 levels"),
    "not JSON": (lambda: b'{"format": "bt-gripper-tactile-classifier",\n  oops}', "not valid JSON"),
    "not UTF-8": (lambda: b'{"format": "\xff\xfe"}', "not UTF-8 text (byte 0xff)"),
    "a list": (lambda: b"[1, 2, 3]", "the file: expected a JSON object, got a list of 3"),
    "empty": (lambda: b"", "not valid JSON"),
}


def _evaluate(model_name: str, *extra: str) -> list[str]:
    return ["evaluate-classifier", "--data", "data", "--model", model_name, "--out", "ev", *extra]


@pytest.mark.parametrize("kind", list(MODELS))
def test_a_bad_model_file_is_refused_with_its_field(cell: Path, kind: str) -> None:
    make, says = MODELS[kind]
    (cell / "bad.json").write_bytes(make())
    refused(cli(cell, *_evaluate("bad.json")), place="bad.json", contains=says)
    assert not (cell / "ev").exists()  # refused before the output folder is made


def test_a_syntax_error_in_a_model_file_is_located(cell: Path) -> None:
    (cell / "bad.json").write_bytes(MODELS["not JSON"][0]())
    match = refused(cli(cell, *_evaluate("bad.json")), place="bad.json")
    assert (match["line"], match["col"]) == ("2", "3")


def test_a_huge_model_file_is_refused_before_it_is_read(cell: Path) -> None:
    with (cell / "big.json").open("wb") as fh:
        fh.write(model())
        fh.truncate(70 << 20)  # sparse: 70 MiB on paper, nothing on disk
    refused(cli(cell, *_evaluate("big.json")), place="big.json", contains="above the cap of 64 MiB")


@pytest.mark.parametrize(("name", "says"), [
    ("absent.json", "model file not found"),
    ("model.pkl", "unknown model type"),
    ("net.onnx", "the sidecar of net.onnx is missing"),
])
def test_a_model_that_is_not_there_or_of_no_known_kind(cell: Path, name: str, says: str) -> None:
    if name != "absent.json":
        (cell / name).write_bytes(b"\x80\x04")
    place = "net.onnx.json" if name == "net.onnx" else name
    refused(cli(cell, *_evaluate(name)), place=place, contains=says)


@pytest.mark.parametrize(("sidecar", "says"), [
    ({"class_names": ["a", "b"], "input": {"width": True}},
     "input.width: expected an integer, got a boolean"),
    ({"class_names": ["a", "b"], "input": {"std": [1, 0, 1]}}, "input.std[1]: expected a number > 0"),
    ({"class_names": ["a", "b"], "input": {"height": 10**6}},
     "input.height: expected an integer in [1, 4096]"),
    ({"class_names": ["a", "b"], "labels": []}, "labels: unknown key"),
    ({"class_names": [1, 2]}, "class_names[0]: expected a name"),
])
def test_a_bad_onnx_sidecar(cell: Path, sidecar: dict[str, object], says: str) -> None:
    (cell / "net.onnx").write_bytes(b"\x08\x07")
    (cell / "net.onnx.json").write_text(json.dumps(sidecar))
    refused(cli(cell, *_evaluate("net.onnx")), place="net.onnx.json", contains=says)


# -- numeric and choice options -----------------------------------------------------------------
TRAIN = ["train-classifier", "--data", "data", "--out", "m.json"]
EVALUATE = ["evaluate-classifier", "--data", "data", "--model", "m.json"]
RENDER = ["render-dataset", "--out", "frames", "--n", "0"]
CALIBRATE = ["calibrate-tactile", "--from-sim", "--out", "cal.npz"]
OPTIONS: list[tuple[list[str], str, str, str]] = [
    # (command, option, value, what the error says)
    *[(TRAIN, "--c", v, w) for v, w in (("nan", "finite"), ("inf", "finite"), ("-1", "> 0"), ("0", "> 0"),
                                        ("1e9", "<= 1e+06"), ("x", "expected a number"))],
    *[(TRAIN, "--alpha", v, w) for v, w in (("nan", "finite"), ("inf", "finite"), ("-1", ">= 0"),
                                            ("1e9", "<= 1000"))],
    *[(TRAIN, "--hidden", v, w) for v, w in (("100000000", "<= 512"), ("0", ">= 1"), ("-1", ">= 1"),
                                             ("nan", "expected an integer"), ("1.5", "expected an integer"))],
    *[(TRAIN, "--threshold-grey", v, w) for v, w in (("nan", "finite"), ("inf", "finite"), ("-1", "> 0"),
                                                     ("1e9", "<= 765"))],
    *[(EVALUATE, "--min-accuracy", v, w) for v, w in (("nan", "finite"), ("inf", "finite"), ("-1", ">= 0"),
                                                      ("1.5", "<= 1"))],
    *[(RENDER, "--frames-per-grasp", v, w) for v, w in (("nan", "expected an integer"), ("0", ">= 1"),
                                             ("1e9", "integer"), ("1000000000", "<= 100"))],
    *[(RENDER, "--grain-share", v, w) for v, w in (("nan", "finite"), ("inf", "finite"), ("-1", ">= 0"),
                                                   ("2", "<= 1"))],
    *[(["render-dataset", "--out", "frames"], "--n", v, w)
      for v, w in (("nan", "expected an integer"), ("-1", ">= 0"), ("100000000", "<= 1000"))],
    *[(RENDER, "--seed", v, w) for v, w in (("nan", "expected an integer"), ("-1", ">= 0"),
                                                  ("1" + "0" * 30, "<= 9.22337e+18"))],
    *[(RENDER, "--jobs", v, w) for v, w in (("nan", "expected an integer"), ("0", ">= 1"), ("-1", ">= 1"),
                                            ("100000", "<= 64"))],
    (RENDER, "--area", "guess", "invalid choice: 'guess'"),
    (["train-classifier", "--from-sim", "--out", "m.json"], "--area", "bigger", "invalid choice"),
    *[([*CALIBRATE, "--n", "40"], "--diameter-mm", v, w)
      for v, w in (("nan", "finite"), ("inf", "finite"), ("-1", "> 0"), ("0", "> 0"), ("1e9", "<= 100"))],
    *[([*CALIBRATE, "--diameter-mm", "6.31"], "--shrink-px", v, w)
      for v, w in (("nan", "finite"), ("inf", "finite"), ("-1", ">= 0"), ("1e9", "<= 50"))],
    *[([*CALIBRATE, "--diameter-mm", "6.31"], "--n", v, w)
      for v, w in (("nan", "expected an integer"), ("-1", ">= 3"), ("2", ">= 3"), ("1.5", "integer"))],
]


@pytest.mark.parametrize(("command", "option", "value", "says"), OPTIONS,
                         ids=[f"{c[0]} {o} {v}" for c, o, v, _ in OPTIONS])
def test_a_bad_option_value(tmp_path: Path, command: list[str], option: str, value: str, says: str) -> None:
    match = refused(cli(tmp_path, *command, option, value), place=f"main.py {command[0]}")
    assert f"argument {option}" in match["message"] and says in match["message"], match["message"]


@pytest.mark.parametrize(("argv", "place", "says"), [
    ([*CALIBRATE, "--diameter-mm", "6.31", "--n", "100000000"], "--n",
     "presses to render: 100000000 is above the cap of 10000 (inputs.presses"),
    ([*RENDER, "--seeds", "0:100000", "--frames-per-grasp", "100"], "--seeds",
     "simulated frames: 100000000 is above the cap of 10000 (inputs.presses"),
    (["render-dataset", "--out", "frames", "--seeds", "0:1", "--n", "1000"], "--n",
     "simulated frames: 10010 is above the cap of 10000"),
    ([*RENDER, "--seeds", "0:100000000000"], "--seeds", "expected 0 <= START < STOP <= 4294967296"),
    ([*RENDER, "--seeds", "0:1e9"], "--seeds", "expected START:STOP with integers"),
    ([*RENDER, "--seeds", "none"], "--seeds", "no simulated frames asked for"),
    ([*RENDER, "--area-range", "nan"], "--area-range", "'nan': expected LO:HI"),
    ([*RENDER, "--area-range", "0:inf"], "--area-range", "'0:inf': expected LO:HI"),
    ([*RENDER, "--area-range", "1:1e9"], "--area-range", "with 0 < LO <= HI <= 10"),
    ([*RENDER, "--object", "almond,pebble"], "--object", "unknown object 'pebble'; known: "),
    ([*TRAIN, "--hidden", "8", "8", "8", "8", "8"], "--hidden", "5 layers; at most 4"),
    (["render-dataset", "--out", "frames", "--n", "1", "--seeds", "none", "--tree", "absent.yaml"],
     "--tree absent.yaml", ""),
])
def test_a_count_or_range_checked_after_the_config(tmp_path: Path, argv: list[str], place: str,
                                                   says: str) -> None:
    refused(cli(tmp_path, *argv), place=place, contains=says)
    assert not (tmp_path / "frames").exists()


# -- outputs ------------------------------------------------------------------------------------
def _train_data(cell: Path) -> None:
    data_folder(cell / "data", {"ball": PRESSES[:2], "other": PRESSES[2:]})


OUTPUTS: list[tuple[str, Callable[[Path], list[str]], str, str]] = [
    ("tactile --save-mask below a file",
     lambda c: ["tactile", "--reference", "ref.png", "--save-mask", "notes.txt/masks", "--", PRESSES[0]],
     "notes.txt/masks", "cannot create the mask folder: Not a directory"),
    ("tactile --save-mask on a file",
     lambda c: ["tactile", "--reference", "ref.png", "--save-mask", "notes.txt", "--", PRESSES[0]],
     "notes.txt", "a file is in the way"),
    ("tactile --save-mask /dev/full",
     lambda c: ["tactile", "--reference", "ref.png", "--save-mask", "/dev/full", "--", PRESSES[0]],
     "/dev/full", "a file is in the way"),
    ("calibrate --out below a file",
     lambda c: ["calibrate-tactile", "--reference", "ref.png", "--balls", *PRESSES, "--diameter-mm", "6.31",
                "--out", "notes.txt/cal.npz"], "notes.txt/cal.npz", "'notes.txt' is not a folder"),
    ("calibrate --out a folder",
     lambda c: [(c / "cal.npz").mkdir(), "calibrate-tactile", "--reference", "ref.png", "--balls", *PRESSES,
                "--diameter-mm", "6.31", "--out", "cal.npz"][1:], "cal.npz", "it is a folder"),
    ("calibrate --out missing parent",
     lambda c: ["calibrate-tactile", "--reference", "ref.png", "--balls", *PRESSES, "--diameter-mm", "6.31",
                "--out", "nowhere/cal.npz"], "nowhere/cal.npz", "the folder 'nowhere' does not exist"),
    ("calibrate --out /dev/full",
     lambda c: ["calibrate-tactile", "--reference", "ref.png", "--balls", *PRESSES, "--diameter-mm", "6.31",
                "--out", "/dev/full"], "/dev/full", "cannot write the calibration: No space left on device"),
    ("train --out below a file",
     lambda c: ["train-classifier", "--data", "data", "--out", "notes.txt/m.json"], "notes.txt/m.json",
     "'notes.txt' is not a folder"),
    ("train --out a folder",
     lambda c: [(c / "m.json").mkdir(), "train-classifier", "--data", "data", "--out", "m.json"][1:],
     "m.json", "it is a folder"),
    ("train --out missing parent",
     lambda c: ["train-classifier", "--data", "data", "--out", "nowhere/m.json"], "nowhere/m.json",
     "does not exist"),
    ("train --out not json", lambda c: ["train-classifier", "--data", "data", "--out", "m.npz"], "m.npz",
     "must end in .json"),
    ("train --out /dev/full", lambda c: ["train-classifier", "--data", "data", "--out", "/dev/full"],
     "/dev/full", "must end in .json"),
    ("evaluate --out below a file",
     lambda c: ["evaluate-classifier", "--data", "data", "--model", str(DEFAULT_MODEL), "--out",
                "notes.txt/ev"], "notes.txt/ev", "cannot create the output folder: Not a directory"),
    ("evaluate --out a file",
     lambda c: ["evaluate-classifier", "--data", "data", "--model", str(DEFAULT_MODEL), "--out", "notes.txt"],
     "notes.txt", "a file is in the way"),
    ("evaluate --out /dev/full",
     lambda c: ["evaluate-classifier", "--data", "data", "--model", str(DEFAULT_MODEL), "--out", "/dev/full"],
     "/dev/full", "a file is in the way"),
    ("evaluate records.dir below a file",
     lambda c: ["evaluate-classifier", "--data", "data", "--model", str(DEFAULT_MODEL), "--set",
                "records.dir=notes.txt/runs"], "notes.txt/runs",
     "cannot create the run folder: Not a directory"),
    ("render --out below a file", lambda c: [*RENDER, "--seeds", "0:1", "--out", "notes.txt/frames"],
     "notes.txt/frames", "cannot create the data folder: Not a directory"),
    ("render --out a file", lambda c: [*RENDER, "--seeds", "0:1", "--out", "notes.txt"], "notes.txt",
     "a file is in the way"),
    ("render --out /dev/full", lambda c: [*RENDER, "--seeds", "0:1", "--out", "/dev/full"], "/dev/full",
     "a file is in the way"),
]


@pytest.mark.parametrize(("argv", "place", "says"), [o[1:] for o in OUTPUTS], ids=[o[0] for o in OUTPUTS])
def test_an_output_that_cannot_be_written(cell: Path, argv: Setup, place: str, says: str) -> None:
    """Refused before the work (the fit, the training, the evaluation, the rendering) and
    before anything is printed as done; nothing is left half written."""
    _train_data(cell)
    outcome = cli(cell, *argv(cell))
    refused(outcome, place=place, contains=says)
    assert "accuracy" not in outcome.out and "wrote" not in outcome.out


# -- data folders: symbolic links, labels ----------------------------------------------------------
LINKS: dict[str, tuple[str, str, str]] = {
    # name: (link, its target, the place refused)
    "a loop back up": ("data/nut/loop", "..", "data/nut/loop"),
    "into another label": ("data/ball/nuts", "../nut", "data/ball/nuts"),
    "a label that is another": ("data/nut2", "nut", "data/nut2"),
}


@pytest.mark.parametrize("command", ["evaluate-classifier", "train-classifier"])
@pytest.mark.parametrize("kind", list(LINKS))
def test_a_symbolic_link_back_into_the_data_folder(cell: Path, kind: str, command: str) -> None:
    data_folder(cell / "data", {"ball": PRESSES[:2], "nut": PRESSES[2:]})
    link, target, place = LINKS[kind]
    (cell / link).symlink_to(target, target_is_directory=True)
    argv = ([command, "--data", "data", "--model", str(DEFAULT_MODEL), "--out", "ev"]
            if command == "evaluate-classifier" else [command, "--data", "data", "--out", "m.json"])
    refused(cli(cell, *argv), place=place, contains="a symbolic link leads back into a folder already read")
    assert not (cell / "m.json").exists()


LABEL = f"nu{ESC}[31mt"  # a folder name that would turn a terminal red


def test_labels_are_printed_escaped_by_train_classifier(cell: Path) -> None:
    data_folder(cell / "data", {"ball": PRESSES[:2], LABEL: PRESSES[2:]})
    outcome = cli(cell, "train-classifier", "--data", "data", "--out", "m.json")
    assert outcome.code == 0, outcome.describe()
    assert ESC not in outcome.out + outcome.err
    assert "nu\\x1b[31mt: 2" in outcome.out


def test_labels_are_printed_escaped_by_evaluate_classifier(cell: Path) -> None:
    data_folder(cell / "data", {"almond": PRESSES[:2], LABEL: PRESSES[2:]})
    outcome = cli(cell, "evaluate-classifier", "--data", "data", "--model", str(DEFAULT_MODEL), "--out", "ev")
    assert outcome.code == 0, outcome.describe()
    assert ESC not in outcome.out + outcome.err
    assert "labels the model does not know (always wrong): nu\\x1b[31mt" in outcome.out
    assert "\nnu\\x1b[31mt  " in outcome.out  # its row of the table
    assert (cell / "ev" / "confusion.png").is_file()


def test_an_unknown_object_is_named_escaped(tmp_path: Path) -> None:
    match = refused(cli(tmp_path, *RENDER, "--object", f"nut{ESC}[2J"), place="--object")
    assert "unknown object 'nut\\x1b[2J'" in match["message"]


def test_a_frame_name_with_a_newline_is_one_error_line(cell: Path) -> None:
    (cell / "data" / "nut").mkdir(parents=True)
    (cell / "data" / "nut" / "a\nb.png").write_bytes((REAL / PRESSES[0]).read_bytes())
    outcome = cli(cell, "evaluate-classifier", "--data", "data", "--model", str(DEFAULT_MODEL), "--out", "ev")
    refused(outcome, place="data/nut/a\\nb.png", contains="no reference image")


def test_an_image_name_with_control_characters_is_printed_escaped(cell: Path) -> None:
    name = f"press{ESC}[31m.png"
    (cell / name).write_bytes((REAL / PRESSES[0]).read_bytes())
    outcome = cli(cell, *_tactile(name))
    assert outcome.code == 0, outcome.describe()
    assert ESC not in outcome.out and "press\\x1b[31m.png: contact" in outcome.out


# -- recorded sessions replayed by the GelSight driver --------------------------------------------
def test_a_recorded_session_skips_frames_that_cannot_be_read(tmp_path: Path,
                                                               caplog: pytest.LogCaptureFixture) -> None:
    """A replayed folder is read like a camera that drops bad frames: a tiny, a cut-short or a
    header-bomb image is skipped with a warning naming it, never decoded whole."""
    from drivers.gelsight_camera.source import ImageFolderCapture

    (tmp_path / "0_tiny.png").write_bytes(png(np.zeros((2, 2, 3), np.uint8)))
    (tmp_path / "1_bomb.png").write_bytes(png_header(20000, 20000))
    (tmp_path / "2_good.png").write_bytes((REAL / PRESSES[0]).read_bytes())
    capture = ImageFolderCapture(str(tmp_path))
    ok, image = capture.read()
    assert ok and image is not None and image.shape == (240, 320, 3)
    warned = [r.getMessage() for r in caplog.records]
    assert any("0_tiny.png: error: the recorded frame is 2x2 px" in w for w in warned), warned
    assert any("1_bomb.png: error: the recorded frame is 20000x20000 px, above the cap" in w
               for w in warned), warned
    assert capture.read() == (False, None)
