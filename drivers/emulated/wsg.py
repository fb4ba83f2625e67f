"""The WSG 32 peer of the emulated cell: the wire-level fake gripper, its width the world's.

:class:`WorldWsgServer` is :class:`drivers.fakes.wsg_server.FakeWsgServer` (the binary protocol,
pending and final answers, periodic updates, the gripper-side script's 0xB0/0xB1) with its
width model replaced by the simulated world's :class:`drivers.sim.gripper.WsgModel`: a motion
or a script goal becomes the world gripper's goal as it arrives, STOP and FAST STOP halt it,
and at every step the peer reports the world's width, speed and force and ends the running
motion the way the gripper does (target reached, or blocked by the object it squeezes).
"""

from __future__ import annotations

from typing import Any

from drivers.fakes.wsg_server import FakeWsgServer, _Motion
from drivers.sim.gripper import WsgModel
from drivers.wsg.protocol import CommandId

_REACHED_MM = 0.05  # a stopped width this close to the goal is the goal


class WorldWsgServer(FakeWsgServer):
    """The fake gripper whose fingers are ``model`` (stepped by the world, not by this peer)."""

    def __init__(self, model: WsgModel, **kwargs: Any) -> None:
        super().__init__(width_mm=model.width_mm, part_width_mm=None, **kwargs)
        self.model = model

    def _start_motion(self, motion: _Motion) -> None:
        super()._start_motion(motion)
        if self._motion is motion:
            self.model.command(motion.target_mm, motion.speed_mm_s)

    def _on_script(self, command_id: int, data: bytes, *, goal: bool) -> None:
        before = self._motion
        super()._on_script(command_id, data, goal=goal)
        motion = self._motion
        if goal and motion is not None and motion is not before:
            self.model.command(motion.target_mm, motion.speed_mm_s)

    def _on_stop(self, data: bytes) -> None:
        super()._on_stop(data)
        self.model.halt()

    def _enter_fast_stop(self) -> None:
        super()._enter_fast_stop()
        self.model.halt()

    def _advance_motion(self, dt_s: float) -> None:
        # The world has stepped its gripper already; report it and end what it ended.
        model = self.model
        self.width_mm, self.speed_mm_s = model.width_mm, model.speed_mm_s
        motion = self._motion
        if motion is not None and not model.moving:
            if model.force_n > 0.0 and motion.target_mm < model.width_mm - _REACHED_MM:
                self._blocked_by_part(motion)
            elif abs(motion.target_mm - model.width_mm) <= _REACHED_MM or (
                    motion.command_id == CommandId.HOMING):
                self._target_reached(motion)
            else:
                self._blocked_by_part(motion)
        self.force_n = model.force_n
