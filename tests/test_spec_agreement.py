"""The JSON Schema and the loader agree on every kind: both come from the one node model.

For every built-in kind and every registered skill (the shipped ones and the test doubles),
fragments are generated from its manifest: each parameter with a valid value, a value of the
wrong type, one out of range, one outside its choices, a ``{key}`` reference (allowed or not),
plus an unknown key and a missing required parameter. Each fragment goes through the schema
(jsonschema) and through the loader, and both must accept it or both refuse it.
"""

from __future__ import annotations

import json
from typing import Any

import jsonschema
import pytest
import yaml
from doubles import registry as double_registry

from bt_gripper.engine.loader import TreeLoader
from bt_gripper.engine.registry import Registry, builtin_registry
from bt_gripper.engine.schema import tree_schema
from bt_gripper.engine.spec import Field, Manifest
from bt_gripper.errors import InputError

CONFIG = {"poses": {"home": [0, 0, 300, 180, 0, 0]}, "rate_hz": 60}
LEAF = {"wait": {"seconds": 0}}
#: every key a skill input reads, and the reference the fragments use, are written at start
REF = "{task.n}"


def _registry() -> Registry:
    reg = Registry()
    for source in (builtin_registry(), double_registry()):
        for cls in source.classes():
            reg.register(cls)
    return reg


REGISTRY = _registry()
BUILTINS = [e.manifest for e in REGISTRY.builtins()]
SKILLS = list(REGISTRY.manifests())
VALIDATOR = jsonschema.Draft7Validator(tree_schema(REGISTRY))
INITIAL = {"task.n": 1, **{p.key: 1 for s in SKILLS for p in s.inputs.values()}}


def valid_value(f: Field) -> Any:
    if not f.required and f.default is not None:
        return f.default
    if f.choices:
        return f.choices[0]
    sample = {"boolean": True, "string": "x", "pose": "home", "list": [1], "key": "a.b", "any": 1}
    if f.type in sample:
        return sample[f.type]
    lo = f.minimum if f.minimum is not None else f.exclusive_minimum
    hi = f.maximum if f.maximum is not None else f.exclusive_maximum
    if lo is not None and hi is not None:
        v = (lo + hi) / 2
    elif lo is not None:
        v = lo + 1
    elif hi is not None:
        v = hi - 1
    else:
        v = 1
    return int(v) if f.type == "integer" else float(v)


def invalid_values(f: Field) -> dict[str, Any]:
    """Values the loader must refuse, by why."""
    out: dict[str, Any] = {}
    wrong = {"number": "high", "integer": 1.5, "boolean": "yes", "string": 5, "pose": 5, "list": 5, "key": 5}
    if f.type in wrong:
        out["wrong type"] = wrong[f.type]
    if f.type in ("number", "integer"):
        step = 1 if f.type == "integer" else 0.5
        if f.maximum is not None:
            out["above maximum"] = f.maximum + step
        if f.exclusive_maximum is not None:
            out["at exclusive maximum"] = f.exclusive_maximum
        if f.minimum is not None:
            out["below minimum"] = f.minimum - step
        if f.exclusive_minimum is not None:
            out["at exclusive minimum"] = f.exclusive_minimum
    if f.type == "pose":
        out["five numbers"] = [0, 0, 0, 0, 0]
    if f.choices:
        out["not a choice"] = "zzz"
    return out


def builtin_body(
    spec: Manifest, overrides: dict[str, Any] | None = None, drop: str | None = None
) -> dict[str, Any]:
    body: dict[str, Any] = {}
    if spec.children == "list":
        body["children"] = [LEAF]
    elif spec.children == "one":
        body["child"] = LEAF
    elif spec.children == "guard":
        body["condition"] = {"check": {"key": "task.n", "exists": True}}
        body["child"] = LEAF
    for name, f in spec.params.items():
        if f.required and (not spec.one_of or name not in spec.one_of):
            body[name] = valid_value(f)
    if spec.one_of and not any(op in (overrides or {}) for op in spec.one_of):
        body[spec.one_of[0]] = valid_value(spec.params[spec.one_of[0]])
    body.update(overrides or {})
    if drop:
        body.pop(drop, None)
    return {spec.name: body}


def skill_node(
    spec: Manifest, overrides: dict[str, Any] | None = None, drop: str | None = None
) -> dict[str, Any]:
    with_ = {n: valid_value(f) for n, f in spec.params.items() if f.required}
    with_.update(overrides or {})
    if drop:
        with_.pop(drop, None)
    node: dict[str, Any] = {"skill": spec.name}
    if with_:
        node["with"] = with_
    return node


