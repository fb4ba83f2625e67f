"""Property: a tree survives BT.CPP XML. Trees of every node kind, holding values of every type
(ints up to thousands of digits, floats from 5e-324 to 1e300 with -0.0, NaN and infinity where
a tree may hold them, booleans, text with quotes, markup, control characters and emoji, text
that reads as a number, ``{a.b}`` references, ``$params``, lists and mappings), are exported
with ``show --format btcpp``'s code and imported with ``import-btcpp``'s; the loader's resolved
form of the imported tree is the original's.

BT.CPP has no name of its own for some of our spellings; these compare as the same node (the
node's name, and so its path, is kept): ``fallback`` is ``selector``, ``reactive_fallback`` is
``reactive_selector``, ``memory: false`` is the reactive kind, and a field given at its default
(``memory: true``, ``success: all``) is the field not given.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bt_gripper.btcpp import export_tree, imported_tree
from bt_gripper.engine.config import load_config
from bt_gripper.engine.loader import BB_KEY_RE, REF_RE, TreeLoader
from bt_gripper.engine.registry import builtin_registry

MAX_INT = 2**63 - 1
REGISTRY = builtin_registry()
#: without the safety limits: the trees hold values of every size, which validate would refuse
CONFIG = {k: v for k, v in load_config(None, [], {}).data.items() if k != "limits"}
POSES = sorted(CONFIG["poses"])

# -- values -------------------------------------------------------------------------------------
TRICKY_TEXT = [
    "5",
    "-0",
    "007",
    "1e-05",
    "-0.0",
    "0x10",
    "1_000",
    ".5",
    "nan",
    "inf",
    "-Infinity",
    "true",
    "True",
    "FALSE",
    "yes",
    "null",
    "~",
    "",
    " ",
    " 5",
    "json:x",
    "json:5",
    "[1, 2]",
    "[x",
    "{}",
    '{"a": 1}',
    "{a b}",
    "$x",
    "$",
    'say "hi"',
    "it's",
    "<b>&amp;</b>",
    "a\nb",
    "tab\there",
    "cr\r\nlf",
    "\x00",
    "\x01\x1f",
    "\x7f",
    "\ufffe",
    "é",
    "日本語",
    "😀",
    "a;b;c",
    "# not a comment",
    "- item",
    "key: v",
]
texts = st.one_of(st.sampled_from(TRICKY_TEXT), st.text(max_size=12)).filter(
    lambda s: not s.startswith(("$params", "$config")) and not REF_RE.match(s)
)
bb_keys = st.from_regex(r"[a-z][a-z0-9_]{0,4}(\.[a-z][a-z0-9_]{0,4}){1,2}", fullmatch=True)
refs = bb_keys.map(lambda k: "{" + k + "}")
ints = st.one_of(
    st.integers(min_value=-(10**30), max_value=10**30),
    st.sampled_from([0, -1, MAX_INT, -MAX_INT, 2**64, int("9" * 4000), -int("1" * 3000)]),
)
finite_floats = st.one_of(
    st.floats(allow_nan=False, allow_infinity=False),
    st.sampled_from(
        [0.0, -0.0, 5e-324, -5e-324, 1e300, -1e300, 1e-05, 0.1, 2.0, 1e16, 1.7976931348623157e308]
    ),
)
floats = st.one_of(finite_floats, st.sampled_from([float("nan"), float("inf"), float("-inf")]))
finite_scalars = st.one_of(ints, finite_floats, st.booleans(), texts)
scalars = st.one_of(ints, floats, st.booleans(), texts)
map_keys = texts.filter(lambda k: k not in ("<<", "=") and not BB_KEY_RE.match(k))


def nested(leaves: st.SearchStrategy[Any]) -> st.SearchStrategy[Any]:
    """Scalars, lists and mappings of them (a mapping is never ``{a.b: null}``: that is a reference)."""
    return st.recursive(
        leaves,
        lambda kids: st.lists(kids, max_size=3) | st.dictionaries(map_keys, kids, max_size=3),
        max_leaves=6,
    )


any_values = nested(scalars)
finite_values = nested(finite_scalars)
numbers = st.one_of(
    st.integers(min_value=-MAX_INT, max_value=MAX_INT), finite_floats.filter(lambda f: abs(f) <= MAX_INT)
)


def non_negative(exclusive: bool = False) -> st.SearchStrategy[Any]:
    low = 5e-324 if exclusive else 0.0
    return st.one_of(
        st.integers(min_value=1 if exclusive else 0, max_value=10**12),
        st.floats(min_value=low, max_value=1e12),
        st.sampled_from([0.5, 2.0, 1.5, 0.0005, 0.001, 1.0000000001, 8.0]),
    ).filter(lambda v: v > 0 or not exclusive)


# -- nodes --------------------------------------------------------------------------------------
class Scope:
    """The tree or subtree being generated: its parameters and the subtrees it may call."""

    def __init__(self, params: dict[str, Any], callable_subtrees: list[tuple[str, dict[str, Any]]]) -> None:
        self.params = params
        self.subtrees = callable_subtrees

    def param_refs(self) -> list[str]:
        return [f"$params.{p}" for p in self.params]


def value_in(draw: Any, scope: Scope, base: st.SearchStrategy[Any]) -> Any:
    """A value for a field of any type: a literal, a blackboard reference or a parameter."""
    options = [base, refs] + ([st.sampled_from(scope.param_refs())] if scope.params else [])
    return draw(st.one_of(options))


def seconds_in(draw: Any, scope: Scope, *, exclusive: bool = False, allow_ref: bool = False) -> Any:
    options = [non_negative(exclusive)]
    if not exclusive:
        options.append(st.just("$params.n"))  # every scope's n is a duration >= 0
    if allow_ref:
        options.append(refs)
    return draw(st.one_of(options))


@st.composite
def skill_nodes(draw: Any, scope: Scope) -> dict[str, Any]:
    which = draw(
        st.sampled_from(["home", "mpc_grasp", "classify", "move_to", "explore_push", "capture_reference"])
    )
    node: dict[str, Any] = {"skill": which}
    with_: dict[str, Any] = {}
    out: dict[str, Any] = {}
    if which == "mpc_grasp":
        if draw(st.booleans()):
            positive = st.one_of(st.integers(1, MAX_INT), st.floats(min_value=5e-324, max_value=1e18))
            with_["c_desired"] = draw(st.one_of(positive, refs))
        if draw(st.booleans()):
            with_["hold"] = draw(st.booleans())
        if draw(st.booleans()):
            with_["tolerance"] = draw(st.floats(0, 0.5, exclude_min=True))
        if draw(st.booleans()):
            out["width"] = draw(bb_keys)
    elif which == "classify":
        if draw(st.booleans()):
            with_["save_label"] = draw(texts)
        if draw(st.booleans()):
            with_["min_confidence"] = draw(st.one_of(st.floats(0, 1), st.integers(0, 1)))
        if draw(st.booleans()):
            out["label"] = draw(bb_keys)
    elif which == "move_to":
        with_["pose"] = draw(
            st.one_of(
                st.sampled_from(POSES),
                st.lists(finite_floats | st.integers(-(10**6), 10**6), min_size=6, max_size=6),
            )
        )
    elif which == "explore_push":
        with_["axis"] = draw(st.sampled_from(["x", "y"]))
        with_["target_px"] = draw(st.one_of(st.integers(0, 2000), st.floats(0, 2000)))
    elif which == "capture_reference" and draw(st.booleans()):
        with_["frames"] = draw(st.integers(1, 200))
    if with_:
        node["with"] = with_
    if out:
        node["out"] = out
    return node


@st.composite
def leaves(draw: Any, scope: Scope) -> dict[str, Any]:
    kind = draw(st.sampled_from(["skill", "check", "set", "wait", "subtree"]))
    if kind == "skill":
        return draw(skill_nodes(scope))
    if kind == "check":
        op = draw(st.sampled_from(["equals", "not_equals", "in", "less", "greater", "exists"]))
        value: Any
        if op in ("equals", "not_equals"):
            value = value_in(draw, scope, any_values)
        elif op == "in":
            value = draw(st.one_of(st.lists(finite_values, max_size=4), refs))
        elif op in ("less", "greater"):
            value = draw(st.one_of(numbers, refs))
        else:
            value = draw(st.booleans())
        return {"check": {"key": draw(bb_keys), op: value}}
    if kind == "set":
        return {"set": {"key": draw(bb_keys), "value": value_in(draw, scope, any_values)}}
    if kind == "wait":
        return {"wait": {"seconds": seconds_in(draw, scope, allow_ref=True)}}
    if not scope.subtrees:
        return {"wait": {"seconds": 0}}
    name, params = draw(st.sampled_from(scope.subtrees))
    if draw(st.booleans()):
        return {"subtree": name}
    spec: dict[str, Any] = {"use": name}
    with_ = {
        p: (seconds_in(draw, scope) if p == "n" else value_in(draw, scope, any_values))
        for p in params
        if draw(st.booleans())
    }
    if with_:
        spec["with"] = with_
    if draw(st.booleans()):
        spec["remap"] = draw(st.dictionaries(bb_keys, bb_keys, min_size=1, max_size=2))
    return {"subtree": spec}


@st.composite
def nodes(draw: Any, scope: Scope, depth: int = 0) -> dict[str, Any]:
    if depth >= 3 or draw(st.integers(0, 2)) == 0:
        return draw(leaves(scope))
    kind = draw(
        st.sampled_from(
            [
                "sequence",
                "reactive_sequence",
                "selector",
                "fallback",
                "reactive_selector",
                "reactive_fallback",
                "parallel",
                "retry",
                "repeat",
                "timeout",
                "delay",
                "inverter",
                "force_success",
                "force_failure",
                "oneshot",
                "guard",
            ]
        )
    )
    child = nodes(scope, depth + 1)
    if kind in (
        "sequence",
        "reactive_sequence",
        "selector",
        "fallback",
        "reactive_selector",
        "reactive_fallback",
        "parallel",
    ):
        children = draw(st.lists(child, min_size=1, max_size=3))
        body: dict[str, Any] = {"children": children}
        if kind in ("sequence", "selector", "fallback") and draw(st.booleans()):
            body["memory"] = draw(st.booleans())
        if kind == "parallel" and draw(st.booleans()):
            body["success"] = draw(st.sampled_from(["all", "one"]))
        if len(body) == 1 and draw(st.booleans()):
            return {kind: children}  # the list shorthand
        return {kind: body}
    if kind == "guard":
        return {"guard": {"condition": draw(child), "child": draw(child)}}
    fields: dict[str, Any] = {}
    if kind == "retry":
        fields["attempts"] = draw(st.one_of(st.integers(1, 5), st.just(MAX_INT)))
    elif kind == "repeat":
        fields["times"] = draw(st.one_of(st.integers(1, 5), st.just("forever")))
    elif kind == "timeout":
        fields["seconds"] = seconds_in(draw, scope, exclusive=True)
    elif kind == "delay":
        fields["seconds"] = seconds_in(draw, scope)
    if not fields and draw(st.booleans()):
        return {kind: draw(child)}  # the shorthand: the child's mapping as the body
    return {kind: {**fields, "child": draw(child)}}


def named(draw: Any, node: dict[str, Any], label: str) -> dict[str, Any]:
    """The node, sometimes with an explicit name (unique: it ends in its place's label)."""
    if draw(st.booleans()):
        text = draw(st.sampled_from(["n", 'q"uote', "a&b<c>", "é日", " sp ace", "x'y", "json:1", "5"]))
        return {"name": f"{text}·{label}", **node}
    return node


def add_names(draw: Any, node: dict[str, Any], label: str = "r") -> dict[str, Any]:
    kind = next(iter(node))
    body = node[kind]
    if isinstance(body, list):
        node = {kind: [add_names(draw, c, f"{label}.{i}") for i, c in enumerate(body)]}
    elif isinstance(body, dict) and "children" in body:
        body["children"] = [add_names(draw, c, f"{label}.{i}") for i, c in enumerate(body["children"])]
    elif isinstance(body, dict) and kind == "guard":
        body["condition"] = add_names(draw, body["condition"], label + ".c")
        body["child"] = add_names(draw, body["child"], label + ".d")
    elif isinstance(body, dict) and "child" in body:
        body["child"] = add_names(draw, body["child"], label + ".0")
    elif kind not in ("skill", "check", "set", "wait", "subtree") and isinstance(body, dict):
        node = {kind: add_names(draw, body, label + ".0")}  # a decorator's shorthand body
    return named(draw, node, label)


def params_of(draw: Any) -> dict[str, Any]:
    names = draw(
        st.lists(
            st.from_regex(r"[a-z][a-z0-9_]{0,3}", fullmatch=True).filter(lambda p: p != "n"),
            max_size=3,
            unique=True,
        )
    )
    return {"n": draw(non_negative()), **{p: draw(any_values) for p in names}}


@st.composite
def trees(draw: Any) -> dict[str, Any]:
    # local subtrees: each calls only those after it (no cycles); "rub" is also a skill's name
    sub_names = draw(
        st.lists(st.sampled_from(["grasp", "rub", "inner", "sub_2", "home"]), max_size=3, unique=True)
    )
    subtrees: dict[str, Any] = {}
    callable_: list[tuple[str, dict[str, Any]]] = []
    for sname in reversed(sub_names):
        params = params_of(draw)
        sub: dict[str, Any] = {
            "params": params,
            "root": add_names(draw, draw(nodes(Scope(params, list(callable_))))),
        }
        if draw(st.booleans()):
            sub["description"] = draw(texts)
        subtrees[sname] = sub
        callable_.append((sname, params))
    params = params_of(draw)
    tree: dict[str, Any] = {"name": "t"}
    if draw(st.booleans()):
        tree["description"] = draw(texts)
    if draw(st.booleans()):
        tree["rate_hz"] = draw(st.one_of(st.integers(1, 1000), st.floats(1e-3, 1000)))
    tree["params"] = params
    if draw(st.booleans()):
        tree["blackboard"] = draw(st.dictionaries(bb_keys, any_values, max_size=3))
    if subtrees:
        tree["subtrees"] = dict(reversed(list(subtrees.items())))
    # a root with many children: every example holds many leaves, and so many values
    tree["root"] = add_names(
        draw, {"sequence": draw(st.lists(nodes(Scope(params, callable_), 1), min_size=1, max_size=10))}
    )
    return tree


# -- the property -------------------------------------------------------------------------------
def canonical(node: Any) -> Any:
    """A resolved node with BT.CPP's spelling of our kinds (see the module docstring)."""
    if isinstance(node, list):
        return [canonical(n) for n in node]
    if not isinstance(node, dict) or len(node) != 1:
        return node
    kind, body = next(iter(node.items()))
    if not isinstance(body, dict) or "name" not in body:
        return node
    body = dict(body)
    kind = {"fallback": "selector", "reactive_fallback": "reactive_selector"}.get(kind, kind)
    if body.pop("memory", True) is False:
        kind = "reactive_" + kind
    if kind == "parallel" and body.get("success") == "all":
        del body["success"]
    for slot in ("child", "condition"):
        if slot in body:
            body[slot] = canonical(body[slot])
    if "children" in body:
        body["children"] = canonical(body["children"])
    return {kind: body}


def resolved_text(tree: Any) -> str:
    data = tree.resolved()
    data["root"] = canonical(data["root"])
    return yaml.safe_dump(data, sort_keys=True, allow_unicode=True, width=10**6)  # nan reads .nan


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("roundtrip")


@settings(
    max_examples=100,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
@given(tree=trees())
def test_a_tree_survives_btcpp_xml(tree: dict[str, Any], folder: Path) -> None:
    path = folder / "t.yaml"
    path.write_text(yaml.safe_dump(tree, sort_keys=False, allow_unicode=True), encoding="utf-8")
    loader = lambda: TreeLoader(REGISTRY, CONFIG)  # noqa: E731
    original = loader().load(path)
    xml = export_tree(str(path), loader, REGISTRY)
    back_text = imported_tree(xml.encode("utf-8"), str(folder / "t.xml"), REGISTRY, CONFIG, folder)
    back = loader().load_text(back_text, "back.yaml", base_dir=folder)
    assert resolved_text(back) == resolved_text(original), xml
