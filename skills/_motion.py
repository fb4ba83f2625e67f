"""Shared machinery of the motion skills: targets, arrival checks, halting."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from py_trees import common

from bt_gripper.engine.skill import Skill
from bt_gripper.engine.spec import Field
from drivers.base import DeviceTimeoutError, Pose

Status = common.Status
ARRIVED_MM = 1.0  # the arm is at its target when the TCP is this close and has stopped
WIDTH_TOL_MM = 0.5  # the gripper reached its width within this
STALL_S = 0.3  # a gripper whose fresh readings span this long without motion has stopped


FRAME_SETTINGS = {
    "frame_wait_s": Field(
        "number",
        "longest wait for a new usable tactile frame, tree time; beyond it a device fault",
        unit="s",
        default=1.0,
        exclusive_minimum=0,
        maximum=60,
    )
}
"""Settings shared by the skills that wait for tactile frames (``skills.frame_wait_s``)."""


class FrameWait:
    """Bounds a skill's wait for new tactile frames, in tree time.

    :meth:`saw` is called every tick with whether a new, usable frame arrived; when none has
    for ``limit_s`` it raises DeviceTimeoutError (a device fault of the tactile sensor).
    """

    def __init__(self, now: Any, limit_s: float, what: str) -> None:
        self._now = now
        self.limit_s = limit_s
        self.what = what
        self.last_s = now()

    def saw(self, new: bool) -> None:
        now_s = self._now()
        if new:
            self.last_s = now_s
        elif now_s - self.last_s > self.limit_s + 1e-9:
            raise DeviceTimeoutError("tactile", f"{self.what}: no new usable frame for "
                                                f"{now_s - self.last_s:.2f} s (skills.frame_wait_s "
                                                f"{self.limit_s:g} s)")


def arm_accel_mm_s2(settings: Any) -> float:
    """``skills.arm_accel_mm_s2`` of the run's settings: the TCP acceleration of arm motions."""
    return float(settings.skills.arm_accel_mm_s2)


def resolve_pose(value: Any, settings: Any) -> Pose:
    """A pose from a name under ``poses:`` or a 6-number list (both checked at load)."""
    if isinstance(value, str):
        return Pose(*settings.poses[value])
    return Pose(*[float(v) for v in value])


def tool_offset(pose: Pose, dx_mm: float, dy_mm: float, dz_mm: float) -> Pose:
    """``pose`` moved by an offset given in its own (tool) frame."""
    from scipy.spatial.transform import Rotation  # slow to import: only when a skill runs

    rot = Rotation.from_rotvec(np.radians([pose.rx_deg, pose.ry_deg, pose.rz_deg]))
    dx, dy, dz = rot.apply([dx_mm, dy_mm, dz_mm])
    return pose._replace(x_mm=pose.x_mm + dx, y_mm=pose.y_mm + dy, z_mm=pose.z_mm + dz)


def hold_fingers(fingers: Any) -> None:
    """Holds both fingers' actuators and servos where they are now (a halt)."""
    state = fingers.state()
    fingers.set_targets(
        left_mm=state.left_mm, right_mm=state.right_mm, left_deg=state.left_deg, right_deg=state.right_deg
    )


def arm_short_or_moving(skill: Skill, target: Pose, moving: str | None, short: str) -> Status | None:
    """RUNNING while the arm moves (``moving``, if any, as the feedback), the failure ``short``
    when it stopped more than ARRIVED_MM from ``target``; None once it is there."""
    arm = skill.robot.arm
    if arm.is_moving():
        if moving is not None:
            skill.feedback_message = moving
        return Status.RUNNING
    if distance_mm(arm.tcp_pose(), target) > ARRIVED_MM:
        return skill.fail(short)
    return None


def distance_mm(a: Pose, b: Pose) -> float:
    return math.dist(a[:3], b[:3])


class ArmMoveSkill(Skill):
    """A linear arm move to ``self.target``; SUCCESS on arrival, FAILURE if it stops short.

    Subclasses compute the target in :meth:`target_pose`; the speed is the ``speed_mm_s``
    parameter. Halting stops the arm.
    """

    target: Pose

    def target_pose(self) -> Pose:
        raise NotImplementedError

    def speed_mm_s(self) -> float:
        return float(self.params["speed_mm_s"])

    def on_start(self) -> Status | None:
        self.target = self.target_pose()
        self.robot.arm.move_linear(self.target, self.speed_mm_s(), arm_accel_mm_s2(self.settings))
        self.feedback_message = f"moving to {_fmt(self.target)}"
        return None

    def on_running(self) -> Status:
        arm = self.robot.arm
        left_mm = distance_mm(arm.tcp_pose(), self.target)
        if arm.is_moving():
            self.feedback_message = f"{left_mm:.1f} mm to go"
            return Status.RUNNING
        if left_mm > ARRIVED_MM:
            return self.fail(f"arm stopped {left_mm:.1f} mm short of {_fmt(self.target)}")
        self.feedback_message = f"at {_fmt(self.target)}"
        return Status.SUCCESS

    def on_halted(self) -> None:
        self.robot.arm.stop()


def _fmt(pose: Pose) -> str:
    return f"[{pose.x_mm:.1f}, {pose.y_mm:.1f}, {pose.z_mm:.1f}] mm"


class GripperWidthSkill(Skill):
    """Moves the WSG to ``self.goal_mm``; SUCCESS there, FAILURE when it stalls short of it.

    A stall is concluded from the readings' own timestamps: only readings that span
    ``STALL_S`` without motion count, so a gripper that stops answering (whose newest reading
    does not advance) is never taken for a stalled one. Its readings turn stale instead and
    ``state()`` raises StaleSensorError (a device fault), in the driver or the safety layer.
    """

    goal_mm: float

    def goal_width_mm(self) -> float:
        raise NotImplementedError

    def on_start(self) -> Status | None:
        self.goal_mm = self.goal_width_mm()
        self.robot.gripper.move(self.goal_mm, float(self.params["speed_mm_s"]))
        self._last_width = math.nan
        self._still_since = math.nan  # reading time of the first reading at the current width
        return None

    def on_running(self) -> Status:
        state = self.robot.gripper.state()
        off_mm = abs(state.width_mm - self.goal_mm)
        if off_mm <= WIDTH_TOL_MM:
            self.feedback_message = f"at {state.width_mm:.1f} mm"
            return Status.SUCCESS
        if math.isnan(self._still_since) or abs(state.width_mm - self._last_width) > 0.01:
            self._still_since = state.timestamp_s
        self._last_width = state.width_mm
        if state.timestamp_s - self._still_since >= STALL_S - 1e-9:
            return self.fail(f"gripper stopped at {state.width_mm:.1f} mm, short of {self.goal_mm:.1f} mm")
        self.feedback_message = f"{state.width_mm:.1f} mm, going to {self.goal_mm:.1f} mm"
        return Status.RUNNING

    def on_halted(self) -> None:
        self.robot.gripper.stop()
