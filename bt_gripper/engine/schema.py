"""A JSON Schema (draft-07) of tree files, generated from the node kinds and the skill manifests.

Editors use it through the YAML language server: put
``# yaml-language-server: $schema=../tree.schema.json`` at the top of a tree file.
"""

from __future__ import annotations

from typing import Any

from .loader import COMPOSITES, DECORATORS, TREE_NAME_RE
from .nodes.leaves import CHECK_OPS
from .registry import Param, SkillRegistry

_REF = {"type": "string", "pattern": r"^(\$params\.[A-Za-z_]\w*|\$config(\.[A-Za-z_]\w*)+|\{[^{}]+\})$"}
_NODE = {"$ref": "#/definitions/node"}
_NAME = {"type": "string", "minLength": 1, "description": "unique among siblings"}


def _param_schema(p: Param) -> dict[str, Any]:
    typed: dict[str, Any]
    if p.type == "pose":
        typed = {
            "anyOf": [
                {"type": "string"},
                {"type": "array", "items": {"type": "number"}, "minItems": 6, "maxItems": 6},
            ]
        }
    else:
        typed = {
            "type": {
                "number": "number",
                "integer": "integer",
                "boolean": "boolean",
                "string": "string",
                "list": "array",
            }[p.type]
        }
    for ours, theirs in (
        ("minimum", "minimum"),
        ("maximum", "maximum"),
        ("exclusive_minimum", "exclusiveMinimum"),
        ("exclusive_maximum", "exclusiveMaximum"),
    ):
        if getattr(p, ours) is not None:
            typed[theirs] = getattr(p, ours)
    if p.choices is not None:
        typed["enum"] = list(p.choices)
    if p.nullable:
        typed = {"anyOf": [typed, {"type": "null"}]}
    desc = p.description + (f" [{p.unit}]" if p.unit else "")
    out: dict[str, Any] = {"description": desc, "anyOf": [typed, _REF]}
    if not p.required and p.default is not None:
        out["default"] = p.default
    return out


def _kind(kind: str, body: dict[str, Any], extra: dict[str, Any] | None = None) -> dict[str, Any]:
    props = {kind: body, "name": _NAME, **(extra or {})}
    return {"type": "object", "required": [kind], "properties": props, "additionalProperties": False}


def tree_schema(registry: SkillRegistry) -> dict[str, Any]:
    """The schema of a tree file for the skills in ``registry``."""
    children = {"type": "array", "minItems": 1, "items": _NODE}
    defs: dict[str, Any] = {}
    for kind in COMPOSITES:
        props: dict[str, Any] = {"name": _NAME, "children": children}
        if kind in ("sequence", "selector", "fallback"):
            props["memory"] = {"type": "boolean", "default": True}
        if kind == "parallel":
            props["success"] = {"enum": ["all", "one"], "default": "all"}
        body = {
            "anyOf": [
                {
                    "type": "object",
                    "required": ["children"],
                    "properties": props,
                    "additionalProperties": False,
                },
                children,
            ]
        }
        defs[kind] = _kind(kind, body)
    dparams: dict[str, dict[str, Any]] = {
        "retry": {"attempts": {"type": "integer", "minimum": 1}},
        "repeat": {"times": {"anyOf": [{"type": "integer", "minimum": 1}, {"const": "forever"}]}},
        "timeout": {"seconds": {"type": "number", "exclusiveMinimum": 0, "description": "tree time"}},
        "delay": {"seconds": {"type": "number", "minimum": 0, "description": "tree time"}},
        "guard": {"condition": _NODE},
    }
    for kind in DECORATORS:
        ps = {k: {"anyOf": [v, _REF]} if k != "condition" else v for k, v in dparams.get(kind, {}).items()}
        body = {
            "type": "object",
            "required": ["child", *ps],
            "properties": {"name": _NAME, "child": _NODE, **ps},
            "additionalProperties": False,
        }
        defs[kind] = _kind(kind, body if ps else {"anyOf": [body, _NODE]})
    ops: dict[str, Any] = {op: {} for op in CHECK_OPS}
    ops["exists"] = {"type": "boolean"}
    ops["in"] = {"anyOf": [{"type": "array"}, _REF]}
    defs["check"] = _kind(
        "check",
        {
            "type": "object",
            "required": ["key"],
            "minProperties": 2,
            "maxProperties": 3,
            "properties": {"key": {"type": "string"}, "name": _NAME, **ops},
            "additionalProperties": False,
        },
    )
    defs["set"] = _kind(
        "set",
        {
            "type": "object",
            "required": ["key", "value"],
            "properties": {"key": {"type": "string"}, "value": {}, "name": _NAME},
            "additionalProperties": False,
        },
    )
    defs["wait"] = _kind(
        "wait",
        {
            "type": "object",
            "required": ["seconds"],
            "properties": {"seconds": {"anyOf": [{"type": "number", "minimum": 0}, _REF]}, "name": _NAME},
            "additionalProperties": False,
        },
    )
    mapping = {"type": "object"}
    defs["subtree"] = _kind(
        "subtree",
        {
            "anyOf": [
                {"type": "string"},
                {
                    "type": "object",
                    "required": ["use"],
                    "additionalProperties": False,
                    "properties": {
                        "use": {"type": "string"},
                        "with": mapping,
                        "remap": {"type": "object", "additionalProperties": {"type": "string"}},
                        "name": _NAME,
                    },
                },
            ]
        },
        {"with": mapping, "remap": {"type": "object", "additionalProperties": {"type": "string"}}},
    )
    conditions = []
    for m in registry.manifests():
        with_props = {name: _param_schema(p) for name, p in m.params.items()}
        required = [name for name, p in m.params.items() if p.required]
        with_schema: dict[str, Any] = {
            "type": "object",
            "properties": with_props,
            "additionalProperties": False,
        }
        then: dict[str, Any] = {"properties": {"with": with_schema}}
        if required:
            with_schema["required"] = required
            then["required"] = ["with"]
        outs = [*m.outputs, *(port.key for port in m.outputs.values())]
        then["properties"]["out"] = {
            "type": "object",
            "propertyNames": {"enum": outs},
            "additionalProperties": {"type": "string"},
        }
        conditions.append(
            {"if": {"properties": {"skill": {"const": m.name}}}, "then": then, "description": m.description}
        )
    defs["skill"] = {
        "type": "object",
        "required": ["skill"],
        "additionalProperties": False,
        "properties": {
            "skill": {
                "enum": registry.names(),
                "description": "a skill of the catalogue (`python main.py skills`)",
            },
            "name": _NAME,
            "with": mapping,
            "out": mapping,
        },
    }
    if conditions:
        defs["skill"]["allOf"] = conditions
    kinds = [*COMPOSITES, *DECORATORS, "skill", "check", "set", "wait", "subtree"]
    defs["node"] = {"oneOf": [{"$ref": f"#/definitions/{k}"} for k in kinds]}
    return {
        "$schema": "http://json-schema.org/draft-07/schema#",
        "title": "bt-gripper behaviour tree",
        "type": "object",
        "required": ["name", "root"],
        "additionalProperties": False,
        "properties": {
            "name": {"type": "string", "pattern": TREE_NAME_RE.pattern},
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
