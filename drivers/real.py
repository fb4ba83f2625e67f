"""Backend "real": the lab's UR5e, WSG 32, Maestro-driven fingers and GelSight Mini.

``build_devices(settings, *, now)`` builds the four drivers from the checked ``real:`` section
(:class:`RealSettings`, see configs/hardware.yaml), unconnected. The drivers' modules are
imported here, lazily, so the simulated backend never loads ur_rtde, pyserial or capture code
(their config sections are light and checked with the rest of the configuration).

The drivers report their faults through :class:`drivers.base.FaultReporter`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from bt_gripper.sections import Field, Section
from drivers.base import Devices, EventListener
from drivers.gelsight_camera.config import GelSightConfig
from drivers.maestro.config import MaestroConfig
from drivers.ur5e.config import UR5eConfig
from drivers.wsg.config import WsgConfig


class RealSettings(Section):
    """The real cell's devices (``real:``; used with ``backend: real``)."""

    arm: UR5eConfig = Field(description="UR5e through ur_rtde (RTDE 30004, dashboard 29999)")
    gripper: WsgConfig = Field(description="Weiss WSG 32, binary protocol over TCP")
    fingers: MaestroConfig = Field(description="two fingers (L12-R + RDS3235 each) on a Pololu "
                                   "Maestro")
    tactile: GelSightConfig = Field(description="GelSight Mini (UVC camera) through OpenCV")


def build_devices(settings: Any, *, now: Callable[[], float]) -> Devices:
    """Builds the real drivers from ``settings.real`` (no I/O: ``connect()`` opens links)."""
    from drivers.frame_health import FrameHealthGuard
    from drivers.gelsight_camera.driver import GelSightMini
    from drivers.maestro.driver import MaestroFingers
    from drivers.ur5e.driver import UR5eArm
    from drivers.wsg.driver import WsgGripper

    real: RealSettings = settings.real
    arm = UR5eArm(real.arm, now=now)
    gripper = WsgGripper(real.gripper, now=now)
    fingers = MaestroFingers(real.fingers, now=now, key="real.fingers")
    camera = GelSightMini(real.tactile, now=now)
    drivers = (arm, gripper, fingers, camera)
    tactile = FrameHealthGuard(camera, camera.config.frame_health, now)

    def subscribe(listener: EventListener) -> None:
        for driver in drivers:
            driver.add_fault_listener(listener)

    return Devices(arm=arm, gripper=gripper, fingers=fingers, tactile=tactile, step=None,
                   subscribe=subscribe)
