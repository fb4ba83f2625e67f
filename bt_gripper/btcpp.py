"""BehaviorTree.CPP v4 XML (what Groot2 opens) from our tree files, and back.

Export (``show TREE --format btcpp``) writes ``<root BTCPP_format="4">`` with one
``<BehaviorTree ID>`` for the tree and one per local subtree, and a ``<TreeNodesModel>`` built
from the skill manifests (each port's type, default and description) plus a ``<SubTree>`` model
per tree giving its parameters as input ports with their defaults. The mapping follows BT.CPP's
conventions:

- composites and decorators use BT.CPP's built-in names where the semantics match
  (``Sequence``, ``ReactiveSequence``, ``Fallback``, ``ReactiveFallback``, ``Parallel`` with
  ``success_count``/``failure_count``, ``RetryUntilSuccessful``, ``Repeat``, ``Timeout msec``,
  ``Delay delay_msec``, ``Inverter``, ``ForceSuccess``, ``ForceFailure``, ``RunOnce``,
  ``SetBlackboard``); the rest are ours and modelled (``Check``, ``Guard``, ``Wait``);
- a skill is a node named by the skill (``<mpc_grasp c_desired="5500"/>``); its outputs are
  output ports remapped to blackboard keys (``width="{grasp.width_mm}"``);
- a tree parameter is a port of its ``SubTree``: ``$params.depth_mm`` is written ``{depth_mm}``
  (the subtree's own entry, as in BT.CPP), ``with:`` values are the SubTree's port values and
  ``remap:`` entries are ports remapped to the caller's keys (``inner.key="{outer.key}"``). Our
  subtrees share one blackboard, so every SubTree carries ``_autoremap="true"``;
- a subtree in another tree file is a SubTree of that tree's name with an ``<include>`` of the
  same file name ending in ``.xml`` (export that tree too);
- tree description, rate and initial blackboard are ``<MetadataFields>`` of the tree's model.

Literals: numbers and booleans as BT.CPP writes them, text as is, and anything else (lists,
mappings, text that would read as a number) as ``json:`` followed by JSON.

Import (``import-btcpp FILE.xml``) reads such XML, written with our node and skill names (or
BT.CPP's equivalents above), back to a tree file; unknown nodes, ports and values are reported
as ``FILE:line:col`` errors, all of them in one pass.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from xml.parsers import expat
from xml.sax.saxutils import escape, quoteattr

import yaml

from .errors import Diagnostic, InputError

BB_REF_RE = re.compile(r"^\{\s*([^{}\s]+)\s*\}$")
PARAM_RE = re.compile(r"^\$params\.([A-Za-z_][A-Za-z0-9_]*)$")
NODE_KINDS = (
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
    "skill",
    "check",
    "set",
    "wait",
    "subtree",
)
COMPOSITE_XML = {
    "sequence": "Sequence",
    "reactive_sequence": "ReactiveSequence",
    "selector": "Fallback",
    "fallback": "Fallback",
    "reactive_selector": "ReactiveFallback",
    "reactive_fallback": "ReactiveFallback",
}
COMPOSITE_KIND = {
    "Sequence": "sequence",
    "ReactiveSequence": "reactive_sequence",
    "Fallback": "selector",
    "ReactiveFallback": "reactive_selector",
}
SIMPLE_DECORATORS = {
    "inverter": "Inverter",
    "force_success": "ForceSuccess",
    "force_failure": "ForceFailure",
}
BUILTIN_IDS = {
    *COMPOSITE_KIND,
    "Parallel",
    "Inverter",
    "ForceSuccess",
    "ForceFailure",
    "RunOnce",
    "RetryUntilSuccessful",
    "Repeat",
    "Timeout",
    "Delay",
    "SetBlackboard",
    "SubTree",
}
CHECK_OPS = ("equals", "not_equals", "in", "less", "greater", "exists")
PARAM_XML_TYPE = {
    "number": "double",
    "integer": "int",
    "boolean": "bool",
    "string": "std::string",
    "pose": "std::string",
    "list": "std::vector<std::string>",
}
# Our own node models (BT.CPP has no exact equivalent); the decorator fallbacks are used when
# a duration is not a literal in whole milliseconds.
OWN_MODELS = (
    (
        "Condition",
        "Check",
        [("input_port", "key", "std::string", "blackboard key to test")]
        + [("input_port", op, "BT::Any", f"'{op}' test (give exactly one)") for op in CHECK_OPS],
    ),
    ("Control", "Guard", []),
    ("Action", "Wait", [("input_port", "seconds", "double", "tree time to wait [s]")]),
    ("Decorator", "timeout", [("input_port", "seconds", "double", "halt the child after this [s]")]),
    ("Decorator", "delay", [("input_port", "seconds", "double", "wait before the child [s]")]),
)


class ExportError(ValueError):
    """A tree that has no faithful BT.CPP XML form (with where)."""


# -- literals ---------------------------------------------------------------------------------
def literal(value: Any) -> str:
    """A YAML value as an XML attribute value (see the module docstring)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float) and math.isfinite(value):
        return repr(value)
    if isinstance(value, str):
        if BB_REF_RE.match(value):
            return value  # a blackboard pointer, as BT.CPP writes it
        if value.startswith("json:") or _reads_as_other(value):
            return "json:" + json.dumps(value)
        return value
    return "json:" + json.dumps(value, separators=(",", ":"))


