"""The ``flip`` skill: the held card turned over by the wrist, its other face to the gel."""

from __future__ import annotations

from typing import Any

import numpy as np
from py_trees import common

from bt_gripper.engine.registry import register
from bt_gripper.engine.skill import Skill
from bt_gripper.engine.spec import Field, Manifest
from drivers.base import Pose

from .._motion import arm_accel_mm_s2, arm_short_or_moving
from ._common import GripperStill, holding

Status = common.Status
TURN_STEP_DEG = 30.0  # the flip's wrist turn is made of steps this large


@register
class Flip(Skill):
    """Turns the held card over, so that its other face touches the gel.

    The card stands on the table between the fingers: the gripper opens to ``open_mm`` (it
    leans on the fingers and stays standing), the wrist turns by 180 degrees about the tool's z
    axis (the fingers go round the card, the gel comes to its other face), and the gripper
    closes on it again.

    The paper turns the card over in the hand while the end-effector stays where it is; this
    flip moves the arm (its wrist), which also shows a TCP calibration error as twice its size
    (the squeezing jaws centre the card again, and the exploration after the flip finds the
    grasp anew). It stays until an in-hand flip is modelled; the tree names it ``wrist_flip``.

    Returns RUNNING while opening, turning and closing; SUCCESS once it holds the card again;
    FAILURE if the gripper closes on nothing or the arm stops short. Halting stops the arm and
    the gripper.
    """

    MANIFEST = Manifest(
        "flip",
        "in-hand reorientation that turns the held card over",
        params={
            "open_mm": Field(
                "number",
                "opening while the wrist turns",
                unit="mm",
                default=3.0,
                exclusive_minimum=0,
                maximum=68,
                limit="gripper.width_mm",
            ),
            "turn_speed_deg_s": Field(
                "number",
                "wrist speed (as TCP speed, 1 deg = 1 mm)",
                unit="mm/s",
                default=120.0,
                exclusive_minimum=0,
                maximum=250,
                limit="arm.max_speed_mm_s",
            ),
            "speed_mm_s": Field(
                "number",
                "gripper speed",
                unit="mm/s",
                default=20.0,
                exclusive_minimum=0,
                maximum=400,
                limit="gripper.max_speed_mm_s",
            ),
        },
    )

    def on_start(self) -> Status | None:
        self.phase = "open"
        self.robot.gripper.move(float(self.params["open_mm"]), float(self.params["speed_mm_s"]))
        self.gripper = GripperStill(self)
        return None

    def on_running(self) -> Status:
        grip = self.robot.gripper.state()
        if self.phase == "open":
            return self._opening(grip)
        if self.phase == "turn":
            return self._turning()
        return self._closing(grip)

    def _opening(self, grip: Any) -> Status:
        if abs(grip.width_mm - float(self.params["open_mm"])) > 0.3:
            if self.gripper.still():
                return self.fail(f"the gripper stopped at {grip.width_mm:.1f} mm opening for the flip")
            self.feedback_message = f"opening: {grip.width_mm:.1f} mm"
            return Status.RUNNING
        self.start = self.robot.arm.tcp_pose()
        self.turned = 0
        self._next_turn()
        self.phase = "turn"
        return Status.RUNNING

    def _turning(self) -> Status:
        moving = f"turning the wrist about the card: {self.turned * TURN_STEP_DEG:.0f} deg"
        if (status := arm_short_or_moving(self, self.target, moving,
                                          "the arm stopped short while turning the wrist")) is not None:
            return status
        if self.turned * TURN_STEP_DEG < 180.0 - 1e-6:
            self._next_turn()
            return Status.RUNNING
        self.phase = "close"
        self.robot.gripper.move(0.0, float(self.params["speed_mm_s"]))
        self.gripper = GripperStill(self)
        return Status.RUNNING

    def _closing(self, grip: Any) -> Status:
        if holding(grip) and self.gripper.still():
            self.feedback_message = f"holding the card's other face ({grip.width_mm:.1f} mm)"
            return Status.SUCCESS
        if self.gripper.still():
            return self.fail(
                f"lost the card in the flip: the gripper closed to {grip.width_mm:.1f} mm on nothing"
            )
        self.feedback_message = f"closing: {grip.width_mm:.1f} mm"
        return Status.RUNNING

    def _next_turn(self) -> None:
        # In steps, so that an arm interpolating its orientation's rotation vector (rather than
        # turning about the tool's axis) keeps the tool pointing down on the way.
        self.turned += 1
        self.target = turned(self.start, self.turned * TURN_STEP_DEG)
        self.robot.arm.move_linear(
            self.target, float(self.params["turn_speed_deg_s"]), arm_accel_mm_s2(self.settings)
        )

    def on_halted(self) -> None:
        self.robot.arm.stop()
        self.robot.gripper.stop()


def turned(pose: Pose, yaw_deg: float) -> Pose:
    """``pose`` turned by ``yaw_deg`` about its own z axis (the TCP stays)."""
    from scipy.spatial.transform import Rotation  # slow to import: only when a skill runs

    rot = Rotation.from_rotvec(np.radians([pose.rx_deg, pose.ry_deg, pose.rz_deg]))
    out = (rot * Rotation.from_euler("z", yaw_deg, degrees=True)).as_rotvec(degrees=True)
    return pose._replace(rx_deg=float(out[0]), ry_deg=float(out[1]), rz_deg=float(out[2]))
