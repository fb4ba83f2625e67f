"""Finger skills: ``set_fingers`` (linear actuators and servos of both fingers)."""

from __future__ import annotations

from py_trees import common

from bt_gripper.engine.registry import register
from bt_gripper.engine.skill import Skill
from bt_gripper.engine.spec import Field, Manifest

from ._motion import hold_fingers

Status = common.Status


def _axis(description: str, unit: str, lo: float, hi: float, limit: str) -> Field:
    return Field(
        "number",
        f"{description} (null: unchanged)",
        unit=unit,
        default=None,
        minimum=lo,
        maximum=hi,
        nullable=True,
        limit=limit,
    )


@register
class SetFingers(Skill):
    """Sets the extension of both L12-R actuators and the angle of both servos.

    Returns RUNNING until the (estimated) positions reach the targets, then SUCCESS. Halting
    holds every axis where it is.
    """

    MANIFEST = Manifest(
        "set_fingers",
        "linear actuators and servos of both fingers",
        params={
            "left_mm": _axis("left extension", "mm", 0, 30, "fingers.stroke_mm"),
            "right_mm": _axis("right extension", "mm", 0, 30, "fingers.stroke_mm"),
            "left_deg": _axis("left rotation", "deg", -45, 45, "fingers.angle_deg"),
            "right_deg": _axis("right rotation", "deg", -45, 45, "fingers.angle_deg"),
        },
    )

    def on_start(self) -> Status | None:
        p = self.params
        self.robot.fingers.set_targets(
            left_mm=p["left_mm"], right_mm=p["right_mm"], left_deg=p["left_deg"], right_deg=p["right_deg"]
        )
        return None

    def on_running(self) -> Status:
        state = self.robot.fingers.state()
        if self.robot.fingers.is_moving():
            self.feedback_message = (
                f"left {state.left_mm:.1f} mm {state.left_deg:.0f} deg, "
                f"right {state.right_mm:.1f} mm {state.right_deg:.0f} deg"
            )
            return Status.RUNNING
        self.feedback_message = "fingers set"
        return Status.SUCCESS

    def on_halted(self) -> None:
        hold_fingers(self.robot.fingers)