def _reads_as_other(text: str) -> bool:
    try:
        back = yaml.safe_load(text)
    except yaml.YAMLError:
        return True
    return back != text or not isinstance(back, str)


def parse_literal(text: str, typ: str | None = None) -> Any:
    """An attribute value back to a YAML value; ``typ`` is a manifest type when known."""
    if text.startswith("json:"):
        return json.loads(text[5:])
    if text.startswith("$") or BB_REF_RE.match(text):
        return text
    if typ == "string" or (typ == "pose" and not text.lstrip().startswith("[")):
        return text
    if typ == "list" and ";" in text:
        return [parse_literal(part) for part in text.split(";")]
    if typ == "boolean":
        low = text.strip().lower()
        if low in ("true", "1"):
            return True
        if low in ("false", "0"):
            return False
        raise ValueError(f"expected true or false, got '{text}'")
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        return text
    if typ in ("number", "integer") and not (isinstance(value, (int, float)) and not isinstance(value, bool)):
        raise ValueError(f"expected a number, got '{text}'")
    if isinstance(value, (bool, int, float)) or value is None or isinstance(value, (list, dict)):
        return value
    return text


# -- export -----------------------------------------------------------------------------------
@dataclass
class _Doc:
    """One BehaviorTree being written: its params (written as ``{name}``) and owner file."""

    tree_id: str
    params: dict[str, Any]
    file: Path


