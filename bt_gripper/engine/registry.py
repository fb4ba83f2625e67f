"""The skill registry: catalogue names, manifests and parameter checking.

A skill class registers under its catalogue name with a :class:`Manifest` (parameters with
type, unit, default, range; blackboard inputs and outputs). The manifest is the one source of
truth for load-time validation, the ``skills`` listing, the JSON Schema and the docs.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .skill import Skill

PARAM_TYPES = ("number", "integer", "boolean", "string", "pose", "list")


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


REQUIRED: Any = _Required()


@dataclass(frozen=True)
class Param:
    """One skill parameter: its type, unit, default and allowed range.

    ``type`` is one of :data:`PARAM_TYPES`. A ``pose`` is a named pose of the config or a list
    ``[x_mm, y_mm, z_mm, rx_deg, ry_deg, rz_deg]``. ``default=REQUIRED`` makes it required.
    """

    type: str
    description: str
    default: Any = None
    unit: str | None = None
    minimum: float | None = None
    maximum: float | None = None
    exclusive_minimum: float | None = None
    exclusive_maximum: float | None = None
    choices: tuple[Any, ...] | None = None
    nullable: bool = False

    def __post_init__(self) -> None:
        if self.type not in PARAM_TYPES:
            raise ValueError(f"unknown parameter type '{self.type}' (one of {PARAM_TYPES})")
        if not self.required and self.default is not None and check_value(self, self.default):
            raise ValueError(
                f"default {self.default!r} fails its own check: {check_value(self, self.default)}"
            )

    @property
    def required(self) -> bool:
        return self.default is REQUIRED

    def describe_range(self) -> str:
        """The allowed values in words, e.g. ``> 0``, ``in [0, 30]``, ``one of x, y``."""
        if self.choices is not None:
            return "one of " + ", ".join(str(c) for c in self.choices)
        lo = self.minimum if self.minimum is not None else self.exclusive_minimum
        hi = self.maximum if self.maximum is not None else self.exclusive_maximum
        if lo is not None and hi is not None:
            left = "[" if self.minimum is not None else "("
            right = "]" if self.maximum is not None else ")"
            return f"in {left}{_num(lo)}, {_num(hi)}{right}"
        if lo is not None:
            return f"{'>=' if self.minimum is not None else '>'} {_num(lo)}"
        if hi is not None:
            return f"{'<=' if self.maximum is not None else '<'} {_num(hi)}"
        return ""


@dataclass(frozen=True)
class Port:
    """A blackboard entry a skill reads (input) or writes (output), under its default key."""

    key: str
    description: str


@dataclass(frozen=True)
class Manifest:
    """What a skill is, takes, reads and writes."""

    name: str
    description: str
    params: dict[str, Param] = field(default_factory=dict)
    inputs: dict[str, Port] = field(default_factory=dict)
    outputs: dict[str, Port] = field(default_factory=dict)


def _num(x: float) -> str:
    return str(int(x)) if float(x).is_integer() else f"{x:g}"


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _got(v: Any) -> str:
    return f"'{v}'" if isinstance(v, str) else repr(v)


def check_value(param: Param, value: Any, poses: Iterable[str] | None = None) -> str | None:
    """Why ``value`` is not acceptable for ``param`` (None when it is).

    Args:
        param: the manifest entry.
        value: the resolved value.
        poses: names of the configured poses, to check named poses (None skips that check).
    """
    if value is None and param.nullable:
        return None
    kind = param.type
    expected = {
        "number": "a number",
        "integer": "an integer",
        "boolean": "true or false",
        "string": "a string",
        "list": "a list",
    }.get(kind, "")
    if kind == "number":
        ok = _is_number(value)
    elif kind == "integer":
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif kind == "boolean":
        ok = isinstance(value, bool)
    elif kind == "string":
        ok = isinstance(value, str)
    elif kind == "list":
        ok = isinstance(value, list)
    else:  # pose
        if isinstance(value, str):
            names = sorted(poses) if poses is not None else None
            if names is not None and value not in names:
                return f"unknown pose '{value}'{did_you_mean(value, names)}" + (
                    f" (configured poses: {', '.join(names)})" if names else " (no poses configured)"
                )
            return None
        if isinstance(value, list) and len(value) == 6 and all(_is_number(v) for v in value):
            return None
        return f"expected a pose name or [x_mm, y_mm, z_mm, rx_deg, ry_deg, rz_deg], got {_got(value)}"
    rng = param.describe_range()
    if not ok:
        return f"expected {expected}{' ' + rng if rng and kind != 'string' else ''}, got {_got(value)}"
    if param.choices is not None and value not in param.choices:
        return f"expected {rng}, got {_got(value)}"
    if kind in ("number", "integer") and not _in_range(param, value):
        return f"expected {expected} {rng}, got {_got(value)}"
    return None


def _in_range(p: Param, v: float) -> bool:
    return not (
        (p.minimum is not None and v < p.minimum)
        or (p.maximum is not None and v > p.maximum)
        or (p.exclusive_minimum is not None and v <= p.exclusive_minimum)
        or (p.exclusive_maximum is not None and v >= p.exclusive_maximum)
    )


def did_you_mean(word: str, candidates: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the closest candidate, or an empty string."""
    close = difflib.get_close_matches(word, list(candidates), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


class SkillRegistry:
    """Skill classes by catalogue name; a duplicate name is an error."""

    def __init__(self) -> None:
        self._skills: dict[str, type[Skill]] = {}

    def register(self, cls: type[Skill]) -> type[Skill]:
        """Register ``cls`` under ``cls.MANIFEST.name``; usable as a class decorator."""
        manifest = getattr(cls, "MANIFEST", None)
        if not isinstance(manifest, Manifest):
            raise TypeError(f"{cls.__name__} has no MANIFEST (a bt_gripper.engine.registry.Manifest)")
        if manifest.name in self._skills:
            raise ValueError(
                f"skill '{manifest.name}' is already registered "
                f"(by {self._skills[manifest.name].__qualname__})"
            )
        self._skills[manifest.name] = cls
        return cls

    def get(self, name: str) -> type[Skill] | None:
        return self._skills.get(name)

    def names(self) -> list[str]:
        return sorted(self._skills)

    def manifests(self) -> Iterator[Manifest]:
        for name in self.names():
            yield self._skills[name].MANIFEST

    def __contains__(self, name: object) -> bool:
        return name in self._skills

    def __len__(self) -> int:
        return len(self._skills)


#: The registry the built-in skills (``skills/``) register into.
SKILLS = SkillRegistry()


def register(cls: type[Skill]) -> type[Skill]:
    """Class decorator: register a built-in skill in :data:`SKILLS`."""
    return SKILLS.register(cls)


def builtin_registry() -> SkillRegistry:
    """:data:`SKILLS` with every module of the ``skills`` package imported."""
    import importlib
    import pkgutil

    import skills

    for info in pkgutil.iter_modules(skills.__path__):
        if not info.name.startswith("_"):
            importlib.import_module(f"skills.{info.name}")
    return SKILLS


def format_manifest(m: Manifest, *, width: int = 100) -> list[str]:
    """Lines of text describing one skill for the ``skills`` listing."""
    lines = [f"{m.name}: {m.description}"]
    for pname, p in m.params.items():
        bits = [p.type + (f" [{p.unit}]" if p.unit else "")]
        rng = p.describe_range()
        if rng:
            bits.append(rng)
        bits.append("required" if p.required else f"default {p.default!r}")
        lines.append(f"    {pname}: {', '.join(bits)} - {p.description}")
    for title, ports in (("reads", m.inputs), ("writes", m.outputs)):
        for pname, port in ports.items():
            lines.append(f"    {title} {port.key} ({pname}) - {port.description}")
    return lines
