"""The simulated cell backend (``backend: sim``): one world, the devices are views on it.

:func:`build_devices` is the backend entry point used by :func:`drivers.make_robot`. The
world (:class:`drivers.sim.world.SimWorld`) keeps its own time, advanced only by
``Robot.step(dt_s)``, which the runner calls before every tick with the time since the world's
last step, so the world's time equals the tree time at every tick (on a wall clock too, where
the first tick comes whenever start-up ends). Readings are judged on the world's time.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import Any

from drivers.base import Devices
from drivers.frame_health import FrameHealthGuard
from drivers.sim.devices import SimArm, SimFingers, SimGripper
from drivers.sim.tactile import SimGelSight
from drivers.sim.world import SimWorld, world_config

__all__ = ["SimWorld", "build_devices"]


def build_devices(config: Mapping[str, Any], *, now: Callable[[], float]) -> Devices:
    """Builds the simulated world and its four devices from the whole config.

    ``now`` is accepted for the backend contract; the sim's time is the world's own, advanced
    by ``step``. Raises ConfigFieldError for a bad ``sim``/``faults``/``poses`` value.
    """
    sim_config = world_config(config)
    world = SimWorld(sim_config)
    health = sim_config.tactile.frame_health
    if sim_config.tactile.render.noise_sigma == 0:
        # A noise-free synthetic camera repeats a still scene exactly: not a frozen stream.
        health = dataclasses.replace(health, frozen_diff_grey=-1.0)
    camera = SimGelSight(world, sim_config.tactile, seed=sim_config.seed)
    return Devices(
        arm=SimArm(world),
        gripper=SimGripper(world),
        fingers=SimFingers(world),
        tactile=FrameHealthGuard(camera, health, lambda: world.time_s),
        step=world.step,
        subscribe=world.subscribe,
        sim_world=world,
        clock=lambda: world.time_s,
    )