def cases() -> list[tuple[str, dict[str, Any], bool]]:
    """(id, node, the loader should accept it)."""
    out: list[tuple[str, dict[str, Any], bool]] = []
    for spec in BUILTINS:
        out.append((f"{spec.name}: valid", builtin_body(spec), True))
        out.append((f"{spec.name}: unknown key", builtin_body(spec, {"bogus_key": 1}), False))
        out.append((f"{spec.name}: unknown node key", {**builtin_body(spec), "bogus_key": 1}, False))
        out.append((f"{spec.name}: explicit name", {**builtin_body(spec), "name": "mine"}, True))
        for name, f in spec.params.items():
            out.append((f"{spec.name}.{name}: valid", builtin_body(spec, {name: valid_value(f)}), True))
            out.append((f"{spec.name}.{name}: reference", builtin_body(spec, {name: REF}), f.refs))
            for why, v in invalid_values(f).items():
                out.append((f"{spec.name}.{name}: {why}", builtin_body(spec, {name: v}), False))
            if f.required and name not in spec.one_of:
                out.append((f"{spec.name}.{name}: missing", builtin_body(spec, drop=name), False))
        if spec.children != "none":
            structural = "children" if spec.children == "list" else "child"
            out.append((f"{spec.name}: no {structural}", builtin_body(spec, drop=structural), False))
        if spec.one_of:
            two = {spec.one_of[0]: valid_value(spec.params[spec.one_of[0]]), spec.one_of[1]: 1}
            out.append((f"{spec.name}: two of {spec.one_of}", builtin_body(spec, two), False))
    for spec in SKILLS:
        out.append((f"{spec.name}: valid", skill_node(spec), True))
        out.append((f"{spec.name}: unknown parameter", skill_node(spec, {"bogus_param": 1}), False))
        for name, f in spec.params.items():
            out.append((f"{spec.name}.{name}: valid", skill_node(spec, {name: valid_value(f)}), True))
            out.append((f"{spec.name}.{name}: reference", skill_node(spec, {name: REF}), f.refs))
            for why, v in invalid_values(f).items():
                out.append((f"{spec.name}.{name}: {why}", skill_node(spec, {name: v}), False))
            if f.required:
                out.append((f"{spec.name}.{name}: missing", skill_node(spec, drop=name), False))
        if spec.outputs:
            port = next(iter(spec.outputs))
            out.append((f"{spec.name}: out renamed", {**skill_node(spec), "out": {port: "result.x"}}, True))
        out.append(
            (f"{spec.name}: unknown out", {**skill_node(spec), "out": {"bogus_out": "result.x"}}, False)
        )
    out += [
        ("subtree: by name", {"subtree": "probe"}, True),
        (
            "subtree: use with remap",
            {"subtree": {"use": "probe", "with": {"n": 2}, "remap": {"p": "q.r"}}},
            True,
        ),
        ("subtree: with and remap beside", {"subtree": "probe", "with": {"n": 2}, "remap": {"p": "q"}}, True),
        ("subtree: unknown key", {"subtree": {"use": "probe", "bogus_key": 1}}, False),
        ("subtree: missing use", {"subtree": {"with": {"n": 2}}}, False),
        ("subtree: remap to a number", {"subtree": {"use": "probe", "remap": {"p": 5}}}, False),
        ("subtree: remap to a bad key", {"subtree": {"use": "probe", "remap": {"p": "a b"}}}, False),
        ("subtree: not a name", {"subtree": 5}, False),
    ]
    return out


CASES = cases()
#: a local subtree the subtree cases use
SUBTREES = {"probe": {"params": {"n": 1}, "root": {"set": {"key": "p.out", "value": "$params.n"}}}}


def tree_text(node: dict[str, Any]) -> str:
    return json.dumps(
        {"name": "t", "blackboard": INITIAL, "subtrees": SUBTREES, "root": node}
    )  # JSON is YAML


def loader_accepts(text: str) -> tuple[bool, str]:
    try:
        TreeLoader(REGISTRY, CONFIG, search_path=[], strict_dataflow=True).load_text(text, "<case>")
    except InputError as exc:
        return False, str(exc)
    return True, ""


def test_every_kind_and_every_skill_is_covered() -> None:
    ids = {case_id.split(":")[0].split(".")[0] for case_id, _, _ in CASES}
    assert {s.name for s in BUILTINS} | {"subtree"} <= ids
    assert set(REGISTRY.names()) <= ids
    assert {"move_to", "mpc_grasp", "rub", "typed"} <= ids
    assert len(CASES) > 300


@pytest.mark.parametrize(("case_id", "node", "expected"), CASES, ids=[c[0] for c in CASES])
def test_schema_and_loader_agree(case_id: str, node: dict[str, Any], expected: bool) -> None:
    text = tree_text(node)
    accepted, why = loader_accepts(text)
    assert accepted is expected, f"loader: {why or 'accepted'}"
    schema_errors = list(VALIDATOR.iter_errors(yaml.safe_load(text)))
    assert (not schema_errors) is expected, f"schema: {[e.message for e in schema_errors][:2] or 'accepted'}"


def test_the_decorator_reference_of_the_issue_is_refused_by_both() -> None:
    text = (
        "name: t\nblackboard: {task.n: 2}\n"
        "root: {retry: {attempts: '{task.n}', child: {wait: {seconds: 0}}}}\n"
    )
    accepted, why = loader_accepts(text)
    assert not accepted and "retry.attempts: blackboard references are not allowed here" in why
    assert list(VALIDATOR.iter_errors(yaml.safe_load(text)))


def test_shorthands_are_accepted_by_both() -> None:
    for node in (
        {"sequence": [LEAF, {"set": {"key": "a", "value": 1}}]},
        {"inverter": {"wait": {"seconds": 1}}},
    ):
        text = tree_text(node)
        assert loader_accepts(text)[0]
        assert not list(VALIDATOR.iter_errors(yaml.safe_load(text)))
