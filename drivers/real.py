"""Backend "real": the lab's UR5e, WSG 32, Maestro-driven fingers and GelSight Mini.

``build_devices(config, *, now)`` reads the ``real:`` section of the configuration (see
configs/hardware.yaml) and returns the four drivers, unconnected. Driver modules are imported
here, lazily, so the simulated backend never loads ur_rtde, pyserial or capture code.

:class:`ConfigSection` is the small typed reader the real drivers' config dataclasses use
(every error names the dotted key from the config root), :class:`FaultReporter` the mixin
through which they report faults to the Robot's listeners.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable, Mapping
from typing import Any

from drivers.base import ConfigReader, DeviceConfigError, Devices, EventListener

log = logging.getLogger(__name__)

_MISSING: Any = object()


class ConfigSection(ConfigReader):
    """drivers.base.ConfigReader plus what the real drivers' sections need: an absent or null
    section reads as empty, a null value as its default, strings, optional numbers, ``lt``
    bounds, sub-sections and an explicit list of allowed keys."""

    def __init__(self, mapping: Any, path: str) -> None:
        super().__init__({} if mapping is None else mapping, path)

    def raw(self, name: str, default: Any = _MISSING) -> Any:
        """The value at ``name``; a null value counts as absent."""
        if self.mapping.get(name) is None and name in self.mapping:
            if default is _MISSING:
                raise DeviceConfigError(self.key(name), "required value is null")
            return default
        return super().raw(name) if default is _MISSING else super().raw(name, default)

    def has(self, name: str) -> bool:
        """True if ``name`` is present and not null."""
        return super().has(name) and self.mapping[name] is not None

    def section(self, name: str) -> ConfigSection:
        """The sub-mapping ``name`` (empty if absent or null)."""
        return ConfigSection(self.raw(name, None), self.key(name))

    def number(self, name: str, default: Any = _MISSING, *, gt: float | None = None,
               ge: float | None = None, le: float | None = None, integer: bool = False,
               lt: float | None = None) -> float:
        """A finite number within the bounds (``lt``: strictly below)."""
        value = super().number(name, default, gt=gt, ge=ge, le=le, integer=integer)
        if lt is not None and not value < lt:
            raise DeviceConfigError(self.key(name), f"expected a number < {lt:g}, got {value!r}")
        return value

    def optional_number(self, name: str, **bounds: float) -> float | None:
        """A number within bounds, or None if absent or null."""
        return self.number(name, **bounds) if self.has(name) else None

    def string(self, name: str, default: Any = _MISSING) -> str:
        """A non-empty string."""
        value = self.raw(name, default)
        if not isinstance(value, str) or not value:
            raise DeviceConfigError(self.key(name), f"expected a non-empty string, got {value!r}")
        return value

    def reject_unknown(self, allowed: Iterable[str]) -> None:
        """Raises on keys this section does not define (catches typos in the YAML)."""
        known = set(allowed)
        for name in self.mapping:
            if name not in known:
                raise DeviceConfigError(self.key(str(name)),
                                        f"unknown key; expected one of {', '.join(sorted(known))}")


class FaultReporter:
    """Mixin of the real drivers: delivers ``{"kind": "fault", ...}`` events to listeners."""

    name: str

    def add_fault_listener(self, listener: EventListener) -> None:
        """Adds a receiver of this device's fault events (called from driver threads)."""
        self.__dict__.setdefault("_fault_listeners", []).append(listener)

    def report_fault(self, fault: str, detail: str) -> None:
        """Sends a fault event to every listener; a failing listener is logged, not raised."""
        event = {"kind": "fault", "device": self.name, "fault": fault, "detail": detail}
        for listener in list(self.__dict__.get("_fault_listeners", ())):
            try:
                listener(event)
            except Exception:
                log.exception("fault listener failed on %r", event)


def check_config(config: Mapping[str, Any]) -> list[tuple[str, str]]:
    """Problems of the ``real:`` section as ``(dotted key, message)``, without any I/O.

    For the engine's config validation (``validate``), so a typo in hardware.yaml is reported
    before anything connects. Empty when the config does not use the real backend.
    """
    if config.get("backend") != "real":
        return []
    try:
        build_devices(config, now=lambda: 0.0)
    except DeviceConfigError as exc:
        return [(exc.key, exc.message)]
    return []


def build_devices(config: Mapping[str, Any], *, now: Callable[[], float]) -> Devices:
    """Builds the real drivers from ``config["real"]`` (no I/O: ``connect()`` opens links)."""
    from drivers.gelsight_camera.driver import GelSightMini
    from drivers.maestro.driver import MaestroFingers
    from drivers.ur5e.driver import UR5eArm
    from drivers.wsg.driver import WsgGripper

    real = ConfigSection(config.get("real"), "real")
    real.reject_unknown(("arm", "gripper", "fingers", "tactile"))
    arm = UR5eArm.from_config(real.section("arm").mapping, now=now, key=real.key("arm"))
    gripper = WsgGripper.from_config(real.section("gripper").mapping, now=now,
                                     key=real.key("gripper"))
    fingers = MaestroFingers.from_config(real.section("fingers").mapping, now=now,
                                         key=real.key("fingers"))
    tactile = GelSightMini.from_config(real.section("tactile").mapping, now=now,
                                       key=real.key("tactile"))
    drivers = (arm, gripper, fingers, tactile)

    def subscribe(listener: EventListener) -> None:
        for driver in drivers:
            driver.add_fault_listener(listener)

    return Devices(arm=arm, gripper=gripper, fingers=fingers, tactile=tactile, step=None,
                   subscribe=subscribe)
