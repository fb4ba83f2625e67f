"""Backend "real": the lab's UR5e, WSG 32, Maestro-driven fingers and GelSight Mini.

``build_devices(config, *, now)`` reads the ``real:`` section of the configuration (see
configs/hardware.yaml) and returns the four drivers, unconnected. Driver modules are imported
here, lazily, so the simulated backend never loads ur_rtde, pyserial or capture code.

:class:`FieldReader` is the small typed reader the real drivers' config dataclasses use
(every error names the dotted key from the config root). The drivers report their faults through
:class:`drivers.base.FaultReporter`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from drivers.base import ConfigFieldError, Devices, EventListener, FieldReader


def check_config(config: Mapping[str, Any]) -> list[tuple[str, str]]:
    """Problems of the ``real:`` section as ``(dotted key, message)``, without any I/O.

    For the engine's config validation (``validate``), so a typo in hardware.yaml is reported
    before anything connects. Empty when the config does not use the real backend.
    """
    if config.get("backend") != "real":
        return []
    try:
        build_devices(config, now=lambda: 0.0)
    except ConfigFieldError as exc:
        return [(exc.key, exc.message)]
    return []


def build_devices(config: Mapping[str, Any], *, now: Callable[[], float]) -> Devices:
    """Builds the real drivers from ``config["real"]`` (no I/O: ``connect()`` opens links)."""
    from drivers.frame_health import FrameHealthGuard
    from drivers.gelsight_camera.driver import GelSightMini
    from drivers.maestro.driver import MaestroFingers
    from drivers.ur5e.driver import UR5eArm
    from drivers.wsg.driver import WsgGripper

    real = FieldReader(config.get("real"), "real")
    real.reject_unknown(("arm", "gripper", "fingers", "tactile"))
    arm = UR5eArm.from_config(real.child("arm", optional=True).mapping, now=now, key=real.key("arm"))
    gripper = WsgGripper.from_config(real.child("gripper", optional=True).mapping, now=now,
                                     key=real.key("gripper"))
    fingers = MaestroFingers.from_config(real.child("fingers", optional=True).mapping, now=now,
                                         key=real.key("fingers"))
    camera = GelSightMini.from_config(real.child("tactile", optional=True).mapping, now=now,
                                      key=real.key("tactile"))
    drivers = (arm, gripper, fingers, camera)
    tactile = FrameHealthGuard(camera, camera.config.frame_health, now)

    def subscribe(listener: EventListener) -> None:
        for driver in drivers:
            driver.add_fault_listener(listener)

    return Devices(arm=arm, gripper=gripper, fingers=fingers, tactile=tactile, step=None,
                   subscribe=subscribe)
