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
from collections.abc import Mapping, Sequence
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


REQUIRED: Any = object()
"""The default of a field that must be given."""

KEYS_READ: set[str] = set()
"""Every dotted key a :class:`FieldReader` has been asked for in this process (given or not):
the documentation test checks that each one is in docs/configuration.md."""


def describe_range(
    *, gt: float | None = None, ge: float | None = None, le: float | None = None, lt: float | None = None
) -> str:
    """The bounds in words: ``> 0``, ``<= 30``, ``in (0, 1000]``, or an empty string."""
    lo, lo_open = (gt, True) if gt is not None else (ge, False)
    hi, hi_open = (lt, True) if lt is not None else (le, False)
    if lo is not None and hi is not None:
        return f"in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    if lo is not None:
        return f"{'>' if lo_open else '>='} {lo:g}"
    if hi is not None:
        return f"{'<' if hi_open else '<='} {hi:g}"
    return ""


def check_number(
    value: Any,
    key: str,
    *,
    gt: float | None = None,
    ge: float | None = None,
    le: float | None = None,
    lt: float | None = None,
    integer: bool = False,
) -> float:
    """``value`` as a finite number within the bounds (an int if ``integer``); else raises.

    Raises:
        ConfigFieldError: at ``key``, naming the expected kind, the bound and the value.
    """
    kind = "an integer" if integer else "a number"
    bounds = describe_range(gt=gt, ge=ge, le=le, lt=lt)
    expected = f"{kind} {bounds}" if bounds else kind
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or (integer and not float(value).is_integer())
    ):
        raise ConfigFieldError(key, f"expected {expected}, got {value!r}")
    if not math.isfinite(value):
        raise ConfigFieldError(key, f"expected a finite number, got {value!r}")
    ok = (
        (gt is None or value > gt)
        and (ge is None or value >= ge)
        and (le is None or value <= le)
        and (lt is None or value < lt)
    )
    if not ok:
        raise ConfigFieldError(key, f"expected {expected}, got {value!r}")
    return int(value) if integer else float(value)


