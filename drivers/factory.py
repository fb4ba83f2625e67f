"""Backend factory: ``backend: sim | real`` in the config builds the :class:`Robot`.

:class:`RobotSettings` are the sections of the configuration the device layer reads (backend,
seed, limits, poses, faults, the simulated cell, the object catalogue and the rice, the real
devices), checked together, with what the backend in use refuses across them. A backend is a
module with ``build_devices(settings, *, now) -> drivers.base.Devices``; the table maps names
to module paths and imports a backend only when it is chosen, so the simulated cell never
imports device libraries and the real drivers may be absent. The raw devices are wrapped in the
one safety layer (:mod:`drivers.safety`) before anyone sees them.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from types import ModuleType
from typing import Annotated, Any, Self

from pydantic import AfterValidator, WithJsonSchema, model_validator

from bt_gripper.fields import did_you_mean
from bt_gripper.sections import Field, Integer, Later, Section, Words, refuse, shown
from drivers.base import ConfigFieldError, Devices, Robot
from drivers.safety import PoseList, SafeTactile, SafetyLatch, SafetyLimits, guard_devices
from drivers.sim.config import SimSection, sim_problems
from drivers.sim.faults import FaultSpec
from drivers.sim.objects.catalogue import MediaSpec, ObjectSpec

_BACKENDS: dict[str, str] = {"sim": "drivers.sim", "real": "drivers.real"}


def _known_backend(name: Any) -> str:
    if not isinstance(name, str) or name not in _BACKENDS:
        hint = did_you_mean(name, _BACKENDS) if isinstance(name, str) else ""
        raise ValueError(f"expected one of {', '.join(_BACKENDS)}, got {shown(name)}{hint}")
    return name


Backend = Annotated[Any, AfterValidator(_known_backend), WithJsonSchema({"enum": list(_BACKENDS)}),
                    Words("one of " + ", ".join(_BACKENDS))]


def _real_settings() -> type[Section]:
    from drivers.real import RealSettings  # the four drivers' sections: only when a config has them

    return RealSettings


class RobotSettings(Section):
    """The sections of the configuration the device layer reads."""

    UNKNOWN = "unknown config section"

    backend: Backend = Field(description="`sim` (the simulated cell) or `real` (the devices under "
                             "`real:`)")
    seed: Integer = Field(ge=0, description="seeds everything random in the simulated cell: "
                          "sensor noise, object placement, random faults")
    limits: SafetyLimits = Field(description="every device command is checked against these "
                                 "before any driver sees it; a command outside them is refused, "
                                 "never clamped")
    poses: dict[str, PoseList] = Field(description="named poses [x_mm, y_mm, z_mm, rx_deg, ry_deg, "
                                       "rz_deg]: UR base frame, TCP at the fingertips' centre, "
                                       "orientation a rotation vector in degrees")
    faults: list[FaultSpec] = Field(description="faults to inject in the simulated cell; "
                                    "`--fault KIND@SECONDS` or `KIND~PROBABILITY_PER_S` adds to it")
    sim: SimSection = Field(description="the simulated cell (`backend: sim`)")
    objects: dict[str, ObjectSpec] = Field(description="the object catalogue of the singulation "
                                           "task (configs/objects.yaml), by name")
    media: MediaSpec = Field(description="the rice in the bin")
    real: Annotated[Any, Later(_real_settings), WithJsonSchema({"type": "object"})] = Field(
        None, description="the real devices (`backend: real`; configs/hardware.yaml)")

    @model_validator(mode="after")
    def _across_sections(self) -> Self:
        found = self.limits.pose_problems(self.poses)
        if self.backend == "sim":
            found += sim_problems(self)
        elif self.backend == "real" and self.real is None:
            found.append(("real", "backend: real needs the real: section (see configs/hardware.yaml)"))
        refuse(found)
        return self

    @classmethod
    def of(cls, config: Any) -> RobotSettings:
        """``config`` if it is checked settings already, else the device layer's sections of
        the plain config mapping ``config``, checked (ConfigFieldError at the first bad key)."""
        if isinstance(config, RobotSettings):
            return config
        return cls.parse({k: v for k, v in config.items() if k in cls.model_fields})


def backends() -> list[str]:
    """Names of the registered backends."""
    return sorted(_BACKENDS)


def load_backend(name: str) -> ModuleType:
    """Imports backend ``name``; raises ConfigFieldError (key ``backend``) if it cannot."""
    if name not in _BACKENDS:
        raise ConfigFieldError("backend", f"unknown backend {name!r}; known backends: "
                                           f"{', '.join(backends())}")
    path = _BACKENDS[name]
    try:
        module = importlib.import_module(path)
    except ModuleNotFoundError as exc:
        if exc.name is not None and (path == exc.name or path.startswith(f"{exc.name}.")):
            raise ConfigFieldError("backend", f"backend {name!r} is not available: module "
                                               f"{path} does not exist") from exc
        raise ConfigFieldError("backend", f"backend {name!r} ({path}) cannot be loaded: "
                                           f"{exc}") from exc
    except ImportError as exc:
        raise ConfigFieldError("backend", f"backend {name!r} ({path}) cannot be loaded: "
                                           f"{exc}") from exc
    if not callable(getattr(module, "build_devices", None)):
        raise ConfigFieldError("backend", f"backend {name!r} ({path}) has no "
                                           f"build_devices(config, *, now)")
    return module


def make_robot(settings: RobotSettings | Mapping[str, Any], *, now: Callable[[], float]) -> Robot:
    """Builds the configured backend's devices behind the safety layer, not yet connected.

    ``settings`` are checked already (a plain config mapping is checked here, raising
    ConfigFieldError at the first bad key).
    """
    settings = RobotSettings.of(settings)
    module = load_backend(settings.backend)
    devices = module.build_devices(settings, now=now)
    if not isinstance(devices, Devices):
        raise TypeError(f"{module.__name__}.build_devices returned {type(devices).__name__}, "
                        f"expected drivers.base.Devices")

    def emit(event: dict[str, Any]) -> None:
        robot.emit(event)

    latch = SafetyLatch(emit)
    arm, gripper, fingers = guard_devices(devices.arm, devices.gripper, devices.fingers,
                                          settings.limits, emit, latch=latch,
                                          now=devices.clock or now)
    robot = Robot(arm, gripper, fingers, SafeTactile(devices.tactile, latch),
                  step=devices.step, sim_world=devices.sim_world, latch=latch)
    if devices.subscribe is not None:
        devices.subscribe(robot.emit)
    return robot
