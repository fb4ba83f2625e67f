"""Arm skills: ``move_to``, ``move_relative``, ``lift``, and ``home`` (every axis)."""

from __future__ import annotations

from py_trees import common

from bt_gripper.engine.registry import register
from bt_gripper.engine.spec import REQUIRED, Field, Manifest
from drivers.base import Pose

from ._motion import (
    WIDTH_TOL_MM,
    ArmMoveSkill,
    hold_fingers,
    resolve_pose,
    tool_offset,
)

Status = common.Status
SPEED = Field(
    "number",
    "TCP speed",
    unit="mm/s",
    default=100.0,
    exclusive_minimum=0,
    maximum=1000,
    limit="arm.max_speed_mm_s",
)
#: config ``skills.arm_accel_mm_s2``, read by every arm motion
ARM_SETTINGS = {
    "arm_accel_mm_s2": Field(
        "number",
        "TCP acceleration of arm motions",
        unit="mm/s^2",
        default=500.0,
        exclusive_minimum=0,
        maximum=5000,
        limit="arm.max_accel_mm_s2",
    )
}
#: config ``skills.home.*``: where home puts the gripper and the fingers
HOME_SETTINGS = {
    "width_mm": Field(
        "number",
        "gripper opening at home",
        unit="mm",
        default=60.0,
        minimum=0,
        maximum=68,
        limit="gripper.width_mm",
    ),
    "gripper_speed_mm_s": Field(
        "number",
        "gripper speed to home",
        unit="mm/s",
        default=100.0,
        exclusive_minimum=0,
        maximum=400,
        limit="gripper.max_speed_mm_s",
    ),
    "left_mm": Field(
        "number",
        "left extension at home",
        unit="mm",
        default=0.0,
        minimum=0,
        maximum=30,
        limit="fingers.stroke_mm",
    ),
    "right_mm": Field(
        "number",
        "right extension at home",
        unit="mm",
        default=0.0,
        minimum=0,
        maximum=30,
        limit="fingers.stroke_mm",
    ),
    "left_deg": Field(
        "number",
        "left rotation at home",
        unit="deg",
        default=0.0,
        minimum=-45,
        maximum=45,
        limit="fingers.angle_deg",
    ),
    "right_deg": Field(
        "number",
        "right rotation at home",
        unit="deg",
        default=0.0,
        minimum=-45,
        maximum=45,
        limit="fingers.angle_deg",
    ),
}


@register
class MoveTo(ArmMoveSkill):
    """Moves the arm in a straight line to a named pose or a pose list.

    Returns RUNNING while moving, SUCCESS on arrival, FAILURE if the arm stops short.
    """

    MANIFEST = Manifest(
        "move_to",
        "arm to a named pose from the config (poses:) or [x_mm, y_mm, z_mm, rx_deg, ry_deg, rz_deg]",
        params={
            "pose": Field(
                "pose",
                "target pose: a name under poses: or a list",
                default=REQUIRED,
                limit="arm.workspace_mm",
            ),
            "speed_mm_s": SPEED,
        },
        shared_settings=ARM_SETTINGS,
    )

    def target_pose(self) -> Pose:
        return resolve_pose(self.params["pose"], self.settings)


@register
class MoveRelative(ArmMoveSkill):
    """Moves the arm by an offset in the tool frame (z points out of the fingers).

    Returns RUNNING while moving, SUCCESS on arrival, FAILURE if the arm stops short.
    """

    MANIFEST = Manifest(
        "move_relative",
        "arm by an offset in the tool frame",
        params={
            "dx_mm": Field(
                "number", "offset along tool x", unit="mm", default=0.0, minimum=-500, maximum=500
            ),
            "dy_mm": Field(
                "number", "offset along tool y", unit="mm", default=0.0, minimum=-500, maximum=500
            ),
            "dz_mm": Field(
                "number",
                "offset along tool z (towards the fingertips)",
                unit="mm",
                default=0.0,
                minimum=-500,
                maximum=500,
            ),
            "speed_mm_s": SPEED,
        },
        shared_settings=ARM_SETTINGS,
    )

    def target_pose(self) -> Pose:
        p = self.params
        return tool_offset(self.robot.arm.tcp_pose(), p["dx_mm"], p["dy_mm"], p["dz_mm"])


@register
class Lift(ArmMoveSkill):
    """Raises the arm straight up (base frame) by ``height_mm``.

    Returns RUNNING while moving, SUCCESS on arrival, FAILURE if the arm stops short.
    """

    MANIFEST = Manifest(
        "lift",
        "raises the arm",
        params={
            "height_mm": Field(
                "number", "how far up", unit="mm", default=60.0, exclusive_minimum=0, maximum=500
            ),
            "speed_mm_s": Field(
                "number",
                "TCP speed",
                unit="mm/s",
                default=30.0,
                exclusive_minimum=0,
                maximum=1000,
                limit="arm.max_speed_mm_s",
            ),
        },
        shared_settings=ARM_SETTINGS,
    )

    def target_pose(self) -> Pose:
        pose = self.robot.arm.tcp_pose()
        return pose._replace(z_mm=pose.z_mm + self.params["height_mm"])


@register
class Home(ArmMoveSkill):
    """Every axis to the configured home: the arm to ``poses.home``, the gripper to
    ``skills.home.width_mm``, both fingers to ``skills.home`` extension and angle (default 0).

    Returns RUNNING while any axis moves, SUCCESS when all arrived, FAILURE if the arm or the
    gripper stops short. Halting stops every axis.
    """

    MANIFEST = Manifest(
        "home",
        "all axes to the configured home",
        params={"speed_mm_s": SPEED},
        settings=HOME_SETTINGS,
        shared_settings=ARM_SETTINGS,
    )

    def target_pose(self) -> Pose:
        return resolve_pose("home", self.settings)

    def on_start(self) -> Status | None:
        home = self.settings.skills.home
        self.width_mm = float(home.width_mm)
        self.robot.gripper.move(self.width_mm, float(home.gripper_speed_mm_s))
        self.robot.fingers.set_targets(
            left_mm=float(home.left_mm),
            right_mm=float(home.right_mm),
            left_deg=float(home.left_deg),
            right_deg=float(home.right_deg),
        )
        return super().on_start()

    def on_running(self) -> Status:
        arm_status = super().on_running()
        if arm_status is not Status.SUCCESS:
            return arm_status
        width = self.robot.gripper.state().width_mm
        if abs(width - self.width_mm) > WIDTH_TOL_MM or self.robot.fingers.is_moving():
            self.feedback_message = f"arm home; gripper at {width:.1f} mm, fingers moving"
            return Status.RUNNING
        self.feedback_message = "home"
        return Status.SUCCESS

    def on_halted(self) -> None:
        super().on_halted()
        self.robot.gripper.stop()
        hold_fingers(self.robot.fingers)
