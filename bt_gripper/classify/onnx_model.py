"""ONNX image classifiers (e.g. a MobileNetV2 as in the paper) run through OpenCV's dnn module.

A model is two files side by side: ``NAME.onnx`` and the sidecar ``NAME.onnx.json`` that says
what the network expects and what its outputs mean::

    {
      "class_names": ["almond", "golf_ball", ...],     # required: output order
      "input": {                                      # optional, defaults shown
        "width": 224, "height": 224,                  # the frame is resized to this (INTER_AREA)
        "channels": "rgb",                            # "rgb", "bgr" or "gray" (the frame is BGR)
        "source": "frame",                            # "frame": the raw tactile frame;
                                                      # "difference": 128 + (frame - reference),
                                                      #   clipped to 0..255 (per channel)
        "scale": 0.00392156862745098,                 # pixel * scale (1/255: values in 0..1) ...
        "mean": [0.485, 0.456, 0.406],                # ... - mean, per channel in "channels" order
        "std": [0.229, 0.224, 0.225]                  # ... / std  (ImageNet statistics)
      },
      "output": "logits",                             # "logits" (softmax applied) or "probabilities"
      "features": {...}                               # optional contact-mask parameters
    }

The input tensor is float32 NCHW ``(1, C, height, width)``. The network must have one output
of ``len(class_names)`` values. The sidecar is read within ``inputs.file_mib`` and
``inputs.nesting``; every field is checked for its type and range, an unknown key is an error,
and errors name the sidecar and the field's JSON path. The contact check (no contact visible:
NoContactError) is the same as for feature models
(:func:`~bt_gripper.classify.features.contact_mask`), so a tree behaves the same whichever
model it loads.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from bt_gripper import inputs
from bt_gripper.errors import InputError

from .common import MAX_CLASSES, Fields, ModelError, Prediction, prediction_from, softmax
from .features import FeatureParams, as_bgr_image, contact_mask, difference, require_contact

_IMAGENET_MEAN = (0.485, 0.456, 0.406)
_IMAGENET_STD = (0.229, 0.224, 0.225)
_MAX_SIDE_PX = 4096
_SIDECAR_KEYS = ("class_names", "input", "output", "features")


@dataclass(frozen=True)
class OnnxInput:
    """How a tactile frame becomes the network's input tensor (see the module docstring)."""

    width: int = 224
    height: int = 224
    channels: str = "rgb"
    source: str = "frame"
    scale: float = 1.0 / 255.0
    mean: tuple[float, ...] = _IMAGENET_MEAN
    std: tuple[float, ...] = _IMAGENET_STD

    @classmethod
    def parse(cls, fields: Fields) -> OnnxInput:
        """The ``input`` object of a sidecar (every key optional: the defaults above)."""
        channels = fields.string("channels", "rgb", choices=("rgb", "bgr", "gray"))
        n = 1 if channels == "gray" else 3
        default_mean = [float(np.mean(_IMAGENET_MEAN))] if n == 1 else list(_IMAGENET_MEAN)
        default_std = [float(np.mean(_IMAGENET_STD))] if n == 1 else list(_IMAGENET_STD)
        source = fields.string("source", "frame", choices=("frame", "difference"))
        size = {}
        for key in ("width", "height"):
            value = fields.integer(key, 224)
            if not 1 <= value <= _MAX_SIDE_PX:
                raise fields.error(key, f"expected an integer in [1, {_MAX_SIDE_PX}], got {value!r}")
            size[key] = value
        scale = fields.number("scale", 1.0 / 255.0, positive=True)
        mean = fields.numbers("mean", n, "one per channel", default=default_mean)
        std = fields.numbers("std", n, "one per channel", positive=True, default=default_std)
        return cls(size["width"], size["height"], channels, source, scale, tuple(mean.tolist()),
                   tuple(std.tolist()))

    def tensor(self, frame: np.ndarray, reference: np.ndarray) -> np.ndarray:
        """The float32 NCHW input for one frame."""
        if self.source == "difference":
            image = np.clip(difference(frame, reference) + 128.0, 0.0, 255.0)
        else:
            image = as_bgr_image(frame, "frame")
        image = cv2.resize(image, (self.width, self.height), interpolation=cv2.INTER_AREA)
        if self.channels == "rgb":
            image = image[:, :, ::-1]
        elif self.channels == "gray":
            image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)[:, :, None]
        mean, std = np.asarray(self.mean, np.float32), np.asarray(self.std, np.float32)
        x = (image * np.float32(self.scale) - mean) / std
        return np.ascontiguousarray(x.transpose(2, 0, 1)[None], dtype=np.float32)


@dataclass
class OnnxModel:
    """An ONNX network loaded with ``cv2.dnn.readNetFromONNX`` (CPU)."""

    net: Any
    class_names: tuple[str, ...]
    input: OnnxInput
    output: str = "logits"
    feature_params: FeatureParams = field(default_factory=FeatureParams)
    source: str = "<memory>"

    @classmethod
    def load(cls, path: str | Path) -> OnnxModel:
        """Reads ``path`` (``.onnx``) and its sidecar ``path.json``; ModelError if either is wrong."""
        p = Path(path)
        sidecar = p.with_name(p.name + ".json")
        if not p.is_file():
            raise ModelError(str(p), "model file not found")
        if not sidecar.exists():
            raise ModelError(str(sidecar), f"the sidecar of {p.name} is missing (class_names and the "
                                           "input format; see bt_gripper/classify/onnx_model.py)")
        try:
            meta = Fields(inputs.load_json(sidecar, what="sidecar"), str(sidecar), "", _SIDECAR_KEYS)
        except InputError as exc:
            raise ModelError.from_input(exc) from None
        names = meta.strings("class_names", distinct=True, count=(2, MAX_CLASSES))
        known = tuple(OnnxInput.__dataclass_fields__)
        spec = OnnxInput.parse(meta.child("input", known, meta.raw("input", {})))
        output = meta.string("output", "logits", choices=("logits", "probabilities"))
        try:
            params = FeatureParams.from_dict(meta.child("features", None, meta.raw("features", {})).data)
        except ValueError as exc:
            raise ModelError(str(sidecar), str(exc)) from None
        try:
            net = cv2.dnn.readNetFromONNX(str(p))
        except cv2.error as exc:
            raise ModelError(str(p), f"OpenCV cannot load this ONNX model: {str(exc).strip()}") from None
        model = cls(net, tuple(names), spec, output, params, str(p))
        model._check_output()
        return model

    def _check_output(self) -> None:
        blank = np.zeros((self.input.height, self.input.width, 3), np.uint8)
        out = self._forward(self.input.tensor(blank, blank))
        if out.size != len(self.class_names):
            raise ModelError(self.source, f"the network gives {out.size} outputs for {len(self.class_names)} "
                                          "class_names")

    def _forward(self, tensor: np.ndarray) -> np.ndarray:
        self.net.setInput(tensor)
        return np.asarray(self.net.forward(), np.float64).ravel()

    def classify(self, frame: np.ndarray, reference: np.ndarray) -> Prediction:
        """Runs the network on one frame; NoContactError when nothing touches the gel."""
        require_contact(contact_mask(frame, reference, self.feature_params), self.feature_params)
        out = self._forward(self.input.tensor(frame, reference))
        probs = softmax(out) if self.output == "logits" else out / max(float(out.sum()), 1e-12)
        return prediction_from(probs, self.class_names)

    def describe(self) -> str:
        i = self.input
        return (
            f"ONNX network ({i.width}x{i.height} {i.channels} {i.source}), "
            f"{len(self.class_names)} classes ({self.source})"
        )
