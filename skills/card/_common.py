"""What the card skills share: the card on the gel, the gripper's stillness, their ports."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from py_trees import common

from bt_gripper.control.card import StillWatch
from bt_gripper.engine.skill import Skill
from bt_gripper.engine.spec import Port
from drivers.base import GraspState

from .._tactile import is_dark, reference_image

if TYPE_CHECKING:
    from bt_gripper.perception.config import TactileConfig

Status = common.Status
HOLDING = (GraspState.HOLDING, GraspState.GRASPING)
EDGES = ("left", "right", "top", "bottom")
REFERENCE = Port("tactile.reference", "no-contact reference image (capture_reference)")
CALIBRATION_OUT = Port("card.calibration", "the gel's mounting offset and mm per pixel (calibrate_gel)")
CALIBRATION = Port(CALIBRATION_OUT.key, CALIBRATION_OUT.description, required=False)
"""Read only when there: without a calibration the gel is taken as drawn."""
CARD_WARM_UP = ("bt_gripper.perception.card",)
"""What :class:`CardSense` imports when a card skill starts (SciPy's FFT for the digits' relief)."""


class CardSense:
    """The card seen on new GelSight frames against the reference, with the run's checked
    ``tactile:`` settings."""

    def __init__(self, tactile: Any, reference: np.ndarray, params: TactileConfig) -> None:
        from bt_gripper.perception.card import CardDetector
        from bt_gripper.perception.reference import Reference
        from bt_gripper.tactile_files import contact_detector

        self.reference = Reference(reference_image(reference), 1)
        self.tactile = tactile
        self.cards = CardDetector(self.reference, params.card)
        # The configured method, as the singulation skills measure it (depth loads its table).
        self.contact = contact_detector(self.reference, params.contact, mm_per_px=float(tactile.mm_per_px))
        self.last_frame = -1

    def fresh(self) -> np.ndarray | None:
        """The image of a frame not seen before (dark start-up frames skipped), or None."""
        frame = self.tactile.latest()
        if frame.frame_number == self.last_frame:
            return None
        self.last_frame = frame.frame_number
        return None if is_dark(frame.image) else frame.image

    def touching(self, image: np.ndarray, contact_px: float) -> bool:
        return self.contact.measure(image).area_px >= contact_px

    def edge_px(self, image: np.ndarray, edge: str) -> int | None:
        found = self.cards.edges(image)
        return getattr(found, f"{edge}_px")

    def slide_tracker(self) -> Any:
        """A :class:`~bt_gripper.perception.card.SlideTracker` of the card's imprint."""
        from bt_gripper.perception.card import SlideTracker

        return SlideTracker(self.reference)


def calibration_of(skill: Skill) -> Any:
    """The gel calibration on the blackboard (:class:`~bt_gripper.control.card.GelCalibration`),
    or None when none was measured."""
    from bt_gripper.control.card import GelCalibration

    if not skill.has("calibration"):
        return None
    return GelCalibration.from_dict(skill.read("calibration"))


def mm_per_px(skill: Skill, calibration: Any) -> float:
    """The gel's mm per pixel: the measured one when calibrated, else the sensor's nominal."""
    return float(skill.robot.tactile.mm_per_px) if calibration is None else calibration.mm_per_px


def need_reference(skill: Skill) -> Status | None:
    """FAILURE (with why) when the blackboard has no tactile reference, else None."""
    if not skill.has("reference"):
        return skill.fail(
            f"no tactile reference on the blackboard ('{skill.input_key('reference')}'): "
            "run capture_reference first"
        )
    return None


class GripperStill:
    """Whether the skill's gripper has stopped moving (:class:`~bt_gripper.control.card.StillWatch`
    on its readings): a gripper that stopped answering is never taken for a stopped one; its
    readings turn stale and the safety layer raises a device fault instead."""

    def __init__(self, skill: Skill) -> None:
        self.skill = skill
        self.watch = StillWatch()

    def still(self) -> bool:
        state = self.skill.robot.gripper.state()
        return self.watch.still(state.width_mm, state.timestamp_s)


def holding(state: Any) -> bool:
    """Whether a gripper state shows something between the fingers."""
    return state.force_n > 0.0 or state.grasp_state in HOLDING