@dataclass
class _Exporter:
    registry: Any
    loader_factory: Any
    main_file: Path
    trees: list[str] = field(default_factory=list)  # BehaviorTree XML blocks
    includes: dict[str, str] = field(default_factory=dict)  # include path -> tree ID
    models: dict[str, str] = field(default_factory=dict)  # SubTree ID -> model XML
    used_skills: set[str] = field(default_factory=set)

    def value(self, v: Any, doc: _Doc, where: str) -> str:
        if isinstance(v, str):
            m = PARAM_RE.match(v)
            if m:
                if m.group(1) not in doc.params:
                    raise ExportError(f"{where}: '{v}' is not a parameter of '{doc.tree_id}'")
                return "{" + m.group(1) + "}"
            ref = BB_REF_RE.match(v)
            if ref and ref.group(1) in doc.params:
                raise ExportError(
                    f"{where}: blackboard key '{ref.group(1)}' has the name of a parameter of "
                    f"'{doc.tree_id}'; in BT.CPP XML both read {v} (rename one)"
                )
        return literal(v)

    def node(self, y: Any, doc: _Doc, depth: int, where: str) -> list[str]:
        pad = "  " * depth
        if not isinstance(y, dict):
            raise ExportError(f"{where}: a node must be a mapping")
        kinds = [k for k in y if k in NODE_KINDS]
        kind = kinds[0]
        body = y[kind]
        attrs: list[tuple[str, str]] = []
        name = y.get("name")
        if name is None and isinstance(body, dict) and kind not in ("skill", "subtree"):
            name = body.get("name")
        if name is None and kind in ("fallback", "reactive_fallback"):
            name = kind  # the alias is the default name; BT.CPP's Fallback reads back as selector
        if name is not None:
            attrs.append(("name", str(name)))
        children: list[Any] = []
        tag: str
        if kind in COMPOSITE_XML or kind == "parallel":
            if isinstance(body, list):
                children = body
                body = {}
            else:
                children = body.get("children") or []
            if kind == "parallel":
                tag = "Parallel"
                one = body.get("success") == "one"
                attrs += [("success_count", "1" if one else "-1"), ("failure_count", "1")]
            else:
                tag = COMPOSITE_XML[kind]
                if body.get("memory") is False and kind in ("sequence", "selector", "fallback"):
                    tag = "Reactive" + tag  # memory: false is the reactive kind
        elif kind == "guard":
            tag = "Guard"
            children = [body["condition"], body["child"]]
        elif kind in SIMPLE_DECORATORS or kind in ("retry", "repeat", "timeout", "delay", "oneshot"):
            child = body.get("child") if isinstance(body, dict) and "child" in body else body
            children = [child]
            if kind in SIMPLE_DECORATORS:
                tag = SIMPLE_DECORATORS[kind]
            elif kind == "oneshot":
                tag = "RunOnce"
                attrs.append(("then_skip", "false"))
            elif kind == "retry":
                tag = "RetryUntilSuccessful"
                attrs.append(("num_attempts", self.value(body["attempts"], doc, where)))
            elif kind == "repeat":
                tag = "Repeat"
                times = body["times"]
                attrs.append(("num_cycles", "-1" if times == "forever" else self.value(times, doc, where)))
            else:
                seconds = body["seconds"]
                ms = _whole_ms(seconds)
                if ms is None:
                    tag = kind
                    attrs.append(("seconds", self.value(seconds, doc, where)))
                else:
                    tag = "Timeout" if kind == "timeout" else "Delay"
                    attrs.append(("msec" if kind == "timeout" else "delay_msec", str(ms)))
        elif kind == "skill":
            tag = str(body)
            self.used_skills.add(tag)
            manifest = _manifest(self.registry, tag)
            for p, v in (y.get("with") or {}).items():
                attrs.append((str(p), self.value(v, doc, f"{where}.with.{p}")))
            if manifest is not None:
                outs = y.get("out") or {}
                for port, info in manifest.outputs.items():
                    attrs.append((port, "{" + str(outs.get(port, info.key)) + "}"))
        elif kind == "check":
            tag = "Check"
            attrs += [(k, self.value(v, doc, f"{where}.check.{k}")) for k, v in body.items() if k != "name"]
        elif kind == "set":
            tag = "SetBlackboard"
            attrs += [
                ("value", self.value(body["value"], doc, f"{where}.set.value")),
                ("output_key", str(body["key"])),
            ]
        elif kind == "wait":
            tag = "Wait"
            attrs.append(("seconds", self.value(body["seconds"], doc, f"{where}.wait.seconds")))
        else:  # subtree
            tag = "SubTree"
            spec = body if isinstance(body, dict) else {"use": body}
            use = str(spec["use"])
            with_ = spec.get("with", y.get("with")) or {}
            remap = spec.get("remap", y.get("remap")) or {}
            attrs.insert(0, ("ID", self.subtree_id(use, doc)))
            attrs += [(str(p), self.value(v, doc, f"{where}.with.{p}")) for p, v in with_.items()]
            attrs += [(str(inner), "{" + str(outer) + "}") for inner, outer in remap.items()]
            attrs.append(("_autoremap", "true"))
        head = f"{pad}<{tag}" + "".join(f" {k}={quoteattr(v)}" for k, v in attrs)
        if not children:
            return [head + "/>"]
        out = [head + ">"]
        for i, child in enumerate(children):
            out += self.node(child, doc, depth + 1, f"{where}/{i}")
        out.append(f"{pad}</{tag}>")
        return out

    def local_id(self, name: str) -> str:
        """A local subtree's BehaviorTree ID: its name, unless a node model has that ID (BT.CPP
        and Groot2 keep one namespace of IDs), then with ``_subtree`` appended."""
        taken = {m.name for m in self.registry.manifests()} | {ident for _, ident, _ in OWN_MODELS}
        return f"{name}_subtree" if name in taken or name in BUILTIN_IDS else name

    def subtree_id(self, use: str, doc: _Doc) -> str:
        local = self.local_subtrees(doc.file)
        if use in local:
            return self.local_id(use)
        path = _find_subtree_file(use, doc.file, self.loader_factory)
        raw = _read_yaml(path)
        tree_id = str(raw.get("name", path.stem))
        include = (
            use[: -len(Path(use).suffix)] + ".xml" if Path(use).suffix in (".yaml", ".yml") else use + ".xml"
        )
        self.includes[include] = tree_id
        self.models.setdefault(tree_id, _subtree_model(tree_id, raw))
        return tree_id

    def local_subtrees(self, file: Path) -> dict[str, Any]:
        return dict(_read_yaml(file).get("subtrees") or {})

    def behavior_tree(self, name: str, owner: dict[str, Any], file: Path, *, main: bool = False) -> None:
        tree_id = name if main else self.local_id(name)
        doc = _Doc(tree_id, dict(owner.get("params") or {}), file)
        lines = [f"  <BehaviorTree ID={quoteattr(tree_id)}>"]
        lines += self.node(owner["root"], doc, 2, tree_id)
        lines.append("  </BehaviorTree>")
        self.trees.append("\n".join(lines))
        self.models[tree_id] = _subtree_model(tree_id, owner, name if name != tree_id else None)


