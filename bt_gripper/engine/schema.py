"""A JSON Schema (draft-07) of tree files, generated from the registry's manifests.

Every built-in kind and every skill of the registry comes from its :class:`~.spec.Manifest`, as
the loader's checks do, so that the schema accepts what the loader accepts. Two things only the loader can
check: ``$params``/``$config`` values (resolved at load; the schema lets them stand for any
value), and what depends on the configuration: named poses (``poses:``) and the safety limits
(``limits:``).

Editors use it through the YAML language server: put
``# yaml-language-server: $schema=../tree.schema.json`` at the top of a tree file.
"""

from __future__ import annotations

from typing import Any

from .loader import MAX_TREE_NAME_CHARS, TREE_NAME_RE
from .loader.names import MAX_NAME_CHARS
from .registry import KINDS, Registry
from .spec import BB_KEY_RE, Field, Manifest

_KEY_PATTERN = BB_KEY_RE.pattern.strip("^$")
#: ``"{a.b}"``, or the one-key mapping YAML makes of an unquoted ``{a.b}``
_REF: dict[str, Any] = {
    "anyOf": [
        {"type": "string", "pattern": r"^\{\s*" + _KEY_PATTERN + r"\s*\}$"},
        {
            "type": "object",
            "minProperties": 1,
            "maxProperties": 1,
            "propertyNames": {"pattern": "^" + _KEY_PATTERN + "$"},
            "additionalProperties": {"type": "null"},
        },
    ]
}
#: resolved at load to a value the schema cannot see
_LOAD_TIME = {"type": "string", "pattern": r"^(\$params\..+|\$config(\..+)+)$"}
_NODE = {"$ref": "#/definitions/node"}
_NAME = {
    "type": "string",
    "minLength": 1,
    "maxLength": MAX_NAME_CHARS,
    "pattern": "^[^/]+$",
    "description": "unique among siblings",
}
_TYPES = {"number": "number", "integer": "integer", "boolean": "boolean", "string": "string", "list": "array"}


def _typed(f: Field) -> dict[str, Any]:
    """The schema of a literal value of ``f``."""
    typed: dict[str, Any]
    if f.type == "pose":
        number = {"type": "number"}
        items = {"anyOf": [number, _REF]} if f.refs else number
        typed = {
            "anyOf": [{"type": "string"}, {"type": "array", "items": items, "minItems": 6, "maxItems": 6}]
        }
    elif f.type == "any":
        typed = {}
    elif f.type == "key":
        typed = {"type": "string", "pattern": BB_KEY_RE.pattern}
    else:
        typed = {"type": _TYPES[f.type]}
        if f.type == "string" and not f.refs:
            typed["not"] = _REF["anyOf"][0]  # "{x}" is a reference, not a string, to the loader
    for ours, theirs in (
        ("minimum", "minimum"),
        ("maximum", "maximum"),
        ("exclusive_minimum", "exclusiveMinimum"),
        ("exclusive_maximum", "exclusiveMaximum"),
    ):
        if getattr(f, ours) is not None:
            typed[theirs] = getattr(f, ours)
    if f.choices is not None:
        typed["enum"] = list(f.choices)
    alternatives = [typed]
    if f.also:
        alternatives.append({"enum": list(f.also)})
    if f.nullable:
        alternatives.append({"type": "null"})
    return alternatives[0] if len(alternatives) == 1 else {"anyOf": alternatives}


def field_schema(f: Field) -> dict[str, Any]:
    """The schema of a field's value: a literal, ``$params``/``$config``, a reference where allowed."""
    options = [_typed(f), _LOAD_TIME]
    if f.refs and f.type != "any":
        options.append(_REF)
    desc = f.description + (f" [{f.unit}]" if f.unit else "")
    rng = f.describe_range()
    if rng:
        desc += f" ({rng})"
    out: dict[str, Any] = {"description": desc, "anyOf": options}
    if not f.required and f.default is not None:
        out["default"] = f.default
    return out


def _kind(kind: str, body: dict[str, Any], extra: dict[str, Any] | None = None) -> dict[str, Any]:
    props = {kind: body, "name": _NAME, **(extra or {})}
    return {"type": "object", "required": [kind], "properties": props, "additionalProperties": False}


