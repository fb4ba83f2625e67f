"""The building blocks of the configuration's typed sections, and their errors in our words.

Each config section is a :class:`Section` (pydantic v2) declared in the layer that owns it:
frozen, unknown keys refused, numbers finite, scalars strict (a quoted ``"5"`` is not a number,
``true`` is not 1). Units are in the field names, each field has a description (the generated
docs/configuration.md and the config JSON Schema show them).

:func:`problems` is the one translator of pydantic's errors into the project's words
(``expected a number in (0, 1000], got -5``, ``unknown key (did you mean 'horizon'?)``), each
with the dotted key of the value (``mpc.limits.speed_mm_s``, ``faults[0].at_s``), so that the
engine can point at the line of the YAML file that set it. A check across fields raises
:class:`~bt_gripper.fields.ConfigFieldError` naming the field it blames (relative to the section
whose validator raises it), or :func:`refuse` with every problem it found.
"""

from __future__ import annotations

import types
from collections.abc import Callable, Iterable, Sequence
from typing import Annotated, Any, ClassVar, Literal, Self, TypeVar, Union, get_args, get_origin

from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, Strict, ValidationError
from pydantic import Field as Field
from pydantic.fields import FieldInfo
from pydantic_core import InitErrorDetails, PydanticCustomError

from .fields import ConfigFieldError, describe_range, did_you_mean

M = TypeVar("M", bound=BaseModel)


class Section(BaseModel):
    """A config section: frozen, unknown keys refused, numbers finite.

    ``WHAT`` names what a value of this section is in an error (``expected a mapping, got 5``);
    ``UNKNOWN`` what an unknown key under it is called (``unknown key``, ``unknown setting``).
    """

    # Defaults are checked too: a nested section defaults to {} and is made by its parent's one
    # validator (a default_factory of the class would build the class's own validator as well).
    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False, defer_build=True,
                              validate_default=True)
    WHAT: ClassVar[str] = "a mapping"
    UNKNOWN: ClassVar[str] = "unknown key"

    @classmethod
    def parse(cls, value: Any, key: str = "") -> Self:
        """``value`` (a mapping; None is an empty one) as this section, for code that holds a
        plain mapping; raises ConfigFieldError naming the first bad key (below ``key``)."""
        try:
            return cls.model_validate({} if value is None else value)
        except ValidationError as exc:
            where, message = problems(exc, cls)[0]
            raise ConfigFieldError(join_keys(key, where), message) from None


class Words(str):
    """What a value of a type with a check of its own is, in words (the docs' "allowed" column):
    ``Annotated[Any, AfterValidator(check), Words("a pose name or a list of 6 numbers")]``."""


class Later:
    """A section whose model is imported only when a config has it (the real devices' sections
    on a simulated cell): ``Annotated[Any, Later(lambda: RealSettings)]`` checks a given value
    against the model and keeps None; the docs and the schema show the model's keys."""

    def __init__(self, model: Callable[[], type[BaseModel]]) -> None:
        self.model = model

    def __get_pydantic_core_schema__(self, source: Any, handler: Any) -> Any:
        from pydantic_core import core_schema

        def check(value: Any) -> Any:
            return None if value is None else validate_as(self.model(), value)

        return core_schema.no_info_after_validator_function(check, handler(source))


def _integral(value: Any) -> Any:
    """A whole float (``30.0``) as the integer it is; anything else unchanged for the check."""
    if isinstance(value, float) and value.is_integer():
        return int(value)
    return value


def _odd(value: int) -> int:
    if value % 2 == 0:
        raise ValueError(f"expected an odd integer, got {value}")
    return value


def _ordered(strict: bool) -> Callable[[tuple[float, float]], tuple[float, float]]:
    def check(value: tuple[float, float]) -> tuple[float, float]:
        low, high = value
        if low > high or (strict and low == high):
            relation = "<" if strict else "<="
            raise ValueError(f"expected [low, high] with low {relation} high, got [{low:g}, {high:g}]")
        return value

    return check


def _longest_first(value: tuple[float, ...]) -> tuple[float, ...]:
    if list(value) != sorted(value, reverse=True):
        raise ValueError(f"expected the sizes longest first, got {list(value)}")
    return value