def _whole_ms(seconds: Any) -> int | None:
    if isinstance(seconds, bool) or not isinstance(seconds, (int, float)):
        return None
    ms = seconds * 1000.0
    return round(ms) if abs(ms - round(ms)) < 1e-6 else None


def _read_yaml(path: Path) -> dict[str, Any]:
    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    return data if isinstance(data, dict) else {}


def _find_subtree_file(use: str, including: Path, loader_factory: Any) -> Path:
    pathlike = use.endswith((".yaml", ".yml")) or "/" in use
    if pathlike and (including.parent / use).is_file():
        return (including.parent / use).resolve()
    return loader_factory().find_tree(use)


def _subtree_model(tree_id: str, owner: dict[str, Any], yaml_name: str | None = None) -> str:
    lines = [f"    <SubTree ID={quoteattr(tree_id)}>"]
    for p, v in (owner.get("params") or {}).items():
        lines.append(f"      <input_port name={quoteattr(str(p))} default={quoteattr(literal(v))}/>")
    meta = []
    if yaml_name:
        meta.append(("subtree_name", yaml_name))  # the tree file's name of this subtree
    if owner.get("description"):
        meta.append(("description", str(owner["description"]).strip()))
    if owner.get("rate_hz") is not None:
        meta.append(("rate_hz", literal(owner["rate_hz"])))
    if owner.get("blackboard"):
        meta.append(("blackboard", "json:" + json.dumps(owner["blackboard"], separators=(",", ":"))))
    if meta:
        lines.append("      <MetadataFields>")
        lines += [f"        <Metadata {k}={quoteattr(v)}/>" for k, v in meta]
        lines.append("      </MetadataFields>")
    lines.append("    </SubTree>")
    return "\n".join(lines)


def _port_description(desc: str, unit: str | None) -> str:
    return escape(desc + (f" [{unit}]" if unit else ""))


def nodes_model(registry: Any) -> list[str]:
    """``<TreeNodesModel>`` entries of every registered skill and of our own node kinds."""
    lines = []
    for m in registry.manifests():
        lines.append(f"    <Action ID={quoteattr(m.name)}>")
        for p, param in m.params.items():
            attrs = f" name={quoteattr(p)} type={quoteattr(PARAM_XML_TYPE.get(param.type, 'std::string'))}"
            if not param.required and param.default is not None:
                attrs += f" default={quoteattr(literal(param.default))}"
            lines.append(
                f"      <input_port{attrs}>{_port_description(param.description, param.unit)}</input_port>"
            )
        for direction, ports in (("input_port", m.inputs), ("output_port", m.outputs)):
            for p, port in ports.items():
                key = quoteattr("{" + port.key + "}")
                lines.append(
                    f'      <{direction} name={quoteattr(p)} type="BT::Any" default={key}>'
                    f"{_port_description(port.description, None)}</{direction}>"
                )
        lines.append("    </Action>")
    for category, ident, ports in OWN_MODELS:
        lines.append(f"    <{category} ID={quoteattr(ident)}>")
        for direction, p, typ, desc in ports:
            lines.append(
                f"      <{direction} name={quoteattr(p)} type={quoteattr(typ)}>{escape(desc)}</{direction}>"
            )
        lines.append(f"    </{category}>")
    return lines


