"""The ``classify`` skill: which object is held, from the tactile frame against its reference."""

from __future__ import annotations

import datetime as dt
import logging
from pathlib import Path
from typing import Any

from py_trees import common

from bt_gripper.engine.registry import register
from bt_gripper.engine.skill import Skill
from bt_gripper.engine.spec import Field, Manifest, Port

Status = common.Status
log = logging.getLogger(__name__)

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_MODEL_PARAM = "bt_gripper/classify/models/pixels.json"  # bt_gripper.classify.PIXEL_MODEL
NO_CONTACT = "no_contact"  # bt_gripper.classify.pixel_model.NO_CONTACT, without importing numpy here
UNKNOWN = "unknown"
KEPT_FRAMES = "tactile"  # the run record's sub-folder of kept frames (skills.classify.keep_frames)

# Loaded models by (resolved path, modification time): trials in one process load each once.
_MODELS: dict[tuple[str, int], Any] = {}


MODEL_ROOTS = ("bt_gripper/classify/models", "models")  # where model files may be read from
SAVE_ROOTS = ("data",)  # where frames may be saved, besides the run records' folder


def resolve_path(text: str) -> Path:
    """``text`` as a path; a relative one is taken from the repository root."""
    path = Path(text).expanduser()
    return path if path.is_absolute() else REPO_ROOT / path


def allowed_roots(settings: Any, what: str) -> list[Path]:
    """The folders ``model`` (``what="model"``) or ``save_dir`` (``what="save"``) must lie in:
    the shipped ones (MODEL_ROOTS; SAVE_ROOTS and ``records.dir``, the run records' folder)
    and those the run's settings name in ``skills.classify.model_roots`` / ``save_roots``."""
    key = f"{what}_roots"
    extra = getattr(settings.skills.classify, key)
    if not all(isinstance(r, str) and r for r in extra):
        raise ValueError(f"skills.classify.{key}: expected a list of folder paths, got {extra!r}")
    names = list(MODEL_ROOTS if what == "model" else SAVE_ROOTS) + list(extra)
    roots = [resolve_path(name) for name in names]
    if what == "save":
        records = settings.records.dir
        roots += [resolve_path(records), Path(records).expanduser().absolute()]
    return [root.resolve() for root in roots]


def confined(settings: Any, param: str, text: str, what: str) -> Path | str:
    """The resolved path of parameter ``param`` if it lies inside its allowed roots, else the
    reason it does not (naming the parameter, the path and the roots)."""
    path = resolve_path(text).resolve()
    roots = allowed_roots(settings, what)
    if any(path.is_relative_to(root) for root in roots):
        return path
    shown = ", ".join(_shown(root) for root in dict.fromkeys(roots))
    return (f"classify.{param} '{text}' is outside the allowed folders ({shown}); name another "
            f"folder in skills.classify.{what}_roots to allow it")


def _shown(path: Path) -> str:
    try:
        return str(path.relative_to(REPO_ROOT))
    except ValueError:
        return str(path)


def load_cached(path: Path) -> Any:
    """The model at ``path`` (feature ``.json`` or ``.onnx``), loaded once per file version."""
    from bt_gripper.classify.model import ModelError, load_model  # heavy: only when a tree runs

    try:
        key = (str(path.resolve()), path.stat().st_mtime_ns)
    except OSError:
        raise ModelError(f"{path}: model file not found") from None
    model = _MODELS.get(key)
    if model is None:
        model = _MODELS[key] = load_model(path)
        log.info("classify: loaded %s", model.describe())
    return model


def reference_image(value: Any) -> Any:
    """The reference as an image array: accepts an array (uint8 or float BGR) or an object
    with a ``mean_bgr`` array (a perception Reference)."""
    return getattr(value, "mean_bgr", value)


def classified_frame(skill: Skill) -> tuple[Any, Any] | None:
    """What ``classify`` compares, read through ``skill``'s ``reference`` input: the newest tactile
    frame and the reference image; None (and no frame read) when the blackboard has no reference."""
    reference = skill.read("reference")
    if reference is None:
        return None
    return skill.robot.tactile.latest(), reference_image(reference)


