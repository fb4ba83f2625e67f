"""The node-type spec: every node kind of the tree language as one declarative entry.

As in BehaviorTree.CPP's factory, each kind (a built-in composite, decorator or leaf, and every
registered skill) is a :class:`NodeSpec`: its name, category, parameters as :class:`Field`
declarations (type, unit, range, default, whether a ``{bb.key}`` reference is allowed), the
shape of its children and a builder. The loader walks trees over these entries; the JSON
Schema, the ``skills`` listing and ``docs/skills.md`` are generated from them, so that the
three cannot drift apart.

:func:`check_field` is the one value check: the loader applies it at load, nodes apply it at
start to values read from the blackboard.
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from py_trees import behaviour

if TYPE_CHECKING:
    from .registry import Port, SkillRegistry

FIELD_TYPES = ("number", "integer", "boolean", "string", "pose", "list", "key", "any")
CATEGORIES = ("composite", "decorator", "leaf")
#: children shapes: a list of nodes, one child, a condition and a child, none
CHILDREN_SHAPES = ("list", "one", "guard", "none")
FLOWS = ("sequence", "selector", "parallel", "pass", "unsure", "leaf")

BB_KEY_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")
#: integers beyond this are refused: no count, index or duration of a tree needs more
MAX_INT = 2**63 - 1
#: the operators of ``check`` (as ``nodes.leaves.CHECK_OPS``; a test keeps the two equal)
CHECK_OPS = ("equals", "not_equals", "in", "less", "greater", "exists")


def _nodes() -> Any:
    """The node classes, imported when a tree is built, so that nodes may import this module."""
    from . import nodes

    return nodes


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


REQUIRED: Any = _Required()


def did_you_mean(word: str, candidates: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the closest candidate, or an empty string."""
    close = difflib.get_close_matches(word, list(candidates), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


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

    def describe(self) -> str:
        """Type, unit, range and default in words (the ``skills`` listing, the docs)."""
        bits = [self.type + (f" [{self.unit}]" if self.unit else "")]
        rng = self.describe_range()
        if rng:
            bits.append(rng + (" or " + ", ".join(map(str, self.also)) if self.also else ""))
        elif self.also:
            bits.append("or " + ", ".join(map(str, self.also)))
        bits.append("required" if self.required else f"default {_show_default(self.default)}")
        if not self.refs:
            bits.append("no {key} references")
        return ", ".join(bits)


def _show_default(v: Any) -> str:
    return repr(v) if not isinstance(v, str) else f"'{v}'"


def _num(x: float) -> str:
    return str(int(x)) if float(x).is_integer() else f"{x:g}"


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
    rng = f.describe_range()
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


#: builder(name, field values (defaults filled in), children) -> behaviour
Builder = Callable[[str, dict[str, Any], list[behaviour.Behaviour]], behaviour.Behaviour]


@dataclass(frozen=True)
class NodeSpec:
    """One node kind: what a tree may write for it and how it is built.

    Attributes:
        kind: the kind key in YAML (``sequence``), or the catalogue name of a skill.
        category: ``composite``, ``decorator`` or ``leaf``.
        description: one line for the docs.
        fields: its parameters. For a skill, the parameters under ``with:``.
        children: the shape of its children (:data:`CHILDREN_SHAPES`).
        build: builds the behaviour from resolved, checked values.
        one_of: exactly one of these fields must be given (``check``'s operators).
        writes: the field that names a blackboard key the node writes (``set.key``).
        alias_of: the kind this one is another spelling of (``fallback``).
        flow: how the children's blackboard writes reach later nodes, for the dataflow check:
            ``sequence`` (in order, each after the previous succeeded), ``selector`` (each after
            the previous failed), ``parallel`` (unordered), ``pass`` (the child's success is the
            node's), ``unsure`` (the node may succeed without its child succeeding), ``leaf``.
        skill: the skill class (skill entries only); ``inputs``/``outputs`` are its ports.
    """

    kind: str
    category: str
    description: str
    fields: dict[str, Field] = field(default_factory=dict)
    children: str = "none"
    build: Builder | None = None
    one_of: tuple[str, ...] = ()
    writes: str | None = None
    alias_of: str | None = None
    flow: str = "leaf"
    skill: type | None = None
    inputs: dict[str, Port] = field(default_factory=dict)
    outputs: dict[str, Port] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.category not in CATEGORIES:
            raise ValueError(f"{self.kind}: unknown category '{self.category}'")
        if self.flow not in FLOWS:
            raise ValueError(f"{self.kind}: unknown flow '{self.flow}'")
        if self.children not in CHILDREN_SHAPES:
            raise ValueError(f"{self.kind}: unknown children shape '{self.children}'")

    @property
    def is_skill(self) -> bool:
        return self.skill is not None

    def allowed_keys(self) -> tuple[str, ...]:
        """The keys of this kind's body mapping (structural keys included)."""
        structural = {"list": ("children",), "one": ("child",), "guard": ("condition", "child")}
        return ("name", *structural.get(self.children, ()), *self.fields)

    def defaults(self) -> dict[str, Any]:
        return {n: f.default for n, f in self.fields.items() if not f.required}


# -- built-in kinds ------------------------------------------------------------------------------
_MEMORY = Field("boolean", "remember the running child across ticks", default=True, refs=False)


def _sequence(memory: bool | None) -> Builder:
    def build(name: str, v: dict[str, Any], kids: list[behaviour.Behaviour]) -> behaviour.Behaviour:
        return _nodes().Sequence(
            name, memory=v.get("memory", True) if memory is None else memory, children=kids
        )

    return build


def _selector(memory: bool | None) -> Builder:
    def build(name: str, v: dict[str, Any], kids: list[behaviour.Behaviour]) -> behaviour.Behaviour:
        return _nodes().Selector(
            name, memory=v.get("memory", True) if memory is None else memory, children=kids
        )

    return build


def _parallel(name: str, v: dict[str, Any], kids: list[behaviour.Behaviour]) -> behaviour.Behaviour:
    return _nodes().Parallel(name, success_on_all=v.get("success", "all") != "one", children=kids)


def _guard(name: str, v: dict[str, Any], kids: list[behaviour.Behaviour]) -> behaviour.Behaviour:
    return _nodes().Guard(name, condition=kids[0], child=kids[1])


def _retry(name: str, v: dict[str, Any], kids: list[behaviour.Behaviour]) -> behaviour.Behaviour:
    return _nodes().Retry(name, kids[0], attempts=int(v["attempts"]))


def _repeat(name: str, v: dict[str, Any], kids: list[behaviour.Behaviour]) -> behaviour.Behaviour:
    times = v["times"]
    return _nodes().Repeat(name, kids[0], times=None if times == "forever" else int(times))


def _timeout(name: str, v: dict[str, Any], kids: list[behaviour.Behaviour]) -> behaviour.Behaviour:
    return _nodes().Timeout(name, kids[0], seconds=float(v["seconds"]))


def _delay(name: str, v: dict[str, Any], kids: list[behaviour.Behaviour]) -> behaviour.Behaviour:
    return _nodes().Delay(name, kids[0], seconds=float(v["seconds"]))


def _mapping(cls_name: str) -> Builder:
    def build(name: str, v: dict[str, Any], kids: list[behaviour.Behaviour]) -> behaviour.Behaviour:
        return getattr(_nodes(), cls_name)(name, kids[0])  # type: ignore[no-any-return]

    return build


def _check(name: str, v: dict[str, Any], kids: list[behaviour.Behaviour]) -> behaviour.Behaviour:
    op = next(o for o in CHECK_OPS if o in v)
    return _nodes().Check(name, key=v["key"], op=op, operand=v[op])


def _set(name: str, v: dict[str, Any], kids: list[behaviour.Behaviour]) -> behaviour.Behaviour:
    return _nodes().SetValue(name, key=v["key"], value=v["value"])


def _wait(name: str, v: dict[str, Any], kids: list[behaviour.Behaviour]) -> behaviour.Behaviour:
    return _nodes().Wait(name, seconds=v["seconds"])


_KEY = Field("key", "blackboard key", default=REQUIRED, refs=False)
_CHECK_FIELDS = {
    "key": _KEY,
    "equals": Field("any", "SUCCESS when the value equals this", default=REQUIRED),
    "not_equals": Field("any", "SUCCESS when the value differs from this", default=REQUIRED),
    "in": Field("list", "SUCCESS when the value is one of these", default=REQUIRED),
    "less": Field("number", "SUCCESS when the value is less than this", default=REQUIRED),
    "greater": Field("number", "SUCCESS when the value is greater than this", default=REQUIRED),
    "exists": Field(
        "boolean", "SUCCESS when the key is set (true) or not set (false)", default=REQUIRED, refs=False
    ),
}
_SECONDS = "seconds of tree time"

_PARALLEL_SUCCESS = Field(
    "string", "SUCCESS when all children or one child succeeded", "all", choices=("all", "one"), refs=False
)


def _composite(
    kind: str, description: str, fields: dict[str, Field], build: Builder, flow: str, **kw: Any
) -> NodeSpec:
    return NodeSpec(kind, "composite", description, fields, "list", build, flow=flow, **kw)


def _decorator(
    kind: str, description: str, fields: dict[str, Field], build: Builder, flow: str = "pass"
) -> NodeSpec:
    return NodeSpec(
        kind, "decorator", description, fields, "guard" if kind == "guard" else "one", build, flow=flow
    )


BUILTIN_SPECS: tuple[NodeSpec, ...] = (
    _composite(
        "sequence",
        "children in order; FAILURE at the first failure",
        {"memory": _MEMORY},
        _sequence(None),
        "sequence",
    ),
    _composite(
        "reactive_sequence",
        "as sequence, but re-ticks earlier children every tick",
        {},
        _sequence(False),
        "sequence",
    ),
    _composite(
        "selector",
        "children in order until one does not fail",
        {"memory": _MEMORY},
        _selector(None),
        "selector",
    ),
    _composite(
        "fallback",
        "another name of selector",
        {"memory": _MEMORY},
        _selector(None),
        "selector",
        alias_of="selector",
    ),
    _composite(
        "reactive_selector",
        "as selector, but re-ticks earlier children every tick",
        {},
        _selector(False),
        "selector",
    ),
    _composite(
        "reactive_fallback",
        "another name of reactive_selector",
        {},
        _selector(False),
        "selector",
        alias_of="reactive_selector",
    ),
    _composite(
        "parallel",
        "ticks all children; FAILURE as soon as one fails",
        {"success": _PARALLEL_SUCCESS},
        _parallel,
        "parallel",
    ),
    _decorator(
        "retry",
        "re-runs a failing child, up to attempts runs in all",
        {"attempts": Field("integer", "runs in all", REQUIRED, minimum=1, refs=False)},
        _retry,
    ),
    _decorator(
        "repeat",
        "re-runs a succeeding child; FAILURE stops it",
        {"times": Field("integer", "runs in all", REQUIRED, minimum=1, refs=False, also=("forever",))},
        _repeat,
    ),
    _decorator(
        "timeout",
        "FAILURE, halting the child, when it still runs after seconds",
        {"seconds": Field("number", _SECONDS, REQUIRED, unit="s", exclusive_minimum=0, refs=False)},
        _timeout,
    ),
    _decorator(
        "delay",
        "waits, then runs the child",
        {"seconds": Field("number", _SECONDS, REQUIRED, unit="s", minimum=0, refs=False)},
        _delay,
    ),
    _decorator("inverter", "swaps SUCCESS and FAILURE", {}, _mapping("Inverter"), "unsure"),
    _decorator("force_success", "SUCCESS once the child finished", {}, _mapping("ForceSuccess"), "unsure"),
    _decorator("force_failure", "FAILURE once the child finished", {}, _mapping("ForceFailure"), "unsure"),
    _decorator(
        "oneshot",
        "after the child finished once, returns that result without ticking it again",
        {},
        _mapping("OneShot"),
    ),
    _decorator(
        "guard",
        "ticks condition every tick; while it fails, the child is halted and the guard fails",
        {},
        _guard,
        "sequence",
    ),
    NodeSpec(
        "check",
        "leaf",
        "SUCCESS when the blackboard value satisfies the test (a missing key fails, but exists: false)",
        _CHECK_FIELDS,
        "none",
        _check,
        one_of=CHECK_OPS,
    ),
    NodeSpec(
        "set",
        "leaf",
        "writes the blackboard; SUCCESS",
        {"key": _KEY, "value": Field("any", "the value; {key} references are read at start", REQUIRED)},
        "none",
        _set,
        writes="key",
    ),
    NodeSpec(
        "wait",
        "leaf",
        "RUNNING for seconds of tree time, then SUCCESS",
        {"seconds": Field("number", _SECONDS, REQUIRED, unit="s", minimum=0)},
        "none",
        _wait,
    ),
)
#: kinds the walker expands itself: a skill by catalogue name, a subtree by name or file
STRUCTURAL_KINDS = ("skill", "subtree")
#: keys a node mapping may carry besides its kind key, per kind
NODE_EXTRA_KEYS = {"skill": ("name", "with", "out"), "subtree": ("name", "with", "remap")}


def build_skill(
    spec: NodeSpec,
    name: str,
    params: dict[str, Any],
    inputs: dict[str, str] | None = None,
    outputs: dict[str, str] | None = None,
) -> behaviour.Behaviour:
    """A skill node: a :class:`~.skill.Skill` with its (remapped) ports, or a plain py_trees
    behaviour built as ``cls(name=NAME, **parameters)`` with the manifest's defaults filled in."""
    from .skill import Skill  # the skill base imports the registry, which imports this module

    cls: Any = spec.skill
    if issubclass(cls, Skill):
        return cls(name, params=params, inputs=inputs, outputs=outputs)  # type: ignore[no-any-return]
    return cls(name=name, **{**spec.defaults(), **params})  # type: ignore[no-any-return]


def skill_spec(cls: type, manifest: Any = None) -> NodeSpec:
    """The spec entry of a skill class (from its manifest, by default its ``MANIFEST``)."""
    m = manifest if manifest is not None else cls.MANIFEST  # type: ignore[attr-defined]
    entry: list[NodeSpec] = []

    def build(name: str, v: dict[str, Any], kids: list[behaviour.Behaviour]) -> behaviour.Behaviour:
        return build_skill(entry[0], name, v)

    entry.append(
        NodeSpec(
            m.name,
            "leaf",
            m.description,
            dict(m.params),
            "none",
            build,
            skill=cls,
            inputs=dict(m.inputs),
            outputs=dict(m.outputs),
        )
    )
    return entry[0]


class Factory:
    """The one list of node kinds: the built-ins and the skills of a registry."""

    def __init__(self, registry: SkillRegistry | None = None) -> None:
        self.builtins: dict[str, NodeSpec] = {s.kind: s for s in BUILTIN_SPECS}
        self.registry = registry
        self._skills: dict[str, NodeSpec] = {}
        if registry is not None:
            for name in registry.names():
                cls = registry.get(name)
                if cls is not None:
                    self._skills[name] = skill_spec(cls, registry.manifest(name))

    @property
    def kinds(self) -> tuple[str, ...]:
        """Every kind key a node may have, in the order of the docs."""
        return (*self.builtins, *STRUCTURAL_KINDS)

    def of_category(self, category: str) -> list[NodeSpec]:
        return [s for s in self.builtins.values() if s.category == category]

    def get(self, kind: str) -> NodeSpec | None:
        return self.builtins.get(kind)

    def skill(self, name: str) -> NodeSpec | None:
        return self._skills.get(name)

    def skill_names(self) -> list[str]:
        return sorted(self._skills)

    def skills(self) -> Iterator[NodeSpec]:
        for name in self.skill_names():
            yield self._skills[name]

    def entries(self) -> Iterator[NodeSpec]:
        """Every entry: built-in kinds, then skills by name."""
        yield from self.builtins.values()
        yield from self.skills()


#: kind names by category (for callers that only need the names)
COMPOSITES = tuple(s.kind for s in BUILTIN_SPECS if s.category == "composite")
DECORATORS = tuple(s.kind for s in BUILTIN_SPECS if s.category == "decorator")
LEAVES = (*(s.kind for s in BUILTIN_SPECS if s.category == "leaf"), *STRUCTURAL_KINDS)
KINDS = COMPOSITES + DECORATORS + LEAVES


def builtin_field(kind: str, name: str) -> Field:
    """The declaration of a built-in kind's parameter, e.g. ``builtin_field("wait", "seconds")``."""
    for spec in BUILTIN_SPECS:
        if spec.kind == kind:
            return spec.fields[name]
    raise KeyError(f"no built-in kind '{kind}'")


def check_at_start(kind: str, name: str, value: Any, poses: Iterable[str] | None = None) -> None:
    """Raise ``ValueError("kind.name: why")`` when a value read at node start is unacceptable.

    For nodes whose parameters are ``{key}`` references: the same check as at load, applied
    to the value the blackboard holds (NaN and infinity included).
    """
    why = check_field(builtin_field(kind, name), value, poses)
    if why:
        raise ValueError(f"{kind}.{name}: {why}")
