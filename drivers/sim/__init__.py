"""The simulated cell backend (``backend: sim``): one world, the devices are views on it.

:func:`build_devices` is the backend entry point used by :func:`drivers.make_robot`. The
world (:class:`drivers.sim.world.SimWorld`) keeps its own time, advanced only by
``Robot.step(dt_s)``, which the runner calls with the clock's ``dt`` before every tick, so the
world's time equals the tree time.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from drivers.base import Devices
from drivers.sim.arm import SimArm
from drivers.sim.config import parse_sim_config
from drivers.sim.fingers import SimFingers
from drivers.sim.gripper import SimGripper
from drivers.sim.tactile import SimGelSight
from drivers.sim.world import SimWorld

__all__ = ["SimWorld", "build_devices"]


def build_devices(config: Mapping[str, Any], *, now: Callable[[], float]) -> Devices:
    """Builds the simulated world and its four devices from the whole config.

    ``now`` is accepted for the backend contract; the sim's time is the world's own, advanced
    by ``step``. Raises ConfigFieldError for a bad ``sim``/``faults``/``poses`` value.
    """
    sim_config = parse_sim_config(config)
    world = SimWorld(sim_config)
    return Devices(
        arm=SimArm(world),
        gripper=SimGripper(world),
        fingers=SimFingers(world),
        tactile=SimGelSight(world, sim_config.tactile, seed=sim_config.seed),
        step=world.step,
        subscribe=world.subscribe,
        sim_world=world,
    )