@register
class Classify(Skill):
    """Classifies the grasped object from the latest tactile frame against ``tactile.reference``.

    Loads ``model`` at its first start (a JSON model from ``train-classifier``, or an ONNX
    network with its ``.onnx.json`` sidecar), then classifies in one tick. Writes
    ``classification.label``, ``classification.confidence`` (the label's probability) and
    ``classification.probabilities`` (label -> probability). Two answers are not objects, so
    that a tree's fallback can act on them: ``no_contact`` when nothing touches the gel (the
    model's gate, or its ``no_contact`` class), and ``unknown`` when the most probable label's
    confidence is below ``min_confidence`` (default: ``skills.classify.min_confidence``); the
    probabilities still say what it saw. With ``save_dir`` the frame and its reference are
    saved as a data set sample (``save_dir/<save_label or the predicted label>/<stamp>.png``
    plus ``<stamp>.reference.png``); with ``skills.classify.keep_frames`` the run record keeps
    them (``tactile/<frame number>.png`` and ``.reference.png`` in the run's folder), which is
    what ``train-classifier --from-runs`` learns from.

    ``model`` must lie in the model folders (``bt_gripper/classify/models``, ``models``) and
    ``save_dir`` in ``data`` or the run records' folder (``records.dir``), or in folders the
    config names (``skills.classify.model_roots`` / ``save_roots``), as subtree files must lie
    in the trees search path; a path outside fails at start, naming the path and the folders.

    Returns SUCCESS with a label whose confidence is at least ``min_confidence``; FAILURE with
    the label ``unknown`` when the confidence is lower, with ``no_contact`` when no contact is
    visible, and without a label when there is no reference or the model cannot be loaded (the
    reason says which).
    """

    MANIFEST = Manifest(
        "classify",
        "classifies the grasped object from the tactile image",
        params={
            "model": Field(
                "string",
                "model file: .json (train-classifier) or .onnx with a .onnx.json sidecar; "
                "relative to the repository root",
                default=DEFAULT_MODEL_PARAM,
            ),
            "min_confidence": Field(
                "number", "least probability of the label for SUCCESS, else the label is 'unknown' "
                "(null: skills.classify.min_confidence)", default=None, nullable=True, minimum=0, maximum=1
            ),
            "save_dir": Field(
                "string",
                "if set, save each classified frame and its reference into this data folder "
                "(relative to the repository root)",
                default="",
            ),
            "save_label": Field(
                "string", "label folder for save_dir (default: the predicted label)", default=""
            ),
        },
        inputs={"reference": Port("tactile.reference", "no-contact frame (capture_reference)")},
        settings={
            "model_roots": Field("list", "more folders models may be read from", default=[]),
            "save_roots": Field("list", "more folders frames may be saved into", default=[]),
            "min_confidence": Field(
                "number", "least probability of the label for SUCCESS where a node does not say",
                default=0.0, minimum=0, maximum=1,
            ),
            "keep_frames": Field(
                "boolean", "keep each classified frame and its reference in the run record "
                "(tactile/), for train-classifier --from-runs", default=False,
            ),
        },
        outputs={
            "label": Port("classification.label", "the object's label, 'no_contact' or 'unknown'"),
            "confidence": Port("classification.confidence", "probability of the label, 0..1"),
            "probabilities": Port("classification.probabilities", "every label's probability"),
        },
    )

    def check_devices(self, robot: Any) -> None:
        if robot is not None and getattr(robot, "tactile", None) is None:
            raise ValueError("classify needs a tactile sensor (robot.tactile)")

    def on_start(self) -> Status | None:
        from bt_gripper.classify.features import NoContactError
        from bt_gripper.classify.model import ModelError

        path = confined(self.settings, "model", str(self.params["model"]), "model")
        if isinstance(path, str):
            return self.fail(path)
        save_dir: Path | None = None
        if self.params["save_dir"]:
            where = confined(self.settings, "save_dir", str(self.params["save_dir"]), "save")
            if isinstance(where, str):
                return self.fail(where)
            save_dir = where
        try:
            model = load_cached(path)
        except ModelError as exc:
            return self.fail(f"cannot load the classifier model: {exc}")
        inputs = classified_frame(self)
        if inputs is None:
            return self.fail(
                f"no no-contact reference on the blackboard ({self.input_key('reference')}): "
                f"run capture_reference before classify"
            )
        frame, reference = inputs
        self._keep(frame, reference)
        try:
            prediction = model.classify(frame.image, reference)
        except NoContactError as exc:
            self._answer(NO_CONTACT, 1.0, {})
            return self.fail(str(exc))
        except ValueError as exc:  # a reference of another size or type than the frame
            return self.fail(
                f"cannot compare frame #{frame.frame_number} with {self.input_key('reference')}: {exc}"
            )
        if save_dir is not None:
            self._save(save_dir, frame, reference, prediction.label)
        if prediction.label == NO_CONTACT:
            self._answer(NO_CONTACT, prediction.confidence, prediction.probabilities)
            return self.fail(f"no contact: the model says so at {prediction.confidence:.2f} confidence")
        given = self.params["min_confidence"]
        least = float(self.settings.skills.classify.min_confidence if given is None else given)
        if prediction.confidence < least:
            self._answer(UNKNOWN, prediction.confidence, prediction.probabilities)
            return self.fail(
                f"not sure what it holds: {prediction.label} at "
                f"{prediction.confidence:.2f} confidence, below min_confidence {least:g}: label 'unknown'"
            )
        self._answer(prediction.label, prediction.confidence, prediction.probabilities)
        self.feedback_message = f"{prediction.label} ({prediction.confidence:.2f})"
        return Status.SUCCESS

    def _answer(self, label: str, confidence: float, probabilities: dict[str, float]) -> None:
        self.write("label", label)
        self.write("confidence", confidence)
        self.write("probabilities", probabilities)

    def _keep(self, frame: Any, reference: Any) -> None:
        """The frame and its reference into the run record, if the settings ask and there is one."""
        run_dir = getattr(self.ctx, "run_dir", None)
        if not self.settings.skills.classify.keep_frames or run_dir is None:
            return
        from bt_gripper.classify.dataset import write_image

        stem = Path(run_dir) / KEPT_FRAMES / f"{frame.frame_number:06d}"
        try:
            write_image(stem.with_suffix(".png"), frame.image)
            write_image(stem.with_name(stem.name + ".reference.png"), reference)
        except ValueError as exc:  # the record's disk full or gone: the run itself goes on
            log.warning("classify: frame not kept: %s", exc)

    def on_running(self) -> Status:  # pragma: no cover - on_start always finishes
        return self.status

    def _save(self, save_dir: Path, frame: Any, reference: Any, predicted: str) -> None:
        from bt_gripper.classify.dataset import save_sample

        label = str(self.params["save_label"]) or predicted
        # Wall time in the name only keeps files of separate sessions apart; no logic uses it.
        stamp = dt.datetime.now(dt.timezone.utc).strftime("%Y%m%dT%H%M%S%fZ")
        path = save_sample(
            save_dir,
            label,
            f"{stamp}_{frame.frame_number:06d}",
            frame.image,
            reference,
        )
        log.info("classify: saved %s", path)
