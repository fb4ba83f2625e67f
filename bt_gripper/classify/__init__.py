"""Tactile object classification: features of the difference image and of the contact, models,
data folders, evaluation.

- :mod:`.pixels`: pixel features of the difference image and the session augmentations;
- :mod:`.pixel_model`: the pixel model (the default kind that ``train-classifier`` makes): its
  no-contact gate, one linear layer, its file, and its fit;
- :mod:`.features`: contact mask and contact-feature vector of a frame against its reference;
- :mod:`.common`: what every model kind shares (Prediction, ModelError, the JSON field reader);
- :mod:`.model`: the JSON contact-feature model (numpy inference) and
  :func:`~.model.load_model`, which loads every kind (pixel, contact-feature, and ONNX models:
  :mod:`.onnx_model`, OpenCV dnn);
- :mod:`.dataset`: folders of labelled frames (one sub-folder per label);
- :mod:`.baseline`: the plain pixel baseline ``evaluate-classifier`` compares with;
- :mod:`.train`: the training rows, and fitting with scikit-learn (needed for training only);
- :mod:`.report`: confusion matrix, per-class table, PNG.

Pure: numpy, OpenCV and (for training) scikit-learn; files are touched only by the explicit
load/save/read/write functions. Nothing heavy is imported by this package module itself, so
that skills can name it without slowing down ``validate``.
"""

from __future__ import annotations

from pathlib import Path

DEFAULT_MODEL = Path(__file__).resolve().parent / "models" / "default.json"
"""The contact-feature model for the ten objects of the paper's Table I (the ``classify``
skill's default before the pixel model), trained on frames of the simulated cell: grasps
squeezed to the contact area the perception measures, and the frames ``classify`` reads at the
end of singulation trials. Regenerated with ``python main.py train-classifier --from-sim --arch features --out
bt_gripper/classify/models/default.json``."""
PIXEL_MODEL = Path(__file__).resolve().parent / "models" / "pixels.json"
"""The ``classify`` skill's default model: the same objects and frames learned by the pixel
model (the pipeline ``train-classifier`` uses by default; a few ms a frame where the
contact-feature model takes ten times as long); regenerated, byte for byte, with ``python
main.py train-classifier --from-sim --out bt_gripper/classify/models/pixels.json``. A tree
names the contact-feature model with ``model: bt_gripper/classify/models/default.json``."""