Number = Annotated[float, Strict()]
"""A finite number (an integer is one too)."""
Integer = Annotated[int, BeforeValidator(_integral), Strict()]
OddInteger = Annotated[int, BeforeValidator(_integral), Strict(), AfterValidator(_odd)]
Flag = Annotated[bool, Strict()]
Text = Annotated[str, Strict(), Field(min_length=1)]
"""A non-empty string."""
Pair = tuple[Number, Number]
Interval = Annotated[Pair, AfterValidator(_ordered(False)), Words("[low, high], low <= high")]
"""``[low, high]`` with low <= high."""
OpenInterval = Annotated[Pair, AfterValidator(_ordered(True)), Words("[low, high], low < high")]
"""``[low, high]`` with low < high."""
Triple = tuple[Number, Number, Number]
SizesLongestFirst = Annotated[tuple[Annotated[Number, Field(gt=0)], ...], AfterValidator(_longest_first)]


def validate_as(model: type[M], value: Any) -> M:
    """``value`` as ``model`` inside another section's validator: its errors in our words,
    located below the place of ``value``."""
    try:
        return model.model_validate(value)
    except ValidationError as exc:
        raise _in_our_words(model.__name__, located_problems(exc, model)) from None


def refuse(found: Sequence[tuple[str, str]]) -> None:
    """Raise every ``(dotted key, message)`` a check across sections found, each at its key
    (relative to the section whose validator calls this); nothing if none."""
    if found:
        raise _in_our_words("config", [(split_key(key), message) for key, message in found])


def _in_our_words(title: str, found: Sequence[tuple[Loc, str]]) -> ValidationError:
    details: list[InitErrorDetails] = [
        {"type": PydanticCustomError("config_problem", "{message}", {"message": message}),
         "loc": loc, "input": None}
        for loc, message in found
    ]
    return ValidationError.from_exception_data(title, details)


# -- the translator ------------------------------------------------------------------------------
Loc = tuple[str | int, ...]


def split_key(key: str) -> Loc:
    """``faults[0].at_s`` as ``("faults", 0, "at_s")``."""
    out: list[str | int] = []
    for part in key.split(".") if key else []:
        name, *indices = part.split("[")
        if name:
            out.append(name)
        out += [int(i.rstrip("]")) for i in indices]
    return tuple(out)


def join_keys(prefix: str, key: str) -> str:
    """``mpc`` and ``limits.speed_mm_s`` as ``mpc.limits.speed_mm_s`` (``faults`` and ``[0]``:
    ``faults[0]``)."""
    if not prefix or not key:
        return prefix or key
    return prefix + key if key.startswith("[") else f"{prefix}.{key}"


def dotted(loc: Iterable[str | int]) -> str:
    """``("faults", 0, "at_s")`` as ``faults[0].at_s``."""
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def problems(exc: ValidationError, model: type[BaseModel]) -> list[tuple[str, str]]:
    """Every error of ``exc`` (raised validating ``model``) as ``(dotted key, message)``."""
    return [(dotted(loc), message) for loc, message in located_problems(exc, model)]


def located_problems(exc: ValidationError, model: type[BaseModel]) -> list[tuple[Loc, str]]:
    """Every error of ``exc`` as ``(location, message)``, in the order pydantic found them."""
    out: list[tuple[Loc, str]] = []
    for error in exc.errors(include_url=False):
        # pydantic names the validator or union member it was in (``function-after[...]``)
        loc = tuple(p for p in error["loc"] if not (isinstance(p, str) and "[" in p))
        kind, value = error["type"], error.get("input")
        if kind == "config_problem":
            out.append((loc, error["msg"]))
        elif kind in ("value_error", "assertion_error"):
            cause = (error.get("ctx") or {}).get("error")
            if isinstance(cause, ConfigFieldError):
                out.append(((*loc, *split_key(cause.key)), cause.message))
            else:
                out.append((loc, str(cause) if cause is not None else error["msg"]))
        elif kind == "missing" and loc and isinstance(loc[-1], int):  # a list too short for its items
            out.append((loc[:-1], _expected_message(model, loc[:-1], kind, value)))
        elif kind == "missing":
            out.append((loc, "missing required key"))
        elif kind == "extra_forbidden":
            out.append((loc, _unknown(model, loc)))
        else:
            out.append((loc, _expected_message(model, loc, kind, value)))
    return out


def _unknown(model: type[BaseModel], loc: Loc) -> str:
    parent = _type_at(model, loc[:-1])
    owner = parent[0] if parent else None
    if not (isinstance(owner, type) and issubclass(owner, BaseModel)):
        return "unknown key"
    names = list(owner.model_fields)
    words = getattr(owner, "UNKNOWN", "unknown key")
    hint = did_you_mean(str(loc[-1]), names)
    if hint:
        return words + hint
    return f"{words} (known: {', '.join(names) or 'none'})"