def export_tree(name: str, loader_factory: Any, registry: Any) -> str:
    """BT.CPP v4 XML of the tree file ``name`` (validated first: a bad tree raises InputError)."""
    loader = loader_factory()
    loader.load(name)  # every error of the tree, located, before anything is written
    path = loader_factory().find_tree(name)
    raw = _read_yaml(path)
    ex = _Exporter(registry, loader_factory, path)
    tree_id = str(raw["name"])
    local = dict(raw.get("subtrees") or {})
    if tree_id in local:
        raise InputError([Diagnostic(str(path), 1, 1, f"a local subtree has the tree's name '{tree_id}'")])
    try:
        ex.behavior_tree(tree_id, raw, path, main=True)
        for sub_name, owner in local.items():
            ex.behavior_tree(str(sub_name), owner, path)
    except ExportError as exc:
        raise InputError([Diagnostic(str(path), 1, 1, f"cannot write BT.CPP XML: {exc}")]) from None
    out = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<root BTCPP_format="4" main_tree_to_execute={quoteattr(tree_id)}>',
    ]
    out += [f"  <include path={quoteattr(p)}/>" for p in ex.includes]
    out += ex.trees
    out.append("  <TreeNodesModel>")
    out += list(ex.models.values())
    out += nodes_model(registry)
    out.append("  </TreeNodesModel>")
    out.append("</root>")
    return "\n".join(out) + "\n"


# -- import -----------------------------------------------------------------------------------
@dataclass
class _El:
    tag: str
    attrs: dict[str, str]
    line: int
    col: int
    children: list[_El] = field(default_factory=list)
    text: str = ""


def parse_xml(text: str, filename: str) -> _El:
    """The XML as elements with their 1-based line and column (XML errors located)."""
    parser = expat.ParserCreate()
    stack: list[_El] = []
    root: list[_El] = []

    def start(tag: str, attrs: dict[str, str]) -> None:
        el = _El(tag, dict(attrs), parser.CurrentLineNumber, parser.CurrentColumnNumber + 1)
        if stack:
            stack[-1].children.append(el)
        else:
            root.append(el)
        stack.append(el)

    def end(tag: str) -> None:
        stack.pop()

    def chars(data: str) -> None:
        if stack:
            stack[-1].text += data

    parser.StartElementHandler = start
    parser.EndElementHandler = end
    parser.CharacterDataHandler = chars
    try:
        parser.Parse(text, True)
    except expat.ExpatError as exc:
        raise InputError(
            [
                Diagnostic(
                    filename,
                    exc.lineno,
                    exc.offset + 1,
                    f"not well-formed XML: {expat.ErrorString(exc.code)}",
                )
            ]
        ) from None
    return root[0]


