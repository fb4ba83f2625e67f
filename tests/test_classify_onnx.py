"""ONNX models through OpenCV's dnn module: a tiny network built here with onnx.helper.

The network averages each input channel (GlobalAveragePool), then a Gemm maps the three means
to two logits. With input ``source: difference`` and ``channels: bgr`` it tells a contact that
brightened the blue channel from one that brightened the red channel, which checks the whole
preprocessing (difference, channel order, scale/mean/std, NCHW) end to end.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

onnx = pytest.importorskip("onnx")
from onnx import TensorProto, helper  # noqa: E402

from bt_gripper.classify.model import Fields, ModelError, load_model  # noqa: E402
from bt_gripper.classify.onnx_model import OnnxInput, OnnxModel  # noqa: E402

SIZE = 16


def build_onnx(path: Path, weights: np.ndarray, bias: np.ndarray, size: int = SIZE) -> Path:
    """``logits = mean_over_pixels(x) @ weights + bias`` for x of shape (1, 3, size, size)."""
    n_out = weights.shape[1]
    graph = helper.make_graph(
        [
            helper.make_node("GlobalAveragePool", ["x"], ["pooled"]),
            helper.make_node("Flatten", ["pooled"], ["flat"], axis=1),
            helper.make_node("Gemm", ["flat", "w", "b"], ["logits"]),
        ],
        "tiny_tactile",
        [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 3, size, size])],
        [helper.make_tensor_value_info("logits", TensorProto.FLOAT, [1, n_out])],
        initializer=[
            helper.make_tensor("w", TensorProto.FLOAT, list(weights.shape),
                               weights.astype(np.float32).ravel()),
            helper.make_tensor("b", TensorProto.FLOAT, [n_out], bias.astype(np.float32)),
        ],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return path


def sidecar(path: Path, **meta: Any) -> None:
    path.with_name(path.name + ".json").write_text(json.dumps(meta))


BLUE_RED = {"class_names": ["blue_press", "red_press"],
            "input": {"width": SIZE, "height": SIZE, "channels": "bgr", "source": "difference",
                      "scale": 1 / 255, "mean": [0.5, 0.5, 0.5], "std": [1, 1, 1]},
            "output": "logits"}


@pytest.fixture
def blue_red_model(tmp_path: Path) -> Path:
    # Channel means of the normalised difference are ~ (change / 255); blue minus red decides.
    w = np.array([[200.0, -200.0], [0.0, 0.0], [-200.0, 200.0]])
    path = build_onnx(tmp_path / "tiny.onnx", w, np.zeros(2))
    sidecar(path, **BLUE_RED)
    return path


def press(channel: int) -> tuple[np.ndarray, np.ndarray]:
    """A grey reference and a frame with a disc 60 grey levels brighter in one BGR channel."""
    reference = np.full((240, 320, 3), 100, np.uint8)
    frame = reference.copy()
    yy, xx = np.mgrid[0:240, 0:320]
    disc = (yy - 120) ** 2 + (xx - 160) ** 2 < 60 ** 2
    frame[disc, channel] += 60
    return frame, reference


@pytest.mark.parametrize(("channel", "label"), [(0, "blue_press"), (2, "red_press")])
def test_onnx_model_classifies_through_cv2_dnn(blue_red_model: Path, channel: int, label: str) -> None:
    model = load_model(blue_red_model)
    assert isinstance(model, OnnxModel)
    frame, reference = press(channel)
    p = model.classify(frame, reference)
    assert p.label == label
    assert p.confidence > 0.9
    assert sum(p.probabilities.values()) == pytest.approx(1.0)


def test_rgb_order_and_imagenet_normalisation() -> None:
    spec = OnnxInput.parse(Fields({"width": 4, "height": 2, "channels": "rgb"}, "sidecar", "input", None))
    frame = np.zeros((240, 320, 3), np.uint8)
    frame[:, :, 2] = 255  # red in BGR
    x = spec.tensor(frame, frame)
    assert x.shape == (1, 3, 2, 4) and x.dtype == np.float32
    assert x[0, 0] == pytest.approx((1.0 - 0.485) / 0.229)  # R first
    assert x[0, 2] == pytest.approx((0.0 - 0.406) / 0.225)


def test_probabilities_output_is_used_as_given(tmp_path: Path) -> None:
    path = build_onnx(tmp_path / "p.onnx", np.zeros((3, 2)), np.array([0.25, 0.75]))
    sidecar(path, **{**BLUE_RED, "output": "probabilities"})
    frame, reference = press(1)
    assert load_model(path).classify(frame, reference).confidence == pytest.approx(0.75)


@pytest.mark.parametrize(("meta", "match"), [
    (None, "sidecar of tiny.onnx is missing"),
    ({"class_names": ["one"]}, "class_names: expected a list of 2 to 1000 names, got a list of 1"),
    ({"class_names": ["a", "a"]}, "class_names: expected distinct names"),
    ({"class_names": ["a", "b", "c"]}, "gives 2 outputs for 3 class_names"),
    ({**BLUE_RED, "input": {"channels": "cmyk"}}, r"input.channels: expected 'rgb', 'bgr' or 'gray'"),
    ({**BLUE_RED, "input": {"width": 0}}, r"input.width: expected an integer in \[1, 4096\]"),
    ({**BLUE_RED, "input": {"mean": [0.5]}},
     r"input.mean: expected 3 numbers \(one per channel\), got a list of 1"),
    ({**BLUE_RED, "output": "scores"}, "output: expected 'logits' or 'probabilities'"),
])
def test_bad_sidecars_are_refused(tmp_path: Path, meta: dict[str, Any] | None, match: str) -> None:
    path = build_onnx(tmp_path / "tiny.onnx", np.zeros((3, 2)), np.zeros(2))
    if meta is not None:
        sidecar(path, **meta)
    with pytest.raises(ModelError, match=match):
        load_model(path)


def test_a_file_that_is_not_onnx_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "junk.onnx"
    path.write_bytes(b"not a protobuf")
    sidecar(path, **BLUE_RED)
    with pytest.raises(ModelError, match="OpenCV cannot load this ONNX model"):
        load_model(path)
