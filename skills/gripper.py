"""Parallel gripper skills: ``open_gripper`` and ``release``."""

from __future__ import annotations

from bt_gripper.engine.registry import register
from bt_gripper.engine.spec import Field, Manifest

from ._motion import GripperWidthSkill

GRIPPER_SPEED = Field(
    "number",
    "finger speed",
    unit="mm/s",
    default=50.0,
    exclusive_minimum=0,
    maximum=400,
    limit="gripper.max_speed_mm_s",
)


@register
class OpenGripper(GripperWidthSkill):
    """Moves the WSG to ``width_mm``.

    Returns RUNNING while moving, SUCCESS at the width, FAILURE if the fingers stall short of it.
    """

    MANIFEST = Manifest(
        "open_gripper",
        "WSG to a width",
        params={
            "width_mm": Field(
                "number", "opening", unit="mm", default=60.0, minimum=0, maximum=68, limit="gripper.width_mm"
            ),
            "speed_mm_s": GRIPPER_SPEED,
        },
    )

    def goal_width_mm(self) -> float:
        return float(self.params["width_mm"])


@register
class Release(GripperWidthSkill):
    """Opens the gripper to ``width_mm`` to let go of what it holds.

    Returns RUNNING while opening, SUCCESS when open, FAILURE if the fingers stall.
    """

    MANIFEST = Manifest(
        "release",
        "open the gripper to let go of what it holds",
        params={
            "width_mm": Field(
                "number",
                "opening after release",
                unit="mm",
                default=50.0,
                minimum=0,
                maximum=68,
                limit="gripper.width_mm",
            ),
            "speed_mm_s": GRIPPER_SPEED,
        },
    )

    def goal_width_mm(self) -> float:
        return float(self.params["width_mm"])