class _Importer:
    def __init__(self, filename: str, text: str, registry: Any) -> None:
        self.filename = filename
        self.lines = text.splitlines()
        self.registry = registry
        self.errors: list[Diagnostic] = []
        self.models: dict[str, dict[str, Any]] = {}  # SubTree ID -> {params, meta}
        self.tree_ids: set[str] = set()
        self.includes: dict[str, str] = {}  # tree ID -> use

    def err(self, el: _El, message: str, attr: str | None = None) -> None:
        line, col = el.line, el.col
        if attr is not None and 0 < line <= len(self.lines):
            # the attribute's own column when it is on the element's first line
            m = re.search(r"\b" + re.escape(attr) + r"\s*=", self.lines[line - 1][col - 1 :])
            if m:
                col += m.start()
        self.errors.append(Diagnostic(self.filename, line, col, message))

    def value(self, el: _El, attr: str, params: dict[str, Any], typ: str | None = None) -> Any:
        text = el.attrs[attr]
        ref = BB_REF_RE.match(text)
        if ref and ref.group(1) in params:
            return f"$params.{ref.group(1)}"
        try:
            return parse_literal(text, typ)
        except (ValueError, json.JSONDecodeError) as exc:
            self.err(el, f"{el.tag}.{attr}: {exc}", attr)
            return text

    def check_attrs(self, el: _El, allowed: tuple[str, ...] | list[str]) -> None:
        for a in el.attrs:
            if a not in allowed:
                hint = _did_you_mean(a, [x for x in allowed if x != "name"])
                self.err(el, f"{el.tag}: unknown port '{a}'{hint}", a)

    def node(self, el: _El, params: dict[str, Any]) -> dict[str, Any] | None:
        tag = el.tag
        kids = el.children
        name = el.attrs.get("name")
        out: dict[str, Any]
        if tag == "Action" or tag == "Condition" or tag == "Control" or tag == "Decorator":
            if "ID" not in el.attrs:
                self.err(el, f"<{tag}> without ID")
                return None
            el = _El(el.attrs["ID"], {k: v for k, v in el.attrs.items() if k != "ID"}, el.line, el.col, kids)
            tag = el.tag
        if tag in COMPOSITE_KIND or tag == "Parallel":
            self.check_attrs(
                el, ("name", "success_count", "failure_count") if tag == "Parallel" else ("name",)
            )
            children = [c for c in (self.node(k, params) for k in kids) if c is not None]
            if not kids:
                self.err(el, f"{tag}: needs at least one child")
                return None
            body: dict[str, Any] = {}
            if name is not None:
                body["name"] = name
            if tag == "Parallel":
                sc, fc = el.attrs.get("success_count", "-1"), el.attrs.get("failure_count", "1")
                if fc != "1" or sc not in ("-1", "1"):
                    self.err(
                        el,
                        "Parallel: only success_count -1 (all) or 1 (one) with failure_count 1 "
                        "have a tree form",
                        "success_count",
                    )
                if sc == "1":
                    body["success"] = "one"
                kind = "parallel"
            else:
                kind = COMPOSITE_KIND[tag]
                if name == kind.replace("selector", "fallback") and "Fallback" in tag:
                    kind = name  # the alias written by the export under its default name
                    body.pop("name")
            body["children"] = children
            return {kind: body}
        decorators = {
            "Inverter": ("inverter", ()),
            "ForceSuccess": ("force_success", ()),
            "ForceFailure": ("force_failure", ()),
            "RunOnce": ("oneshot", ("then_skip",)),
            "RetryUntilSuccessful": ("retry", ("num_attempts",)),
            "Repeat": ("repeat", ("num_cycles",)),
            "Timeout": ("timeout", ("msec",)),
            "Delay": ("delay", ("delay_msec",)),
            "timeout": ("timeout", ("seconds",)),
            "delay": ("delay", ("seconds",)),
        }
        if tag in decorators:
            kind, ports = decorators[tag]
            self.check_attrs(el, ("name", *ports))
            if len(kids) != 1:
                self.err(el, f"{tag}: expected exactly one child, got {len(kids)}")
                return None
            child = self.node(kids[0], params)
            body = {"name": name} if name is not None else {}
            for p in ports:
                if p not in el.attrs:
                    if p != "then_skip":
                        self.err(el, f"{tag}: missing port '{p}'")
                    continue
                v = self.value(el, p, params, None if p == "then_skip" else "number")
                if p == "then_skip":
                    if v not in (False, "false"):
                        self.err(el, 'RunOnce: only then_skip="false" (oneshot) has a tree form', p)
                elif p == "num_attempts":
                    body["attempts"] = v
                elif p == "num_cycles":
                    body["times"] = "forever" if v == -1 else v
                elif p in ("msec", "delay_msec"):
                    body["seconds"] = v / 1000.0 if isinstance(v, (int, float)) else v
                    if isinstance(v, (int, float)) and float(body["seconds"]).is_integer():
                        body["seconds"] = int(body["seconds"])
                else:
                    body["seconds"] = v
            if child is None:
                return None
            body["child"] = child
            return {kind: body}
        if tag == "Guard":
            self.check_attrs(el, ("name",))
            if len(kids) != 2:
                self.err(el, f"Guard: expected two children (condition, child), got {len(kids)}")
                return None
            cond, child = self.node(kids[0], params), self.node(kids[1], params)
            if cond is None or child is None:
                return None
            return {"guard": {**({"name": name} if name else {}), "condition": cond, "child": child}}
        if tag == "Check":
            self.check_attrs(el, ("name", "key", *CHECK_OPS))
            ops = [k for k in el.attrs if k in CHECK_OPS]
            if "key" not in el.attrs or len(ops) != 1:
                self.err(el, f"Check: needs 'key' and exactly one of {', '.join(CHECK_OPS)}")
                return None
            out = {"check": {"key": el.attrs["key"], ops[0]: self.value(el, ops[0], params)}}
        elif tag == "SetBlackboard":
            self.check_attrs(el, ("name", "value", "output_key"))
            if "value" not in el.attrs or "output_key" not in el.attrs:
                self.err(el, "SetBlackboard: needs 'value' and 'output_key'")
                return None
            key = el.attrs["output_key"]
            m = BB_REF_RE.match(key)
            out = {"set": {"key": m.group(1) if m else key, "value": self.value(el, "value", params)}}
        elif tag == "Wait":
            self.check_attrs(el, ("name", "seconds"))
            if "seconds" not in el.attrs:
                self.err(el, "Wait: missing port 'seconds'")
                return None
            out = {"wait": {"seconds": self.value(el, "seconds", params, "number")}}
        elif tag == "SubTree":
            out = self.subtree(el, params)
            if out is None:
                return None
        else:
            manifest = _manifest(self.registry, tag)
            if manifest is None:
                known = [m.name for m in self.registry.manifests()] + [
                    *COMPOSITE_KIND,
                    "Parallel",
                    *decorators,
                    "Guard",
                    "Check",
                    "SetBlackboard",
                    "Wait",
                    "SubTree",
                ]
                self.err(el, f"unknown node '{tag}'{_did_you_mean(tag, known)}")
                return None
            out = self.skill(el, manifest, params)
        if kids and tag not in ("SubTree",):
            self.err(kids[0], f"{tag}: a leaf has no children")
        if name is not None:
            out["name"] = name
        return out

    def skill(self, el: _El, manifest: Any, params: dict[str, Any]) -> dict[str, Any]:
        out: dict[str, Any] = {"skill": manifest.name}
        with_: dict[str, Any] = {}
        outs: dict[str, str] = {}
        allowed = ["name", *manifest.params, *manifest.inputs, *manifest.outputs]
        self.check_attrs(el, allowed)
        for a in el.attrs:
            if a in manifest.params:
                with_[a] = self.value(el, a, params, manifest.params[a].type)
            elif a in manifest.outputs:
                m = BB_REF_RE.match(el.attrs[a])
                if not m:
                    self.err(el, f"{manifest.name}.{a}: an output port takes a blackboard key {{key}}", a)
                elif m.group(1) != manifest.outputs[a].key:
                    outs[a] = m.group(1)
            elif a in manifest.inputs:
                m = BB_REF_RE.match(el.attrs[a])
                if not m or m.group(1) != manifest.inputs[a].key:
                    self.err(
                        el,
                        f"{manifest.name}.{a}: this input is read from {{{manifest.inputs[a].key}}}; "
                        "it cannot be remapped",
                        a,
                    )
        if with_:
            out["with"] = with_
        if outs:
            out["out"] = outs
        return out

    def subtree(self, el: _El, params: dict[str, Any]) -> dict[str, Any] | None:
        ident = el.attrs.get("ID")
        if ident is None:
            self.err(el, "SubTree without ID")
            return None
        if ident in self.tree_ids:
            use = self.tree_name(ident)
        elif ident in self.includes:
            use = self.includes[ident]
        else:
            self.err(
                el,
                f"SubTree '{ident}': no BehaviorTree or <include> defines it"
                f"{_did_you_mean(ident, sorted(self.tree_ids))}",
                "ID",
            )
            return None
        model = self.models.get(ident, {"params": {}})
        with_: dict[str, Any] = {}
        remap: dict[str, str] = {}
        for a, text in el.attrs.items():
            if a in ("ID", "name", "_autoremap"):
                continue
            if a in model["params"]:
                with_[a] = self.value(el, a, params)
            else:
                m = BB_REF_RE.match(text)
                if m and not a.startswith("_"):
                    remap[a] = m.group(1)
                else:
                    self.err(
                        el,
                        f"SubTree '{ident}': unknown port '{a}'"
                        f"{_did_you_mean(a, list(model['params']))} (a remap takes {{key}})",
                        a,
                    )
        body: dict[str, Any] = {"use": use}
        if with_:
            body["with"] = with_
        if remap:
            body["remap"] = remap
        return {"subtree": body}

    def tree_name(self, ident: str) -> str:
        """The tree file's name of BehaviorTree ``ident`` (the export's ``subtree_name``)."""
        meta = self.models.get(ident, {}).get("meta", {})
        return str(meta.get("subtree_name") or ident)

    def model(self, el: _El) -> None:
        ident = el.attrs.get("ID", "")
        params: dict[str, Any] = {}
        meta: dict[str, Any] = {}
        for c in el.children:
            if c.tag == "input_port" and "name" in c.attrs:
                params[c.attrs["name"]] = parse_literal(c.attrs["default"]) if "default" in c.attrs else None
            elif c.tag == "MetadataFields":
                for m in c.children:
                    for k, v in m.attrs.items():
                        meta[k] = parse_literal(v) if k not in ("description", "subtree_name") else v
        self.models[ident] = {"params": params, "meta": meta}