class FieldReader:
    """Reads the fields of one mapping of the configuration, every error located by dotted key.

    ``FieldReader(config["limits"], "limits").child("gripper").number("max_speed_mm_s", gt=0)``
    returns the number or raises ``ConfigFieldError("limits.gripper.max_speed_mm_s", ...)``. A
    missing (or null) field takes its default; a field without one is required. Call
    :meth:`finish` after the last field: keys that no field read are refused, so that a misspelt
    key never silently keeps a default.
    """

    def __init__(self, mapping: Mapping[str, Any] | None, prefix: str) -> None:
        if mapping is None:
            mapping = {}
        if not isinstance(mapping, Mapping):
            raise ConfigFieldError(prefix or "<root>", f"expected a mapping, got {mapping!r}")
        self.mapping = mapping
        self.path = prefix
        self._seen: set[str] = set()

    def key(self, name: str) -> str:
        """The dotted path of field ``name``."""
        return f"{self.path}.{name}" if self.path else name

    def has(self, name: str) -> bool:
        """True if ``name`` is given (and marks it as read)."""
        self._seen.add(name)
        KEYS_READ.add(self.key(name))
        return self.mapping.get(name) is not None

    def raw(self, name: str, default: Any = REQUIRED) -> Any:
        """The value of ``name`` as given, or ``default``; raises if required and missing."""
        self._seen.add(name)
        KEYS_READ.add(self.key(name))
        value = self.mapping.get(name)
        if value is None:
            if default is REQUIRED:
                raise ConfigFieldError(self.key(name), "missing required key")
            return default
        return value

    def number(
        self,
        name: str,
        default: Any = REQUIRED,
        *,
        gt: float | None = None,
        ge: float | None = None,
        le: float | None = None,
        lt: float | None = None,
        integer: bool = False,
    ) -> float:
        """A finite number (an int if ``integer``) within the given bounds."""
        value = self.raw(name, default)
        return check_number(value, self.key(name), gt=gt, ge=ge, le=le, lt=lt, integer=integer)

    def integer(
        self, name: str, default: Any = REQUIRED, *, ge: int | None = None, le: int | None = None
    ) -> int:
        """An integer within the given bounds."""
        return int(self.number(name, default, ge=ge, le=le, integer=True))

    def odd_integer(self, name: str, default: Any = REQUIRED, *, ge: int = 1, le: int | None = None) -> int:
        """An odd integer (a kernel size) within the given bounds."""
        value = self.integer(name, default, ge=ge, le=le)
        if value % 2 == 0:
            raise ConfigFieldError(self.key(name), f"expected an odd integer, got {value}")
        return value

    def boolean(self, name: str, default: Any = REQUIRED) -> bool:
        """A YAML boolean."""
        value = self.raw(name, default)
        if not isinstance(value, bool):
            raise ConfigFieldError(self.key(name), f"expected true or false, got {value!r}")
        return value

    def optional_number(self, name: str, **bounds: float) -> float | None:
        """A number within ``bounds`` (``gt``, ``ge``, ``le``, ``lt``), or None if absent or null."""
        return self.number(name, **bounds) if self.has(name) else None  # type: ignore[arg-type]

    def string(self, name: str, default: Any = REQUIRED) -> str:
        """A non-empty string."""
        value = self.raw(name, default)
        if not isinstance(value, str) or not value:
            raise ConfigFieldError(self.key(name), f"expected a non-empty string, got {value!r}")
        return value

    def choice(self, name: str, options: Sequence[str], default: Any = REQUIRED) -> str:
        """One of ``options``."""
        value = self.raw(name, default)
        if value not in options:
            raise ConfigFieldError(self.key(name), f"expected one of {', '.join(options)}, got {value!r}")
        return str(value)

    def numbers(
        self,
        name: str,
        length: int,
        default: Any = REQUIRED,
        *,
        gt: float | None = None,
        ge: float | None = None,
    ) -> tuple[float, ...]:
        """A list of exactly ``length`` finite numbers."""
        value = self.raw(name, default)
        key = self.key(name)
        if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) or len(value) != length:
            raise ConfigFieldError(key, f"expected a list of {length} numbers, got {value!r}")
        return tuple(check_number(v, f"{key}[{i}]", gt=gt, ge=ge) for i, v in enumerate(value))

    def interval(self, name: str, default: Any = REQUIRED, *, strict: bool = False) -> tuple[float, float]:
        """``[low, high]`` with ``low <= high`` (``low < high`` if ``strict``)."""
        low, high = self.numbers(name, 2, default)
        if low > high or (strict and low == high):
            relation = "<" if strict else "<="
            raise ConfigFieldError(
                self.key(name), f"expected [low, high] with low {relation} high, got [{low:g}, {high:g}]"
            )
        return low, high

    def child(self, name: str, *, optional: bool = False) -> FieldReader:
        """A reader for the nested mapping ``name`` (an empty one if ``optional`` and missing)."""
        return FieldReader(self.raw(name, {} if optional else REQUIRED), self.key(name))

    def fail(self, name: str, message: str) -> ConfigFieldError:
        """An error located at field ``name`` (for checks across fields)."""
        return ConfigFieldError(self.key(name), message)

    def reject_unknown(self, allowed: Sequence[str]) -> None:
        """Refuse keys outside ``allowed`` (for a section read in parts by several readers)."""
        known = set(allowed)
        for name in self.mapping:
            if name not in known:
                raise ConfigFieldError(
                    self.key(str(name)), f"unknown key; expected one of {', '.join(sorted(known))}"
                )

    def finish(self) -> None:
        """Refuse keys that no field read (typos would otherwise keep a default silently)."""
        unknown = sorted(str(k) for k in self.mapping if k not in self._seen)
        if unknown:
            known = ", ".join(sorted(self._seen)) or "none"
            raise ConfigFieldError(self.key(unknown[0]), f"unknown key (known keys here: {known})")
