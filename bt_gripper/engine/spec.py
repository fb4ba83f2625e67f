"""The node model: what every node kind of the tree language declares about itself.

As in BehaviorTree.CPP, where each node class declares its ``providedPorts`` and the factory
keeps a ``TreeNodeManifest`` per registered ID, every node class here, a built-in composite,
decorator or leaf (:mod:`.nodes`) or a skill (:mod:`.skill`), carries a :class:`Manifest`: its
name, category, description, parameters as :class:`Field` declarations (type, unit, range,
default, whether a ``{bb.key}`` reference is allowed, the safety limit that bounds it), its
blackboard ports, its config settings and the shape of its children. The registry
(:mod:`.registry`) lists the classes; the loader, the JSON Schema, the ``skills`` listing,
``docs/skills.md`` and the BT.CPP export are all made from these manifests.

:func:`check_field` is the one value check: the loader applies it at load, nodes apply it at
start to values read from the blackboard (:meth:`Manifest.check_at_start`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from ..fields import describe_range, did_you_mean, number_text

FIELD_TYPES = ("number", "integer", "boolean", "string", "pose", "list", "key", "any")
#: a condition is a leaf that tests and never acts (BT.CPP's ConditionNode)
CATEGORIES = ("composite", "decorator", "condition", "leaf")
#: children shapes: a list of nodes, one child, a condition and a child, none
CHILDREN_SHAPES = ("list", "one", "guard", "none")
FLOWS = ("sequence", "selector", "parallel", "pass", "unsure", "leaf")

BB_KEY_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")
#: integers beyond this are refused: no count, index or duration of a tree needs more
MAX_INT = 2**63 - 1


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


REQUIRED: Any = _Required()


@dataclass(frozen=True)
class Field:
    """One parameter of a node kind.

    Args:
        type: one of :data:`FIELD_TYPES`. A ``pose`` is a named pose of the config or a list
            ``[x_mm, y_mm, z_mm, rx_deg, ry_deg, rz_deg]``; a ``key`` is a blackboard dot path;
            ``any`` takes every value.
        description: one line for the docs and the schema.
        default: the value when the field is not given; :data:`REQUIRED` makes it required.
        unit: e.g. ``mm``, ``s``, ``px``.
        minimum, maximum, exclusive_minimum, exclusive_maximum: the allowed range of numbers.
        choices: the allowed values.
        nullable: ``null`` is allowed too.
        refs: whether a ``"{bb.key}"`` reference (read when the node starts) is allowed.
        also: literal values allowed besides the type (``repeat.times: forever``).
        limit: the key under ``limits:`` of the configuration that bounds the value (the safety
            layer refuses a command beyond it): there, a number is the largest value allowed,
            ``[low, high]`` the range, and for a pose a mapping of ``x``, ``y``, ``z`` ranges
            the box its position must lie in. ``validate`` checks literal values against it.
    """

    type: str
    description: str = ""
    default: Any = None
    unit: str | None = None
    minimum: float | None = None
    maximum: float | None = None
    exclusive_minimum: float | None = None
    exclusive_maximum: float | None = None
    choices: tuple[Any, ...] | None = None
    nullable: bool = False
    refs: bool = True
    also: tuple[Any, ...] = ()
    limit: str | None = None

    def __post_init__(self) -> None:
        if self.type not in FIELD_TYPES:
            raise ValueError(f"unknown parameter type '{self.type}' (one of {FIELD_TYPES})")
        if not self.required and self.default is not None:
            why = check_field(self, self.default)
            if why:
                raise ValueError(f"default {self.default!r} fails its own check: {why}")

    @property
    def required(self) -> bool:
        return self.default is REQUIRED

    def allowed(self) -> str:
        """The allowed values in words, e.g. ``> 0``, ``in [0, 30]``, ``one of x, y``."""
        if self.choices is not None:
            return "one of " + ", ".join(str(c) for c in self.choices)
        return describe_range(gt=self.exclusive_minimum, ge=self.minimum, le=self.maximum,
                              lt=self.exclusive_maximum)

    def describe(self) -> str:
        """Type, unit, range and default in words (the ``skills`` listing, the docs)."""
        bits = [self.type + (f" [{self.unit}]" if self.unit else "")]
        rng = self.allowed()
        if rng:
            bits.append(rng + (" or " + ", ".join(map(str, self.also)) if self.also else ""))
        elif self.also:
            bits.append("or " + ", ".join(map(str, self.also)))
        bits.append("required" if self.required else f"default {_show_default(self.default)}")
        if not self.refs:
            bits.append("no {key} references")
        if self.limit:
            bits.append(f"within limits.{self.limit}")
        return ", ".join(bits)


def _show_default(v: Any) -> str:
    return repr(v) if not isinstance(v, str) else f"'{v}'"


def is_number(v: Any) -> bool:
    """A real, finite number (not a bool, not NaN or infinity)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def describe_value(v: Any) -> str:
    """A value as an error message names it (long strings and huge integers shortened)."""
    if isinstance(v, dict):
        return "a mapping"
    if isinstance(v, list):
        return "a list"
    if v is None:
        return "nothing"
    if isinstance(v, int) and not isinstance(v, bool) and abs(v) > MAX_INT:
        return f"a {len(str(abs(v)))}-digit number"
    if isinstance(v, str):
        return f"'{v}'" if len(v) <= 60 else f"'{v[:57]}...'"
    return repr(v)


