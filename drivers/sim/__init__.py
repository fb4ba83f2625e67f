"""The simulated cell backend (``backend: sim``): one world, the devices are views on it.

:func:`build_devices` is the backend entry point used by :func:`drivers.make_robot`. The
world (:class:`drivers.sim.world.SimWorld`) keeps its own time, advanced only by
``Robot.step(dt_s)``, which the runner calls before every tick with the time since the world's
last step, so the world's time equals the tree time at every tick (on a wall clock too, where
the first tick comes whenever start-up ends). Readings are judged on the world's time.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from drivers.base import Devices

if TYPE_CHECKING:
    from drivers.sim.world import SimWorld

__all__ = ["SimWorld", "build_devices"]


def __getattr__(name: str) -> Any:
    # The world is imported when a backend is built, not when a config section of the package
    # (drivers.sim.config and its parts) is checked.
    if name == "SimWorld":
        from drivers.sim.world import SimWorld

        return SimWorld
    raise AttributeError(name)


def build_devices(settings: Any, *, now: Callable[[], float]) -> Devices:
    """Builds the simulated world and its four devices from the checked settings.

    ``now`` is accepted for the backend contract; the sim's time is the world's own, advanced
    by ``step``.
    """
    from drivers.frame_health import FrameHealthGuard
    from drivers.sim.config import sim_config
    from drivers.sim.devices import SimArm, SimFingers, SimGripper
    from drivers.sim.tactile import SimGelSight
    from drivers.sim.world import SimWorld

    config = sim_config(settings)
    world = SimWorld(config)
    health = config.tactile.frame_health
    if config.tactile.noise_sigma == 0:
        # A noise-free synthetic camera repeats a still scene exactly: not a frozen stream.
        health = health.model_copy(update={"frozen_diff_grey": -1.0})
    camera = SimGelSight(world, config.tactile, seed=config.seed)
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