def _expected_message(model: type[BaseModel], loc: Loc, kind: str, value: Any) -> str:
    found = _type_at(model, loc)
    if found is None:  # a place no declaration describes: pydantic's own words
        return f"bad value {shown(value)}"
    tp, meta = found
    expected = expected_words(tp, meta)
    if kind == "finite_number":
        return f"expected {expected}, got {shown(value)} (not a finite number)"
    message = f"expected {expected}, got {shown(value)}"
    if get_origin(tp) is Literal and isinstance(value, str):
        message += did_you_mean(value, [str(a) for a in get_args(tp)])
    return message


def _type_at(model: type[BaseModel], loc: Loc) -> tuple[Any, list[Any]] | None:
    """The declared type (and its constraints) of the value at ``loc`` below ``model``."""
    tp: Any = model
    meta: list[Any] = []
    for part in loc:
        tp, meta = _unwrap(tp, meta)
        origin = get_origin(tp)
        if isinstance(tp, type) and issubclass(tp, BaseModel):
            field = tp.model_fields.get(str(part))
            if field is None:
                return None
            tp, meta = field.annotation, list(field.metadata)
        elif origin is tuple and isinstance(part, int):
            args = get_args(tp)
            repeated = len(args) == 2 and args[1] is Ellipsis
            tp, meta = (args[0] if repeated else args[min(part, len(args) - 1)]), []
        elif origin in (list, Sequence):
            tp, meta = get_args(tp)[0], []
        elif origin is dict:
            tp, meta = get_args(tp)[1], []
        else:
            return None
    return _unwrap(tp, meta)


def _unwrap(tp: Any, meta: list[Any]) -> tuple[Any, list[Any]]:
    """``tp`` without ``Annotated`` (its metadata collected) and without ``| None``."""
    while True:
        if get_origin(tp) is Annotated:
            base, *extra = get_args(tp)
            tp, meta = base, [*meta, *extra]
        elif get_origin(tp) in (Union, types.UnionType):
            args = [a for a in get_args(tp) if a is not type(None)]
            if len(args) != 1:
                return tp, meta
            tp = args[0]
        else:
            return tp, meta


def _bounds(meta: list[Any]) -> dict[str, float]:
    out: dict[str, float] = {}
    for m in meta:
        for inner in (m.metadata if isinstance(m, FieldInfo) else [m]):
            for name in ("gt", "ge", "lt", "le"):
                if getattr(inner, name, None) is not None:
                    out[name] = getattr(inner, name)
    return out


def _min_length(meta: list[Any]) -> int:
    for m in meta:
        for inner in (m.metadata if isinstance(m, FieldInfo) else [m]):
            if getattr(inner, "min_length", None):
                return int(inner.min_length)
    return 0


def expected_words(tp: Any, meta: Sequence[Any] = ()) -> str:
    """What a value of type ``tp`` is, in words: ``a number in (0, 1000]``, ``one of sim, real``."""
    tp, meta = _unwrap(tp, list(meta))
    said = next((m for m in meta if isinstance(m, Words)), None)
    if said is not None:
        return str(said)
    rng = describe_range(**_bounds(meta))
    origin = get_origin(tp)
    if tp is bool:
        return "true or false"
    if tp in (int, float):
        kind = "an integer" if tp is int else "a number"
        if any(getattr(m, "func", None) is _odd for m in meta):
            kind = "an odd integer"
        return f"{kind} {rng}" if rng else kind
    if tp is str:
        return "a non-empty string" if _min_length(meta) else "a string"
    if origin is Literal:
        return "one of " + ", ".join(str(a) for a in get_args(tp))
    if origin is tuple:
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return "a list of numbers"
        numbers = all(_unwrap(a, [])[0] in (int, float) for a in args)
        return f"a list of {len(args)} {'numbers' if numbers else 'values'}"
    if origin in (list, Sequence):
        return "a list"
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        return str(getattr(tp, "WHAT", "a mapping"))
    if origin is dict:
        return "a mapping"
    return "a valid value"


def shown(value: Any) -> str:
    """A value as an error message shows it: short ones as written, long ones summarised."""
    if isinstance(value, dict):
        return "a mapping" if value else "an empty mapping"
    if value is None:
        return "nothing (null)"
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) > 10**18:
        return f"a {len(str(abs(value)))}-digit number"
    text = repr(value)
    if len(text) <= 60:
        return text
    if isinstance(value, (list, tuple)):
        return f"a list of {len(value)} values"
    return text[:57] + "...'"