def _manifest(registry: Any, name: str) -> Any:
    """The manifest of skill ``name`` (None if no such skill)."""
    return next((m for m in registry.manifests() if m.name == name), None)


def _did_you_mean(word: str, options: list[str]) -> str:
    import difflib

    close = difflib.get_close_matches(word, options, n=1)
    return f" (did you mean '{close[0]}'?)" if close else ""


def import_xml(text: str, filename: str, registry: Any) -> dict[str, Any]:
    """The tree file (as plain data) of BT.CPP v4 XML; InputError with every located error."""
    root = parse_xml(text, filename)
    imp = _Importer(filename, text, registry)
    if root.tag != "root":
        raise InputError([Diagnostic(filename, root.line, root.col, f"expected <root>, got <{root.tag}>")])
    if root.attrs.get("BTCPP_format") != "4":
        imp.err(
            root,
            'expected BTCPP_format="4" on <root>',
            "BTCPP_format" if "BTCPP_format" in root.attrs else None,
        )
    trees = [c for c in root.children if c.tag == "BehaviorTree"]
    for c in root.children:
        if c.tag == "TreeNodesModel":
            for m in c.children:
                if m.tag == "SubTree":
                    imp.model(m)
        elif c.tag == "include":
            path = c.attrs.get("path", "")
            use = path[:-4] + ".yaml" if path.endswith(".xml") else path
            # the included file's tree: by the SubTree model of the same stem, else the stem
            ident = Path(path).stem
            imp.includes[ident] = use
        elif c.tag != "BehaviorTree":
            imp.err(c, f"unexpected <{c.tag}> in <root>")
    # an include whose tree has another name than its file: matched through the models
    for ident in imp.models:
        if (
            ident not in {t.attrs.get("ID") for t in trees}
            and ident not in imp.includes
            and len(imp.includes) == 1
        ):
            imp.includes[ident] = next(iter(imp.includes.values()))
    imp.tree_ids = {t.attrs.get("ID", "") for t in trees}
    main = root.attrs.get("main_tree_to_execute") or (trees[0].attrs.get("ID") if trees else None)
    if not trees:
        imp.err(root, "no <BehaviorTree>")
        raise InputError(imp.errors)
    if main not in imp.tree_ids:
        imp.err(root, f"main_tree_to_execute '{main}' is not a BehaviorTree ID", "main_tree_to_execute")
        raise InputError(imp.errors)
    out: dict[str, Any] = {}
    subtrees: dict[str, Any] = {}
    for t in trees:
        ident = t.attrs.get("ID", "")
        model = imp.models.get(ident, {"params": {}, "meta": {}})
        if len(t.children) != 1:
            imp.err(t, f"BehaviorTree '{ident}': expected exactly one root node, got {len(t.children)}")
            continue
        root_node = imp.node(t.children[0], model["params"])
        entry: dict[str, Any] = {}
        meta = model.get("meta", {})
        if ident == main:
            entry["name"] = ident
        if meta.get("description"):
            entry["description"] = meta["description"]
        if ident == main and meta.get("rate_hz") is not None:
            entry["rate_hz"] = meta["rate_hz"]
        if model["params"]:
            entry["params"] = model["params"]
        if ident == main and meta.get("blackboard"):
            entry["blackboard"] = meta["blackboard"]
        entry["root"] = root_node
        if ident == main:
            out = entry
        else:
            subtrees[imp.tree_name(ident)] = entry
    if imp.errors:
        raise InputError(sorted(set(imp.errors), key=lambda d: (d.line, d.col, d.message)))
    if subtrees:
        root_node = out.pop("root")
        out["subtrees"] = subtrees
        out["root"] = root_node
    return out


def write_btcpp(args: Any, loader_factory: Any) -> int:
    """``show TREE --format btcpp [--output FILE]``: the XML to FILE or stdout; exit status."""
    from .engine.registry import builtin_registry

    text = export_tree(args.tree, loader_factory, builtin_registry())
    if args.output:
        Path(args.output).write_text(text, encoding="utf-8")
        print(f"wrote {args.output}")
    else:
        print(text, end="")
    return 0


def dump_yaml(tree: dict[str, Any]) -> str:
    return yaml.safe_dump(tree, sort_keys=False, allow_unicode=True, width=110)


__all__ = ["export_tree", "import_xml", "literal", "nodes_model", "parse_literal"]
