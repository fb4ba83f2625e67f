"""Typed configuration fields and the device error base: a leaf module that imports nothing of ours.

Every layer (engine, skills, control, perception, drivers) reads its configuration through
:class:`FieldReader` and reports a bad value as :class:`ConfigFieldError`, located by its dotted
key; every device fault is a :class:`DeviceError`, so no layer matches exception names as text.

The MPC, rub-law and perception parameters are parsed from plain nested dicts (loaded from
YAML) into frozen dataclasses. :class:`FieldReader` checks each value's type and range and raises
:class:`bt_gripper.errors.ConfigFieldError` with the full dotted key (``mpc.limits.speed_mm_s``)
and the offending value, so the engine can point at the YAML line. Missing keys take the
documented default; unknown keys are refused (a misspelt key must not silently keep a default).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any


class ConfigFieldError(ValueError):
    """A configuration value is missing or wrong.

    Args:
        key: dotted path from the config root, e.g. ``mpc.horizon``.
        message: what is wrong, with the value, e.g. ``expected an int >= 1, got 0``.
    """

    def __init__(self, key: str, message: str) -> None:
        self.key = key
        self.message = message
        super().__init__(f"{key}: {message}")


class DeviceError(Exception):
    """A device could not do what it was asked; ``device`` names it (e.g. ``"gripper"``).

    A device fault ends a run (exit status 3): no tree branch may drive a device after it.
    """

    def __init__(self, device: str, message: str) -> None:
        self.device = device
        self.message = message
        super().__init__(f"{device}: {message}")


class FieldReader:
    """Reads the fields of one mapping; call :meth:`finish` after the last field."""

    def __init__(self, mapping: Mapping[str, Any] | None, prefix: str) -> None:
        if mapping is None:
            mapping = {}
        if not isinstance(mapping, Mapping):
            raise ConfigFieldError(prefix, f"expected a mapping, got {mapping!r}")
        self._mapping = mapping
        self._prefix = prefix
        self._seen: set[str] = set()

    def key(self, name: str) -> str:
        """The dotted path of field ``name``."""
        return f"{self._prefix}.{name}" if self._prefix else name

    def _raw(self, name: str) -> Any:
        self._seen.add(name)
        return self._mapping.get(name)

    def number(
        self,
        name: str,
        default: float,
        *,
        gt: float | None = None,
        ge: float | None = None,
        le: float | None = None,
        lt: float | None = None,
    ) -> float:
        """A finite real number within the given bounds."""
        value = self._raw(name)
        if value is None:
            return float(default)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigFieldError(self.key(name), f"expected a number, got {value!r}")
        result = float(value)
        if not math.isfinite(result):
            raise ConfigFieldError(self.key(name), f"expected a finite number, got {value!r}")
        self._check_range(name, result, gt=gt, ge=ge, le=le, lt=lt)
        return result

    def integer(self, name: str, default: int, *, ge: int | None = None, le: int | None = None) -> int:
        """An integer within the given bounds."""
        value = self._raw(name)
        if value is None:
            return int(default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigFieldError(self.key(name), f"expected an integer, got {value!r}")
        self._check_range(name, value, ge=ge, le=le)
        return int(value)

    def odd_integer(self, name: str, default: int, *, ge: int = 1, le: int | None = None) -> int:
        """An odd integer (a kernel size) within the given bounds."""
        value = self.integer(name, default, ge=ge, le=le)
        if value % 2 == 0:
            raise ConfigFieldError(self.key(name), f"expected an odd integer, got {value}")
        return value

    def boolean(self, name: str, default: bool) -> bool:
        """A YAML boolean."""
        value = self._raw(name)
        if value is None:
            return default
        if not isinstance(value, bool):
            raise ConfigFieldError(self.key(name), f"expected true or false, got {value!r}")
        return value

    def interval(self, name: str, default: tuple[float, float]) -> tuple[float, float]:
        """A ``[low, high]`` pair of finite numbers with low < high."""
        value = self._raw(name)
        if value is None:
            return (float(default[0]), float(default[1]))
        if (
            not isinstance(value, (list, tuple))
            or len(value) != 2
            or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value)
            or not all(math.isfinite(float(v)) for v in value)
        ):
            raise ConfigFieldError(self.key(name), f"expected [low, high] numbers, got {value!r}")
        low, high = float(value[0]), float(value[1])
        if not low < high:
            raise ConfigFieldError(self.key(name), f"expected low < high, got {value!r}")
        return (low, high)

    def section(self, name: str) -> FieldReader:
        """A reader for the nested mapping ``name`` (empty when absent)."""
        return FieldReader(self._raw(name), self.key(name))

    def fail(self, name: str, message: str) -> ConfigFieldError:
        """An error located at field ``name`` (for checks across fields)."""
        return ConfigFieldError(self.key(name), message)

    def finish(self) -> None:
        """Refuse keys that no field read (typos would otherwise keep a default silently)."""
        unknown = sorted(str(k) for k in self._mapping if k not in self._seen)
        if unknown:
            known = ", ".join(sorted(self._seen))
            raise ConfigFieldError(self.key(unknown[0]), f"unknown key; expected one of: {known}")

    def _check_range(
        self,
        name: str,
        value: float,
        *,
        gt: float | None = None,
        ge: float | None = None,
        le: float | None = None,
        lt: float | None = None,
    ) -> None:
        checks = (
            (gt, lambda b: value > b, ">"),
            (ge, lambda b: value >= b, ">="),
            (le, lambda b: value <= b, "<="),
            (lt, lambda b: value < b, "<"),
        )
        for bound, ok, symbol in checks:
            if bound is not None and not ok(bound):
                raise ConfigFieldError(self.key(name), f"expected a value {symbol} {bound:g}, got {value:g}")