def _builtin(spec: Manifest) -> dict[str, Any]:
    """The schema of one built-in kind's node mapping."""
    props: dict[str, Any] = {"name": _NAME, **{n: field_schema(f) for n, f in spec.params.items()}}
    required = [n for n, f in spec.params.items() if f.required and n not in spec.one_of]
    children = {"type": "array", "minItems": 1, "items": _NODE}
    if spec.children == "list":
        props["children"] = children
        required.insert(0, "children")
    elif spec.children == "one":
        props["child"] = _NODE
        required.insert(0, "child")
    elif spec.children == "guard":
        props["condition"] = _NODE
        props["child"] = _NODE
        required[:0] = ["condition", "child"]
    body: dict[str, Any] = {
        "type": "object",
        "required": required,
        "properties": props,
        "additionalProperties": False,
    }
    if spec.one_of:
        body["oneOf"] = [{"required": [op]} for op in spec.one_of]
    if spec.children == "list":
        body = {"anyOf": [body, children]}  # `sequence: [child, ...]`
    elif spec.children == "one" and not spec.params:
        body = {"anyOf": [body, _NODE]}  # `inverter: {skill: x}`
    out = _kind(spec.name, body)
    out["description"] = spec.description
    return out


def _skills(registry: Registry) -> dict[str, Any]:
    conditions = []
    for spec in registry.manifests():
        with_schema: dict[str, Any] = {
            "type": "object",
            "properties": {n: field_schema(f) for n, f in spec.params.items()},
            "additionalProperties": False,
        }
        then: dict[str, Any] = {"properties": {"with": with_schema}}
        required = [n for n, f in spec.params.items() if f.required]
        if required:
            with_schema["required"] = required
            then["required"] = ["with"]
        outs = [*spec.outputs, *(port.key for port in spec.outputs.values())]
        then["properties"]["out"] = {
            "type": "object",
            "propertyNames": {"enum": outs},
            "additionalProperties": {"type": "string", "pattern": BB_KEY_RE.pattern},
        }
        conditions.append(
            {
                "if": {"properties": {"skill": {"const": spec.name}}},
                "then": then,
                "description": spec.description,
            }
        )
    out: dict[str, Any] = {
        "type": "object",
        "required": ["skill"],
        "additionalProperties": False,
        "properties": {
            "skill": {
                "enum": registry.names(),
                "description": "a skill of the catalogue (`python main.py skills`)",
            },
            "name": _NAME,
            "with": {"type": "object"},
            "out": {"type": "object"},
        },
    }
    if conditions:
        out["allOf"] = conditions
    return out


def _subtree() -> dict[str, Any]:
    mapping = {"type": "object"}
    remap = {"type": "object", "additionalProperties": {"type": "string", "pattern": BB_KEY_RE.pattern}}
    body = {
        "type": "object",
        "required": ["use"],
        "additionalProperties": False,
        "properties": {
            "use": {"type": "string", "minLength": 1},
            "with": mapping,
            "remap": remap,
            "name": _NAME,
        },
    }
    return _kind(
        "subtree", {"anyOf": [{"type": "string", "minLength": 1}, body]}, {"with": mapping, "remap": remap}
    )


def tree_schema(registry: Registry) -> dict[str, Any]:
    """The schema of a tree file for the node kinds and skills in ``registry``."""
    defs: dict[str, Any] = {e.name: _builtin(e.manifest) for e in registry.builtins()}
    defs["skill"] = _skills(registry)
    defs["subtree"] = _subtree()
    defs["node"] = {"oneOf": [{"$ref": f"#/definitions/{k}"} for k in KINDS]}
    return {
        "$schema": "http://json-schema.org/draft-07/schema#",
        "title": "bt-gripper behaviour tree",
        "type": "object",
        "required": ["name", "root"],
        "additionalProperties": False,
        "properties": {
            "name": {"type": "string", "pattern": TREE_NAME_RE.pattern, "maxLength": MAX_TREE_NAME_CHARS},
            "description": {"type": "string"},
            "rate_hz": {"type": "number", "exclusiveMinimum": 0, "maximum": 1000},
            "params": {"type": "object", "description": "tree parameters and their defaults"},
            "blackboard": {"type": "object", "description": "initial blackboard values"},
            "subtrees": {
                "type": "object",
                "additionalProperties": {
                    "type": "object",
                    "required": ["root"],
                    "additionalProperties": False,
                    "properties": {
                        "description": {"type": "string"},
                        "params": {"type": "object"},
                        "root": _NODE,
                    },
                },
            },
            "root": _NODE,
        },
        "definitions": defs,
    }