_EXPECTED = {
    "number": "a number",
    "integer": "an integer",
    "boolean": "true or false",
    "string": "a string",
    "list": "a list",
    "key": "a blackboard key like a.b_c",
}


def _finite_problem(v: Any) -> bool:
    return isinstance(v, float) and not math.isfinite(v)


def check_field(f: Field, value: Any, poses: Iterable[str] | None = None) -> str | None:
    """Why ``value`` is not acceptable for ``f`` (None when it is).

    The value is resolved: no ``$params``/``$config`` and no references. Non-finite numbers
    (NaN, infinity) are refused wherever a number is meant, also inside lists and poses.

    Args:
        f: the field.
        value: the value.
        poses: names of the configured poses, to check named poses (None skips that check).
    """
    if value is None and f.nullable:
        return None
    if f.also and value in f.also and not isinstance(value, bool):
        return None
    kind = f.type
    if kind == "any":
        return None
    if kind == "pose":
        if isinstance(value, str):
            names = sorted(poses) if poses is not None else None
            if names is not None and value not in names:
                return f"unknown pose '{value}'{did_you_mean(value, names)}" + (
                    f" (configured poses: {', '.join(names)})" if names else " (no poses configured)"
                )
            return None
        if isinstance(value, list) and len(value) == 6 and all(is_number(v) for v in value):
            return None
        pose = "[x_mm, y_mm, z_mm, rx_deg, ry_deg, rz_deg]"
        return f"expected a pose name or {pose}, got {describe_value(value)}"
    rng = f.allowed()
    expected = _EXPECTED[kind]
    if f.also:  # `an integer >= 1 or forever`: the range belongs to the type's words
        expected = " ".join(x for x in (expected, rng, "or " + ", ".join(map(str, f.also))) if x)
        rng = ""
    typed = f"{expected} {rng}" if rng and kind in ("number", "integer") else expected
    if kind == "number":
        if _finite_problem(value):
            return f"expected a finite number{' ' + rng if rng else ''}, got {value!r}"
        ok = is_number(value) and abs(value) <= MAX_INT
    elif kind == "integer":
        ok = isinstance(value, int) and not isinstance(value, bool) and abs(value) <= MAX_INT
    elif kind == "boolean":
        ok = isinstance(value, bool)
    elif kind == "string":
        ok = isinstance(value, str)
    elif kind == "key":
        ok = isinstance(value, str) and bool(BB_KEY_RE.match(value))
    else:  # list
        ok = isinstance(value, list)
        if ok and _has_non_finite(value):
            return f"expected a list of finite values, got {describe_value(value)}"
    if not ok:
        return f"expected {typed}, got {describe_value(value)}"
    if f.choices is not None and value not in f.choices:
        return f"expected {rng}, got {describe_value(value)}"
    if kind in ("number", "integer") and not _in_range(f, value):
        unit = f" {f.unit}" if f.unit else ""
        return f"expected {typed}{unit}, got {describe_value(value)}"
    return None


def _has_non_finite(v: Any) -> bool:
    if isinstance(v, float):
        return not math.isfinite(v)
    if isinstance(v, list):
        return any(_has_non_finite(x) for x in v)
    if isinstance(v, dict):
        return any(_has_non_finite(x) for x in v.values())
    return False


def _in_range(f: Field, v: float) -> bool:
    return not (
        (f.minimum is not None and v < f.minimum)
        or (f.maximum is not None and v > f.maximum)
        or (f.exclusive_minimum is not None and v <= f.exclusive_minimum)
        or (f.exclusive_maximum is not None and v >= f.exclusive_maximum)
    )


# -- the configured safety limits ------------------------------------------------------------------
def _limit_value(limits: Any, key: str) -> Any:
    """The value at dotted ``key`` of ``limits`` (a mapping or an object with attributes), or None."""
    cur = limits
    for part in key.split("."):
        cur = cur.get(part) if isinstance(cur, Mapping) else getattr(cur, part, None)
        if cur is None:
            return None
    return cur


def _interval(v: Any) -> tuple[float, float] | None:
    if isinstance(v, (list, tuple)) and len(v) == 2 and all(is_number(x) for x in v) and v[0] <= v[1]:
        return float(v[0]), float(v[1])
    return None


