"""The simulated devices: the views through which the Robot drives the world's models.

Each device checks its link (connected, the injected faults that cut or silence it) on the
world, then reads or commands the model the world steps (:class:`~drivers.sim.arm.ArmModel`,
:class:`~drivers.sim.gripper.WsgModel`, :class:`~drivers.sim.fingers.FingerModel`). The tactile
sensor's view is :class:`drivers.sim.tactile.SimGelSight`.
"""

from __future__ import annotations

from collections.abc import Sequence

from drivers.base import (
    Arm,
    DeviceDisconnectedError,
    DeviceTimeoutError,
    EmergencyStopError,
    FingerActuators,
    FingerState,
    GripperLimits,
    GripperState,
    ParallelGripper,
    Pose,
    ProtectiveStopError,
    SafetyState,
)
from drivers.sim.world import SimWorld


class SimArm(Arm):
    """The arm device: a view on the world's :class:`ArmModel`."""

    name = "arm"

    def __init__(self, world: SimWorld) -> None:
        self._world = world
        self._model = world.arm
        self._connected = False

    def connect(self) -> None:
        """Connects (always succeeds in the sim)."""
        self._connected = True

    def close(self) -> None:
        """Disconnects; the arm brakes to a stop like ur_rtde's script ending."""
        if self._connected:
            self._model.stop()
        self._connected = False

    def _check(self, *, moving: bool = False) -> None:
        if not self._connected:
            raise DeviceDisconnectedError(self.name, "not connected")
        if moving and self._model.safety is SafetyState.PROTECTIVE_STOP:
            raise ProtectiveStopError(self.name, f"protective stop: {self._model.stop_reason}")
        if moving and self._model.safety is SafetyState.EMERGENCY_STOP:
            raise EmergencyStopError(self.name, f"emergency stop: {self._model.stop_reason}")

    def move_linear(self, pose: Pose, speed_mm_s: float, accel_mm_s2: float) -> None:
        """Starts a straight TCP move; raises ProtectiveStopError while stopped."""
        self._check(moving=True)
        self._model.start_linear(Pose(*pose), speed_mm_s, accel_mm_s2)

    def move_joint(self, q_deg: Sequence[float], speed_deg_s: float,
                   accel_deg_s2: float) -> None:
        """Starts a joint move (to the FK pose of ``q_deg``); raises ProtectiveStopError."""
        self._check(moving=True)
        self._model.start_joint(q_deg, speed_deg_s, accel_deg_s2)

    def stop(self) -> None:
        """Brakes to a stop."""
        self._check()
        self._model.stop()

    def is_moving(self) -> bool:
        """True while moving or braking."""
        self._check()
        return self._model.moving

    def tcp_pose(self) -> Pose:
        """The TCP pose now."""
        self._check()
        return self._model.tcp_pose()

    def safety_state(self) -> SafetyState:
        """NORMAL, or the latched protective / emergency stop."""
        self._check()
        return self._model.safety

    def stop_detail(self) -> str:
        """Why the arm stopped (empty while it runs normally)."""
        return self._model.stop_reason

    def unlock_protective_stop(self) -> None:
        """Clears a protective stop, like the dashboard's unlock; raises while its cause lasts."""
        self._check()
        fault = self._world.faults.active("arm_protective_stop", self._world.time_s)
        if fault is not None:
            raise ProtectiveStopError(self.name, "cannot unlock: the injected protective stop "
                                                 "is still in effect")
        self._model.unlock()


class SimGripper(ParallelGripper):
    """The gripper device: a view on the world's :class:`WsgModel`."""

    name = "gripper"

    def __init__(self, world: SimWorld) -> None:
        self._world = world
        self._model = world.gripper
        self._connected = False
        self._last: GripperState | None = None
        world.on_step(self._on_step)

    def _on_step(self, t_s: float) -> None:
        # The newest reading the gripper sent: taken every step until it falls silent.
        if self._connected and not self._silent():
            self._last = self._reading()

    def _reading(self) -> GripperState:
        m = self._model
        return GripperState(m.width_mm, m.speed_mm_s, m.force_n, m.grasp_state(),
                            self._world.time_s)

    def _silent(self) -> bool:
        return (self._world.faults.specs != []
                and self._world.faults.active("gripper_silent", self._world.time_s) is not None)

    def _check(self) -> None:
        if not self._connected:
            raise DeviceDisconnectedError(self.name, "not connected")
        fault = self._world.faults.active("gripper_link_drop", self._world.time_s)
        if fault is not None or self._world.gripper_link_lost:
            raise DeviceDisconnectedError(self.name, "link dropped (TCP connection lost); "
                                                     "the gripper fast-stopped")

    def connect(self) -> None:
        """Connects; raises DeviceDisconnectedError while a link-drop fault lasts."""
        if self._world.faults.active("gripper_link_drop", self._world.time_s) is not None:
            raise DeviceDisconnectedError(self.name, "cannot connect: link is down")
        self._world.gripper_link_lost = False
        self._connected = True

    def close(self) -> None:
        """Disconnects (announced: no fast stop)."""
        self._connected = False

    def move(self, width_mm: float, speed_mm_s: float) -> None:
        """Stores a new goal; applied at the next command instant."""
        self._check()
        if not self._silent():  # a hung gripper loses its goals
            self._model.command(width_mm, speed_mm_s)

    def stop(self) -> None:
        """Stops the fingers where they are."""
        self._check()
        if not self._silent():
            self._model.halt()

    def home(self) -> None:
        """Opens fully at maximum speed (the reference run of the real gripper)."""
        self._check()
        if not self._silent():
            self._model.command(self._model.config.max_width_mm,
                                self._model.config.max_speed_mm_s)

    def state(self) -> GripperState:
        """Width, speed, force and grasp state now."""
        self._check()
        if self._silent() and self._last is not None:
            return self._last  # no new reading arrives: the newest one ages
        self._last = self._reading()
        return self._last

    def limits(self) -> GripperLimits:
        """The model's stroke, speed and force limit."""
        c = self._model.config
        return GripperLimits(0.0, c.max_width_mm, c.max_speed_mm_s,
                             max_force_n=c.grasp_force_n)


class SimFingers(FingerActuators):
    """The finger device: a view on the world's :class:`FingerModel`."""

    name = "fingers"

    def __init__(self, world: SimWorld) -> None:
        self._world = world
        self._model = world.fingers
        self._connected = False

    def _check(self) -> None:
        if not self._connected:
            raise DeviceDisconnectedError(self.name, "not connected")
        if self._world.faults.active("finger_serial_timeout", self._world.time_s) is not None:
            raise DeviceTimeoutError(self.name, "no answer from the servo controller "
                                                "(serial timeout)")

    def connect(self) -> None:
        """Connects (always succeeds in the sim)."""
        self._connected = True

    def close(self) -> None:
        """Disconnects; the actuators hold where they are."""
        self._connected = False

    def set_targets(self, *, left_mm: float | None = None, right_mm: float | None = None,
                    left_deg: float | None = None, right_deg: float | None = None) -> None:
        """Sets new targets; None keeps a target."""
        self._check()
        self._model.set_targets(left_mm=left_mm, right_mm=right_mm, left_deg=left_deg,
                                right_deg=right_deg)

    def state(self) -> FingerState:
        """Estimated extensions and angles (``measured=False``)."""
        self._check()
        return self._model.state(self._world.time_s)

    def is_moving(self) -> bool:
        """True while an axis has not reached its target."""
        self._check()
        return self._model.moving
