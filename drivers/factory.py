"""Backend factory: ``backend: sim | real | emulated`` in the config builds the :class:`Robot`.

A backend is a module with ``build_devices(settings, *, now) -> drivers.base.Devices``, given
the checked configuration (``bt_gripper.settings.Settings``: the sections each part of the
device layer declares, put together above it); the table maps names to module paths and imports
a backend only when it is chosen, so the simulated cell never imports device libraries and the
real drivers may be absent. The raw devices are wrapped in the one safety layer
(:mod:`drivers.safety`) before anyone sees them.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from types import ModuleType
from typing import Annotated, Any

from pydantic import AfterValidator, WithJsonSchema

from bt_gripper.fields import did_you_mean
from bt_gripper.sections import Words, shown
from drivers.base import ConfigFieldError, Devices, Robot
from drivers.safety import SafeTactile, SafetyLatch, guard_devices

_BACKENDS: dict[str, str] = {"sim": "drivers.sim", "real": "drivers.real",
                             "emulated": "drivers.emulated"}


def _known_backend(name: Any) -> str:
    if not isinstance(name, str) or name not in _BACKENDS:
        hint = did_you_mean(name, _BACKENDS) if isinstance(name, str) else ""
        raise ValueError(f"expected one of {', '.join(_BACKENDS)}, got {shown(name)}{hint}")
    return name


Backend = Annotated[Any, AfterValidator(_known_backend), WithJsonSchema({"enum": list(_BACKENDS)}),
                    Words("one of " + ", ".join(_BACKENDS))]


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


def make_robot(settings: Any, *, now: Callable[[], float]) -> Robot:
    """Builds the configured backend's devices behind the safety layer, not yet connected, from
    the checked configuration (``backend``, ``limits`` and what the backend reads)."""
    module = load_backend(settings.backend)
    devices = module.build_devices(settings, now=now)
    if not isinstance(devices, Devices):
        raise TypeError(f"{module.__name__}.build_devices returned {type(devices).__name__}, "
                        f"expected drivers.base.Devices")

    def emit(event: dict[str, Any]) -> None:
        robot.emit(event)

    def observe(device: str, reading: Any) -> None:
        robot.note_reading(device, reading)

    latch = SafetyLatch(emit)
    arm, gripper, fingers = guard_devices(devices.arm, devices.gripper, devices.fingers,
                                          settings.limits, emit, latch=latch, now=devices.clock or now,
                                          observe=observe)
    robot = Robot(arm, gripper, fingers, SafeTactile(devices.tactile, latch, observe=observe),
                  step=devices.step, sim_world=devices.sim_world, latch=latch)
    if devices.subscribe is not None:
        devices.subscribe(robot.emit)
    return robot