def check_limit(f: Field, value: Any, limits: Any) -> str | None:
    """Why ``value`` (already acceptable for ``f``) lies beyond the safety limit ``f.limit`` of
    the configuration's ``limits`` (None when it does not, when ``f`` has no limit, or when the
    limit is not configured as a number or a range: the configuration check reports that)."""
    if f.limit is None or limits is None or value is None:
        return None
    bound = _limit_value(limits, f.limit)
    key = f"limits.{f.limit}"
    unit = f" {f.unit}" if f.unit else ""
    if f.type == "pose":
        if not isinstance(value, list) or bound is None:
            return None  # a named pose: the configuration's poses are checked against the box
        for axis, v in zip("xyz", value, strict=False):
            box = _interval(_limit_value(bound, axis))
            if box is not None and not box[0] <= v <= box[1]:
                return (
                    f"expected {axis}_mm in [{number_text(box[0])}, {number_text(box[1])}] ({key}.{axis}), "
                    f"got {describe_value(v)}"
                )
        return None
    if not is_number(value):
        return None
    if is_number(bound) and value > bound:
        return f"expected at most {number_text(bound)}{unit} ({key}), got {describe_value(value)}"
    rng = _interval(bound)
    if rng is not None and not rng[0] <= value <= rng[1]:
        lo, hi = number_text(rng[0]), number_text(rng[1])
        return f"expected a number in [{lo}, {hi}]{unit} ({key}), got {describe_value(value)}"
    return None


# -- the manifest of a node kind -------------------------------------------------------------------
@dataclass(frozen=True)
class Port:
    """A blackboard entry a skill reads (input) or writes (output), under its default key.

    ``required`` (inputs): the skill cannot run without it, so ``validate`` checks that the
    tree writes it before the skill runs. An input the skill reads with a default, or only
    after ``has()``, is ``required=False``.
    """

    key: str
    description: str
    required: bool = True


@dataclass(frozen=True)
class Manifest:
    """What one node kind is, takes, reads and writes (BT.CPP's ``TreeNodeManifest``).

    Attributes:
        name: the kind key in YAML (``sequence``), or the catalogue name of a skill.
        description: one line for the docs.
        params: its parameters: the keys of a built-in's mapping beside its children, a
            skill's ``with:``.
        inputs, outputs: the blackboard entries a skill reads and writes.
        settings: keys under ``skills.<name>.`` of the configuration that the skill reads;
            ``shared_settings`` keys directly under ``skills.`` that several skills read.
        category: ``composite``, ``decorator`` or ``leaf``.
        children: the shape of its children (:data:`CHILDREN_SHAPES`).
        flow: how the children's blackboard writes reach later nodes, for the dataflow check:
            ``sequence`` (in order, each after the previous succeeded), ``selector`` (each after
            the previous failed), ``parallel`` (unordered), ``pass`` (the child's success is the
            node's), ``unsure`` (the node may succeed without its child succeeding), ``leaf``.
        one_of: exactly one of these parameters must be given (``check``'s operators).
        writes: the parameter that names a blackboard key the node writes (``set.key``).
        alias_of: the kind this one is another spelling of (``fallback``).
    """

    name: str
    description: str
    params: dict[str, Field] = field(default_factory=dict)
    inputs: dict[str, Port] = field(default_factory=dict)
    outputs: dict[str, Port] = field(default_factory=dict)
    settings: dict[str, Field] = field(default_factory=dict)
    shared_settings: dict[str, Field] = field(default_factory=dict)
    category: str = "leaf"
    children: str = "none"
    flow: str = "leaf"
    one_of: tuple[str, ...] = ()
    writes: str | None = None
    alias_of: str | None = None

    def __post_init__(self) -> None:
        if self.category not in CATEGORIES:
            raise ValueError(f"{self.name}: unknown category '{self.category}'")
        if self.flow not in FLOWS:
            raise ValueError(f"{self.name}: unknown flow '{self.flow}'")
        if self.children not in CHILDREN_SHAPES:
            raise ValueError(f"{self.name}: unknown children shape '{self.children}'")

    def allowed_keys(self) -> tuple[str, ...]:
        """The keys of this kind's body mapping (structural keys included)."""
        structural = {"list": ("children",), "one": ("child",), "guard": ("condition", "child")}
        return ("name", *structural.get(self.children, ()), *self.params)

    def defaults(self) -> dict[str, Any]:
        return {n: f.default for n, f in self.params.items() if not f.required}

    def check_at_start(
        self, param: str, value: Any, poses: Iterable[str] | None = None, source: Any = None
    ) -> None:
        """Raise ``ValueError("name.param: why (read from {key})")`` when a value read at node
        start from the ``{key}`` reference ``source`` is unacceptable: the same check as at
        load, NaN and infinity included."""
        why = check_field(self.params[param], value, poses)
        if why:
            read = f" (read from {source})" if source is not None else ""
            raise ValueError(f"{self.name}.{param}: {why}{read}")
