"""BehaviorTree.CPP v4 XML (what Groot2 opens) from our tree files, and back.

Export (``show TREE --format btcpp``) walks the tree files the loader read and validated and
writes ``<root BTCPP_format="4">`` with one ``<BehaviorTree ID>`` for the tree and one per local
subtree, and a ``<TreeNodesModel>`` made from the registry's manifests: every skill and every
node kind of ours that BT.CPP has no built-in for, with its ports (type, default, description),
so that Groot2 shows them, plus a ``<SubTree>`` model per tree giving its parameters as input
ports with their defaults. Kinds, categories, parameters and children come from the registry;
this module knows only which of BT.CPP's built-ins each of our kinds is written as
(:data:`NATIVES`). The mapping follows BT.CPP's conventions:

- composites and decorators use BT.CPP's built-in names where the semantics match
  (``Sequence``, ``ReactiveSequence``, ``Fallback``, ``ReactiveFallback``, ``Parallel`` with
  ``success_count``/``failure_count``, ``RetryUntilSuccessful``, ``Repeat``, ``Timeout msec``,
  ``Delay delay_msec``, ``Inverter``, ``ForceSuccess``, ``ForceFailure``, ``RunOnce``,
  ``SetBlackboard``); the rest are ours and modelled (``Check``, ``Guard``, ``Wait``);
- ``memory: false`` is BT.CPP's reactive kind and ``fallback`` its ``Fallback``: such a node is
  written with its name (the loader's default one if it has none), so that its path stays;
- a duration is ``Timeout msec``/``Delay delay_msec`` when whole milliseconds read back as the
  same value and type (an int of seconds, a float that is not a whole second) and fit the
  port's C++ ``unsigned``, else our own ``timeout``/``delay`` with ``seconds``; likewise a count
  beyond a C++ ``int`` is our own ``Retry attempts``/``repeat times``;
- a skill is a node named by the skill (``<mpc_grasp c_desired="5500"/>``); its outputs are
  output ports remapped to blackboard keys (``width="{grasp.width_mm}"``);
- a tree parameter is a port of its ``SubTree``: ``$params.depth_mm`` is written ``{depth_mm}``
  (the subtree's own entry, as in BT.CPP), ``with:`` values are the SubTree's port values and
  ``remap:`` entries are ports remapped to the caller's keys (``inner.key="{outer.key}"``). Our
  subtrees share one blackboard, so every SubTree carries ``_autoremap="true"``;
- a subtree in another tree file is a SubTree of that tree's name with an ``<include>`` of the
  same file name ending in ``.xml`` (export that tree too);
- tree description, rate and initial blackboard are ``<MetadataFields>`` of the tree's model.

Literals read back as the same value of the same type: ``true``/``false``; an integer in
decimal; a float as the shortest text of that very double (``0.25``, ``1e-05``, ``-0.0``,
``5e-324``, ``1e+300``; NaN and infinity, which only ``set`` and ``check`` values can hold, as
``nan``, ``inf``, ``-inf``, as ``std::stod`` reads them); text as is; and anything else (lists,
mappings, null, text that would read as something else such as ``"5"``, ``"true"`` or
``"json:x"``, text with characters XML cannot carry) as ``json:`` followed by JSON. Unless a
manifest gives the type, imported text reads as: ``json:`` JSON; ``{key}`` and ``$...`` as is;
``true``/``false`` in any case; a decimal integer; a decimal float (with a point or an
exponent, or ``nan``/``inf``); a JSON list or object (as typed in Groot2); else text. A number
beyond a double's range is an error, not infinity or zero.

Import (``import-btcpp FILE.xml``) reads such XML, written with our node and skill names (or
BT.CPP's equivalents above), back to a tree file; unknown nodes, ports and values are reported
as ``FILE:line:col`` errors, all of them in one pass (up to :data:`MAX_ERRORS`), and so are the
errors of the imported tree, which is validated like any tree and whose every part knows the
element (and attribute) it came from. The file is UTF-8, as BehaviorTree.CPP (tinyxml2) reads
it: a file in another encoding is an error at its first byte that is not UTF-8, naming the
declared encoding. It is bounded before parsing (``inputs.xml_mib``) and while parsing
(``inputs.xml_elements``, ``inputs.nesting``, ``inputs.xml_attribute_kib``); a DOCTYPE is
refused, since BehaviorTree.CPP reads no DTD and its entities would mean something else there.
"""

from __future__ import annotations

import bisect
import dataclasses
import json
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NoReturn
from xml.parsers import expat
from xml.sax.saxutils import escape, quoteattr

import yaml

from . import inputs
from .engine.loader import MAX_NODE_DEPTH, TreeLoader
from .engine.loader.files import TreeFile
from .engine.loader.names import base_name, peek
from .engine.loader.names import default_name as default_node_name
from .engine.loader.subtrees import subtree_call
from .engine.registry import Entry, Registry
from .engine.spec import Field, Manifest
from .engine.yamlsrc import MAX_EXPANDED_VALUES, MAX_FILE_BYTES, YMap
from .errors import Diagnostic, InputError
from .fields import did_you_mean
from .inputs import printable

BB_REF_RE = re.compile(r"^\{\s*([^{}\s]+)\s*\}$")
PARAM_RE = re.compile(r"^\$params\.([A-Za-z_][A-Za-z0-9_]*)$")


@dataclass(frozen=True)
class Native:
    """A BT.CPP built-in node that one of our (canonical) kinds is written as.

    ``ports``: (our parameter, its port); ``fixed``: (its port, the one value it has in our kind);
    ``fallback``: a value its ports cannot carry (a duration not in whole milliseconds, a number
    beyond the port's C++ type) is written as our own node model of the kind instead.
    """

    kind: str
    tag: str
    ports: tuple[tuple[str, str], ...] = ()
    fixed: tuple[tuple[str, str], ...] = ()
    fallback: bool = False


NATIVES = {
    n.kind: n
    for n in (
        Native("sequence", "Sequence"),
        Native("reactive_sequence", "ReactiveSequence"),
        Native("selector", "Fallback"),
        Native("reactive_selector", "ReactiveFallback"),
        Native("parallel", "Parallel", (("success", "success_count"),), (("failure_count", "1"),)),
        Native("retry", "RetryUntilSuccessful", (("attempts", "num_attempts"),), fallback=True),
        Native("repeat", "Repeat", (("times", "num_cycles"),), fallback=True),
        Native("timeout", "Timeout", (("seconds", "msec"),), fallback=True),
        Native("delay", "Delay", (("seconds", "delay_msec"),), fallback=True),
        Native("inverter", "Inverter"),
        Native("force_success", "ForceSuccess"),
        Native("force_failure", "ForceFailure"),
        Native("oneshot", "RunOnce", fixed=(("then_skip", "false"),)),
        Native("set", "SetBlackboard", (("value", "value"), ("key", "output_key"))),
    )
}
BY_TAG = {n.tag: n for n in NATIVES.values()}
BUILTIN_IDS = {*BY_TAG, "SubTree"}
#: a duration written in whole milliseconds (C++ unsigned); one that is not is our own kind
_MS_PORTS = ("msec", "delay_msec")
_UINT_MAX = 2**32 - 1
#: ports of C++ type int: a larger number is written as our own kind
_INT_PORTS = ("num_attempts", "num_cycles")
_INT_MAX = 2**31 - 1
#: BT.CPP's category of a node model, by our category and children's shape
_XML_CATEGORY = {"condition": "Condition", "leaf": "Action", "one": "Decorator"}


def own_id(kind: str) -> str:
    """The ID of our own node model of ``kind``: its name in BT.CPP's style (``Check``), or the
    kind itself where BT.CPP has a built-in of that name (``timeout``, beside ``Timeout``)."""
    camel = "".join(part.capitalize() for part in kind.split("_"))
    return kind if camel in BUILTIN_IDS else camel


def own_kinds(registry: Registry) -> dict[str, Entry]:
    """Our built-in kinds that are written as our own node models, by model ID: those BT.CPP has
    no built-in for, and those whose values its built-in cannot always carry (a duration)."""
    return {
        own_id(e.name): e
        for e in registry.builtins()
        if e.manifest.alias_of is None and (e.name not in NATIVES or NATIVES[e.name].fallback)
    }


PARAM_XML_TYPE = {
    "key": "std::string",
    "number": "double",
    "integer": "int",
    "boolean": "bool",
    "string": "std::string",
    "pose": "std::string",
    "list": "std::vector<std::string>",
}


class ExportError(ValueError):
    """A tree that has no faithful BT.CPP XML form (with where)."""


# -- literals ---------------------------------------------------------------------------------
#: characters XML 1.0 cannot carry, not even as a character reference
XML_ILLEGAL_RE = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\ud800-\udfff\ufffe\uffff]")
INT_RE = re.compile(r"[-+]?[0-9]+")
FLOAT_RE = re.compile(
    r"[-+]?(?:[0-9]+\.[0-9]*|\.[0-9]+|[0-9]+(?=[eE]))(?:[eE][-+]?[0-9]+)?|[-+]?(?:inf|infinity|nan)",
    re.IGNORECASE,
)


def literal(value: Any) -> str:
    """A value as an XML attribute value that :func:`parse_literal` reads back as the same value
    of the same type (see the module docstring)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)  # the shortest text of this very double; nan, inf, -inf as std::stod reads them
    if isinstance(value, str) and not XML_ILLEGAL_RE.search(value) and _reads_back(value):
        return value
    return "json:" + _json(value)


def _json(value: Any) -> str:
    text = json.dumps(value, ensure_ascii=False, separators=(",", ":"))
    # characters XML cannot carry are written as JSON escapes (\u0001), which it can
    return json.dumps(value, separators=(",", ":")) if XML_ILLEGAL_RE.search(text) else text


def _reads_back(text: str) -> bool:
    try:
        back = parse_literal(text)
    except ValueError:
        return False
    return isinstance(back, str) and back == text


def text_literal(text: str) -> str:
    """Free text (a description) as an attribute value: as is, unless XML cannot carry it or it
    starts with ``json:``; :func:`parse_text_literal` reads it back."""
    return "json:" + _json(text) if text.startswith("json:") or XML_ILLEGAL_RE.search(text) else text


def parse_text_literal(text: str) -> str:
    if not text.startswith("json:"):
        return text
    value = _parse_json(text[5:])
    if not isinstance(value, str):
        raise ValueError(f"expected text, got {type(value).__name__} JSON")
    return value


def parse_literal(text: str, typ: str | None = None) -> Any:
    """An attribute value back to a value; ``typ`` is a manifest type when known. ValueError
    (with the reason) when the text cannot be such a value."""
    if text.startswith("json:"):
        return _parse_json(text[5:])
    if text.startswith("$") or BB_REF_RE.match(text):
        return text
    if typ == "string" or (typ == "pose" and not text.lstrip().startswith("[")):
        return text
    if typ == "list" and ";" in text:  # BT.CPP's spelling of a vector
        return [parse_literal(part) for part in text.split(";")]
    if typ == "boolean":
        low = text.strip().lower()
        if low in ("true", "1"):
            return True
        if low in ("false", "0"):
            return False
        raise ValueError(f"expected true or false, got '{printable(text, 60)}'")
    value = _scalar(text)
    if typ in ("number", "integer") and (isinstance(value, bool) or not isinstance(value, (int, float))):
        raise ValueError(f"expected a number, got '{printable(text, 60)}'")
    return value


def _scalar(text: str) -> Any:
    """Untyped text: true/false, a decimal integer or float, a JSON list or object, else text."""
    if text.lower() in ("true", "false"):
        return text.lower() == "true"
    if INT_RE.fullmatch(text):
        try:
            return int(text)
        except ValueError:  # Python converts at most 4300 digits; a tree holds no such number
            raise ValueError(f"number too long: {len(text.lstrip('+-'))} digits") from None
    if FLOAT_RE.fullmatch(text):
        return _float(text)
    if text.startswith(("[", "{")):  # a list or mapping typed in Groot2 without json:
        try:
            return _parse_json(text)
        except ValueError:
            return text
    return text


def _float(text: str) -> float:
    value = float(text)
    mantissa = re.split("[eE]", text)[0]
    if (math.isinf(value) and "inf" not in text.lower()) or (value == 0 and re.search("[1-9]", mantissa)):
        raise ValueError(f"number out of the range of a double: '{printable(text, 60)}'")
    return value


def _parse_json(text: str) -> Any:
    caps = inputs.CAPS
    if inputs.json_depth(text) > caps.nesting:
        raise ValueError(
            f"the JSON value nests deeper than {caps.nesting} levels ({inputs.cap_hint('nesting')})"
        )
    try:
        return json.loads(text, parse_float=_float)
    except json.JSONDecodeError as exc:
        raise ValueError(f"bad JSON: {exc.msg} at character {exc.pos + 1}") from None
    except (RecursionError, ValueError) as exc:
        raise ValueError(f"bad JSON: {exc}") from None


# -- export -----------------------------------------------------------------------------------
@dataclass
class _Doc:
    """One BehaviorTree being written: its params (written as ``{name}``) and owner file."""

    tree_id: str
    params: dict[str, Any]
    file: TreeFile


@dataclass
class _Exporter:
    registry: Registry
    loader: TreeLoader
    trees: list[str] = field(default_factory=list)  # BehaviorTree XML blocks
    includes: dict[str, str] = field(default_factory=dict)  # include path -> tree ID
    models: dict[str, str] = field(default_factory=dict)  # SubTree ID -> model XML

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

    def node(self, y: Any, doc: _Doc, depth: int, where: str, default_name: str) -> list[str]:
        """The XML lines of node ``y`` (``default_name``: the name the loader gives it unless
        it has one)."""
        kind, name = peek(y)
        attrs: list[tuple[str, str]] = []
        children: list[Any] = []
        if kind == "skill":
            tag = str(y["skill"])
            manifest = self.registry.manifest(tag)
            for p, v in (y.get("with") or {}).items():
                attrs.append((str(p), self.value(v, doc, f"{where}.with.{p}")))
            if manifest is not None:
                outs = y.get("out") or {}
                for port, info in manifest.outputs.items():
                    attrs.append((port, "{" + str(outs.get(port, info.key)) + "}"))
        elif kind == "subtree":
            tag = "SubTree"
            use, with_, remap = subtree_call(y)
            attrs.append(("ID", self.subtree_id(str(use), doc, y)))
            attrs += [(str(p), self.value(v, doc, f"{where}.with.{p}")) for p, v in (with_ or {}).items()]
            attrs += [(str(inner), "{" + str(outer) + "}") for inner, outer in (remap or {}).items()]
            attrs.append(("_autoremap", "true"))
        else:
            entry = self.registry.builtin(str(kind))
            assert entry is not None  # the tree was validated
            body = self.loader.body(entry.manifest, y)
            assert body is not None
            given = {k: v for k, v in body.items() if k in entry.manifest.params}
            canonical = self.canonical(entry, given)
            if canonical.name != kind and name is None:
                # BT.CPP's name of this kind reads back as another kind (selector, reactive_sequence):
                # the node keeps its name, so that its path in records and the monitor stays the same
                name = default_name
            tag, attrs = self.ports(canonical, given, doc, where)
            slots = {"list": ("children",), "one": ("child",), "guard": ("condition", "child")}
            for slot in slots.get(entry.manifest.children, ()):
                children += body[slot] if slot == "children" else [body[slot]]
        if name is None and default_name != base_name(y, kind):
            name = default_name  # `x_2` beside a sibling whose kind may read back otherwise
        if name is not None:
            attrs.insert(1 if kind == "subtree" else 0, ("name", str(name)))
        head = "  " * depth + f"<{tag}" + "".join(f" {k}={quoteattr(v)}" for k, v in attrs)
        if not children:
            return [head + "/>"]
        out = [head + ">"]
        for i, child in enumerate(children):
            out += self.node(child, doc, depth + 1, f"{where}/{i}", default_node_name(child, i, children))
        out.append("  " * depth + f"</{tag}>")
        return out

    def canonical(self, entry: Entry, given: dict[str, Any]) -> Entry:
        """The registered kind that a node of ``entry`` with these parameters is: ``fallback``
        is ``selector``, ``sequence`` with ``memory: false`` is ``reactive_sequence``."""
        values = {**entry.manifest.defaults(), **given, **entry.fixed}
        same = [
            e
            for e in self.registry.builtins()
            if e.cls is entry.cls
            and e.manifest.alias_of is None
            and all(values.get(k, v) == v and type(values.get(k, v)) is type(v) for k, v in e.fixed.items())
        ]
        return max(same, key=lambda e: len(e.fixed))

    def ports(
        self, entry: Entry, given: dict[str, Any], doc: _Doc, where: str
    ) -> tuple[str, list[tuple[str, str]]]:
        """(tag, attributes) of a built-in kind's node: BT.CPP's built-in where it has one and its
        ports can carry the values, else our own node model."""
        native = NATIVES.get(entry.name)
        if native is not None:
            attrs: list[tuple[str, str]] = []
            for ours, port in native.ports:
                v = given.get(ours, entry.manifest.params[ours].default)
                text = self.native_port(port, v, doc, f"{where}.{entry.name}.{ours}")
                if text is None:
                    break
                attrs.append((port, text))
            else:
                return native.tag, attrs + list(native.fixed)
        values = [(k, self.value(v, doc, f"{where}.{entry.name}.{k}")) for k, v in given.items()]
        return own_id(entry.name), values

    def native_port(self, port: str, v: Any, doc: _Doc, where: str) -> str | None:
        """``v`` as the text of BT.CPP's port ``port``, or None when that port cannot carry it: a
        duration not in whole milliseconds, a number beyond the port's C++ type."""
        if port in _MS_PORTS:
            ms = _exact_ms(v)
            return str(ms) if ms is not None and 0 <= ms <= _UINT_MAX else None
        if port == "success_count":
            return "1" if v == "one" else "-1"
        if port == "num_cycles" and v == "forever":
            return "-1"
        if port == "output_key":
            return str(v)
        if port in _INT_PORTS and isinstance(v, int) and not -_INT_MAX - 1 <= v <= _INT_MAX:
            return None
        return self.value(v, doc, where)

    def local_id(self, name: str) -> str:
        """A local subtree's BehaviorTree ID: its name, unless a node model has that ID (BT.CPP
        and Groot2 keep one namespace of IDs), then with ``_subtree`` appended."""
        taken = {*self.registry.names(), *own_kinds(self.registry), *BUILTIN_IDS}
        return f"{name}_subtree" if name in taken else name

    def subtree_id(self, use: str, doc: _Doc, y: YMap) -> str:
        if use in doc.file.subtrees:
            return self.local_id(use)
        loader = self.loader
        mark = y.value_mark("subtree")
        target = loader.files.subtree_target(
            use, mark, doc.file, loader.base_dir_for_text, loader.search_path, loader.roots
        )
        assert target is not None  # the tree was validated
        owner = target[0]
        tree_id = str(owner.get("name", Path(target[2]).stem))
        include = (
            use[: -len(Path(use).suffix)] + ".xml" if Path(use).suffix in (".yaml", ".yml") else use + ".xml"
        )
        self.includes[include] = tree_id
        self.models.setdefault(tree_id, _subtree_model(tree_id, owner))
        return tree_id

    def behavior_tree(self, name: str, owner: YMap, file: TreeFile, *, main: bool = False) -> None:
        tree_id = name if main else self.local_id(name)
        doc = _Doc(tree_id, dict(owner.get("params") or {}), file)
        lines = [f"  <BehaviorTree ID={quoteattr(tree_id)}>"]
        lines += self.node(
            owner["root"], doc, 2, tree_id, default_node_name(owner["root"], 0, [owner["root"]])
        )
        lines.append("  </BehaviorTree>")
        self.trees.append("\n".join(lines))
        self.models[tree_id] = _subtree_model(tree_id, owner, name if name != tree_id else None)


def _exact_ms(seconds: Any) -> int | None:
    """``seconds`` in whole milliseconds when the import reads them back as the very same value
    and type (an int of seconds, or a float that is not a whole second), else None."""
    if isinstance(seconds, bool):
        return None
    if isinstance(seconds, int):
        return seconds * 1000
    if not isinstance(seconds, float) or not math.isfinite(seconds):
        return None
    ms = round(seconds * 1000)
    return ms if ms % 1000 and ms / 1000 == seconds else None


def _subtree_model(tree_id: str, owner: dict[str, Any], yaml_name: str | None = None) -> str:
    lines = [f"    <SubTree ID={quoteattr(tree_id)}>"]
    for p, v in (owner.get("params") or {}).items():
        lines.append(f"      <input_port name={quoteattr(str(p))} default={quoteattr(literal(v))}/>")
    meta = []
    if yaml_name:
        meta.append(("subtree_name", yaml_name))  # the tree file's name of this subtree
    if owner.get("description"):
        meta.append(("description", text_literal(str(owner["description"]))))
    if owner.get("rate_hz") is not None:
        meta.append(("rate_hz", literal(owner["rate_hz"])))
    if owner.get("blackboard"):
        meta.append(("blackboard", "json:" + _json(owner["blackboard"])))
    if meta:
        lines.append("      <MetadataFields>")
        lines += [f"        <Metadata {k}={quoteattr(v)}/>" for k, v in meta]
        lines.append("      </MetadataFields>")
    lines.append("    </SubTree>")
    return "\n".join(lines)


def _port(direction: str, name: str, typ: str, description: str, default: str | None = None) -> str:
    default_attr = f" default={quoteattr(default)}" if default is not None else ""
    return (
        f"      <{direction} name={quoteattr(name)} type={quoteattr(typ)}{default_attr}>"
        f"{escape(description)}</{direction}>"
    )


def _param_port(name: str, f: Field) -> str:
    default = literal(f.default) if not f.required and f.default is not None else None
    description = f.description + (f" [{f.unit}]" if f.unit else "")
    return _port("input_port", name, PARAM_XML_TYPE.get(f.type, "BT::Any"), description, default)


def node_model(ident: str, m: Manifest) -> list[str]:
    """The ``<TreeNodesModel>`` entry of one node kind: BT.CPP's category, its ports."""
    category = _XML_CATEGORY.get(m.category) or _XML_CATEGORY.get(m.children, "Control")
    lines = [f"    <{category} ID={quoteattr(ident)}>"]
    lines += [_param_port(p, f) for p, f in m.params.items()]
    for direction, ports in (("input_port", m.inputs), ("output_port", m.outputs)):
        for p, port in ports.items():
            lines.append(_port(direction, p, "BT::Any", port.description, "{" + port.key + "}"))
    lines.append(f"    </{category}>")
    return lines


def nodes_model(registry: Registry) -> list[str]:
    """``<TreeNodesModel>`` entries of every registered skill and of our own node kinds."""
    lines = []
    for m in registry.manifests():
        lines += node_model(m.name, m)
    for ident, entry in own_kinds(registry).items():
        lines += node_model(ident, entry.manifest)
    return lines


def export_tree(name: str, loader_factory: Any, registry: Registry) -> str:
    """BT.CPP v4 XML of the tree file ``name`` (validated first: a bad tree raises InputError)."""
    loader = loader_factory()
    loader.load(name)  # every error of the tree, located, before anything is written
    path = loader.find_tree(name)
    file = loader.files.read(path)
    raw = file.doc
    ex = _Exporter(registry, loader)
    tree_id = str(raw["name"])
    if tree_id in file.subtrees:
        raise InputError([Diagnostic(str(path), 1, 1, f"a local subtree has the tree's name '{tree_id}'")])
    try:
        ex.behavior_tree(tree_id, raw, file, main=True)
        for sub_name, owner in file.subtrees.items():
            ex.behavior_tree(str(sub_name), owner, file)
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
    text = "\n".join(out) + "\n"
    bad = XML_ILLEGAL_RE.search(text)  # values are escaped already: this is a name or an ID
    if bad:
        raise InputError(
            [
                Diagnostic(
                    str(path),
                    1,
                    1,
                    f"cannot write BT.CPP XML: a name holds the character "
                    f"U+{ord(bad.group()):04X}, which XML cannot carry",
                )
            ]
        )
    return text


# -- import -----------------------------------------------------------------------------------
#: an import stops after this many errors (a file of thousands of bad nodes is one screen)
MAX_ERRORS = 100
#: the name under which the imported tree is validated; its errors are mapped back to the XML
_IMPORTED = "<imported tree>"
_UTF8_NAMES = ("utf-8", "utf8", "us-ascii", "ascii")
_DECLARED_ENCODING_RE = re.compile(rb"""^\s*<\?xml[^>]*?\bencoding\s*=\s*["']([^"']*)["']""")
_TAG_NAME_RE = re.compile(rb"<[^\s/>]+")
_ATTR_RE = re.compile(rb"""\s+([^\s=/>]+)\s*=\s*(?:"[^"]*"|'[^']*')""")


@dataclass
class _El:
    tag: str
    attrs: dict[str, str]
    line: int
    col: int
    offset: int  # of its '<', in bytes
    children: list[_El] = field(default_factory=list)


class _StopError(Exception):
    """Ends parsing at the first input past a cap (raised from expat's handlers)."""

    def __init__(self, diagnostic: Diagnostic) -> None:
        self.diagnostic = diagnostic


def decode_xml(data: bytes, filename: str) -> str:
    """The file's text. BT.CPP XML is UTF-8: BehaviorTree.CPP's parser (tinyxml2) reads no other
    encoding, so a file in another one would not mean the same there; its first bad byte is the
    error, with the declared encoding named when there is one."""
    try:
        return inputs.decode_utf8(data, filename, "BT.CPP XML file")
    except InputError as exc:
        d = exc.diagnostics[0]
        declared = _DECLARED_ENCODING_RE.match(data[:200])
        name = declared.group(1).decode("ascii", "replace") if declared else ""
        if data.startswith((b"\xff\xfe", b"\xfe\xff")):
            hint = "; it is UTF-16 (convert it: iconv -f UTF-16 -t UTF-8)"
        elif name and name.lower() not in _UTF8_NAMES:
            hint = (
                f"; it declares encoding '{printable(name, 40)}', but BehaviorTree.CPP reads UTF-8 only "
                f"(convert it: iconv -f {printable(name, 40)} -t UTF-8)"
            )
        else:
            hint = ""
        raise InputError([Diagnostic(d.file, d.line, d.col, d.message + hint)]) from None


def parse_xml(data: bytes | str, filename: str) -> _El:
    """The XML as elements with their 1-based line and column. Bounded while it is parsed:
    elements (``inputs.xml_elements``), nesting (``inputs.nesting``) and each attribute's size
    (``inputs.xml_attribute_kib``); a DOCTYPE is refused (BehaviorTree.CPP reads no DTD, so its
    entities would mean something else there). Every error is located."""
    if isinstance(data, str):
        data = data.encode("utf-8", "surrogatepass")
    else:
        decode_xml(data, filename)
    if not data.strip():
        raise InputError.at(filename, "the BT.CPP XML file is empty")
    caps = inputs.CAPS
    attr_bytes = int(caps.xml_attribute_kib * 1024)
    # the bytes are UTF-8 (checked above) whatever the declaration says
    parser = expat.ParserCreate(encoding="UTF-8")
    stack: list[_El] = []
    root: list[_El] = []
    elements = 0

    def stop(message: str, line: int | None = None, col: int | None = None) -> NoReturn:
        line = parser.CurrentLineNumber if line is None else line
        col = parser.CurrentColumnNumber + 1 if col is None else col
        raise _StopError(Diagnostic(filename, line, col, message))

    def start(tag: str, attrs: dict[str, str]) -> None:
        nonlocal elements
        el = _El(
            tag, attrs, parser.CurrentLineNumber, parser.CurrentColumnNumber + 1, parser.CurrentByteIndex
        )
        if len(stack) >= caps.nesting:
            stop(f"elements nest deeper than {caps.nesting} levels ({inputs.cap_hint('nesting')})")
        for name, value in attrs.items():
            if len(value) > attr_bytes // 4 and len(value.encode("utf-8", "surrogatepass")) > attr_bytes:
                size_kib = len(value.encode("utf-8", "surrogatepass")) / 1024
                stop(
                    f"attribute '{printable(name, 60)}' is {size_kib:.0f} KiB, above the cap of "
                    f"{caps.xml_attribute_kib:g} KiB ({inputs.cap_hint('xml_attribute_kib')})",
                    *_attr_place(data, el, name),
                )
        elements += 1
        if elements > caps.xml_elements:
            stop(f"more than {caps.xml_elements} elements ({inputs.cap_hint('xml_elements')})")
        (stack[-1].children if stack else root).append(el)
        stack.append(el)

    def end(tag: str) -> None:
        stack.pop()

    def doctype(*_: Any) -> None:
        start_at = data.rfind(b"<!DOCTYPE", 0, parser.CurrentByteIndex + 1)
        stop(
            "a DOCTYPE is not part of BT.CPP XML: BehaviorTree.CPP reads no DTD, so its entities "
            "would mean something else there (remove it)",
            *(_line_col(data, start_at) if start_at >= 0 else (None, None)),
        )

    parser.StartElementHandler = start
    parser.EndElementHandler = end
    parser.StartDoctypeDeclHandler = doctype
    try:
        parser.Parse(data, True)
    except _StopError as exc:
        raise InputError([exc.diagnostic]) from None
    except expat.ExpatError as exc:
        message = f"not well-formed XML: {expat.ErrorString(exc.code)}"
        raise InputError([Diagnostic(filename, exc.lineno, exc.offset + 1, message)]) from None
    return root[0]


def _count_values(value: Any, budget: int) -> int:
    """How many values ``value`` holds (itself, and every item of its lists and mappings), or
    a number above ``budget`` once there are more."""
    count, stack = 0, [value]
    while stack and count <= budget:
        v = stack.pop()
        count += 1
        if isinstance(v, dict):
            stack.extend(v.values())
        elif isinstance(v, list):
            stack.extend(v)
    return count


def _line_col(data: bytes, offset: int) -> tuple[int, int]:
    """Line and column (in characters) of byte ``offset``."""
    line_start = data.rfind(b"\n", 0, offset) + 1
    return data.count(b"\n", 0, offset) + 1, len(data[line_start:offset].decode("utf-8", "replace")) + 1


def _attr_place(data: bytes, el: _El, attr: str) -> tuple[int, int]:
    """Line and column of attribute ``attr`` of ``el`` (the element's own when not found)."""
    return _attr_places(data, el).get(attr, (el.line, el.col))


def _attr_places(data: bytes, el: _El) -> dict[str, tuple[int, int]]:
    """Line and column of every attribute of ``el``, read from its start tag (expat has them
    checked: the tag is well-formed), on whichever of its lines each one is."""
    places: dict[str, tuple[int, int]] = {}
    tag = _TAG_NAME_RE.match(data, el.offset)
    pos = tag.end() if tag else el.offset
    line, col, at = el.line, el.col, el.offset  # (line, col) is the place of byte `at`
    while m := _ATTR_RE.match(data, pos):
        between = data[at : m.start(1)]
        if b"\n" in between:
            line += between.count(b"\n")
            col = len(between[between.rindex(b"\n") + 1 :].decode("utf-8", "replace")) + 1
        else:
            col += len(between.decode("utf-8", "replace"))
        at = m.start(1)
        places[m.group(1).decode("utf-8", "replace")] = (line, col)
        pos = m.end()
    return places


@dataclass
class _Model:
    """A ``<SubTree>`` model of ``<TreeNodesModel>``: the tree's params and metadata, and the
    element (and attribute) each came from."""

    el: _El | None = None
    params: dict[str, Any] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)
    places: dict[str, tuple[_El, str]] = field(default_factory=dict)  # param or meta key -> origin


_Origin = tuple[_El, str | None]  # an element, and the attribute when the origin is one


class _Importer:
    def __init__(self, filename: str, data: bytes, registry: Registry) -> None:
        self.filename = filename
        self.data = data
        self.registry = registry
        self.own = own_kinds(registry)
        self.errors: list[Diagnostic] = []
        self.models: dict[str, _Model] = {}  # SubTree ID -> model
        self.tree_ids: set[str] = set()
        self.includes: dict[str, str] = {}  # tree ID -> use
        # where each mapping of the tree file (by id) and each of its keys came from, so that the
        # loader's errors of the imported tree point into the XML; _kept keeps those ids unique
        self.origins: dict[int, _Origin] = {}
        self.key_origins: dict[tuple[int, str], _Origin] = {}
        self._kept: list[Any] = []
        self._places: dict[int, dict[str, tuple[int, int]]] = {}
        self.values = 0  # in all literals so far, lists and mappings counted item by item

    # -- places and errors ----------------------------------------------------------------------
    def place(self, el: _El, attr: str | None = None) -> tuple[int, int]:
        if attr is None:
            return el.line, el.col
        if id(el) not in self._places:
            self._places[id(el)] = _attr_places(self.data, el)
        return self._places[id(el)].get(attr, (el.line, el.col))

    def err(self, el: _El, message: str, attr: str | None = None) -> None:
        self.errors.append(Diagnostic(self.filename, *self.place(el, attr), message))
        if len(self.errors) >= MAX_ERRORS:
            self.raise_errors(f"stopped after {MAX_ERRORS} errors")

    def raise_errors(self, last: str | None = None) -> None:
        errors = sorted(set(self.errors), key=lambda d: (d.line, d.col, d.message))
        raise InputError(errors + ([Diagnostic.at(self.filename, last)] if last else []))

    def came_from(self, obj: Any, el: _El, keys: dict[str, str | None] | None = None) -> Any:
        """Records that mapping ``obj`` came from ``el``, and each of ``keys`` from its attribute."""
        self._kept.append(obj)
        self.origins[id(obj)] = (el, None)
        for key, attr in (keys or {}).items():
            self.key_origins[(id(obj), key)] = (el, attr)
        return obj

    def map_back(self, diagnostics: list[Diagnostic], tree: dict[str, Any], text: str) -> list[Diagnostic]:
        """The loader's errors of the imported tree (YAML ``text``) at the XML that produced them."""
        places: dict[tuple[int, int], tuple[int, int]] = {}
        default = self.place(*next(iter(self.origins.values()))) if self.origins else (1, 1)

        def walk(node: yaml.Node, value: Any, origin: tuple[int, int]) -> None:
            if isinstance(value, dict) and id(value) in self.origins:
                origin = self.place(*self.origins[id(value)])
            places[(node.start_mark.line + 1, node.start_mark.column + 1)] = origin
            if isinstance(node, yaml.MappingNode) and isinstance(value, dict):
                for key_node, value_node in node.value:
                    key = key_node.value
                    at = self.key_origins.get((id(value), key))
                    here = self.place(*at) if at else origin
                    places[(key_node.start_mark.line + 1, key_node.start_mark.column + 1)] = here
                    if key in value:
                        walk(value_node, value[key], here)
            elif isinstance(node, yaml.SequenceNode) and isinstance(value, list):
                for item_node, item in zip(node.value, value, strict=False):
                    walk(item_node, item, origin)

        walk(yaml.compose(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader)), tree, default)
        ordered = sorted(places)
        out = []
        for d in diagnostics:
            if d.file != _IMPORTED:
                out.append(d)  # an error in another tree file (a subtree file beside the output)
                continue
            i = bisect.bisect_right(ordered, (d.line, d.col)) - 1
            line, col = places[ordered[i]] if i >= 0 else default
            out.append(Diagnostic(self.filename, line, col, d.message.replace(_IMPORTED, self.filename)))
        return sorted(set(out), key=lambda d: (d.file != self.filename, d.file, d.line, d.col, d.message))

    # -- values and ports -----------------------------------------------------------------------
    def literal(self, el: _El, attr: str, typ: str | None = None) -> Any:
        """Attribute ``attr`` as a value (its text after an error, which is reported)."""
        text = el.attrs[attr]
        try:
            value = parse_text_literal(text) if typ == "text" else parse_literal(text, typ)
        except ValueError as exc:
            self.err(el, f"{printable(el.tag, 60)}.{printable(attr, 60)}: {exc}", attr)
            return text
        self.spend(_count_values(value, MAX_EXPANDED_VALUES - self.values), el, attr)
        return value

    def spend(self, values: int, el: _El, attr: str) -> None:
        """Counts ``values`` more values of the tree (of attribute ``attr``): a tree file holds
        at most what the loader reads, and the count stops an import before the YAML is written."""
        self.values += values
        if self.values > MAX_EXPANDED_VALUES:
            message = f"the tree would hold more than {MAX_EXPANDED_VALUES} values, more than a tree file may"
            self.errors.append(Diagnostic(self.filename, *self.place(el, attr), message))
            self.raise_errors()

    def value(self, el: _El, attr: str, params: dict[str, Any], typ: str | None = None) -> Any:
        ref = BB_REF_RE.match(el.attrs[attr])
        if ref and ref.group(1) in params:
            return f"$params.{ref.group(1)}"
        return self.literal(el, attr, typ)

    def check_attrs(self, el: _El, allowed: tuple[str, ...] | list[str]) -> None:
        for a in el.attrs:
            if a not in allowed:
                hint = did_you_mean(a, [x for x in allowed if x != "name"])
                self.err(el, f"{printable(el.tag, 60)}: unknown port '{printable(a, 60)}'{hint}", a)

    # -- nodes ----------------------------------------------------------------------------------
    def node(self, el: _El, params: dict[str, Any], depth: int = 1) -> dict[str, Any] | None:
        if depth > MAX_NODE_DEPTH:
            self.err(el, f"nodes nested deeper than {MAX_NODE_DEPTH} levels")
            return None
        tag = el.tag
        if tag in ("Action", "Condition", "Control", "Decorator"):
            if "ID" not in el.attrs:
                self.err(el, f"<{tag}> without ID")
                return None
            el = dataclasses.replace(
                el, tag=el.attrs["ID"], attrs={k: v for k, v in el.attrs.items() if k != "ID"}
            )
            tag = el.tag
        native, own = BY_TAG.get(tag), self.own.get(tag)
        if native is not None or own is not None:
            kind = native.kind if native is not None else own.name  # type: ignore[union-attr]
            entry = self.registry.builtin(kind)
            assert entry is not None
            out = self.builtin(el, params, depth, entry, native)
        else:
            out = self.leaf(el, params)
            if out is not None and "name" in el.attrs:
                out["name"] = el.attrs["name"]  # beside a skill's or subtree's kind key
        return None if out is None else self.came_from(out, el, {"name": "name"})

    def builtin(
        self, el: _El, params: dict[str, Any], depth: int, entry: Entry, native: Native | None
    ) -> dict[str, Any] | None:
        """A node of one of our built-in kinds: BT.CPP's built-in ``native``, or our own model."""
        tag, m = el.tag, entry.manifest
        ports = dict(native.ports) if native is not None else {p: p for p in m.params}
        fixed = dict(native.fixed) if native is not None else {}
        self.check_attrs(el, ("name", *ports.values(), *fixed))
        kids = self.children(el, params, depth, m.children)
        if kids is None:
            return None
        name = el.attrs.get("name")
        body: dict[str, Any] = {} if name is None else {"name": name}
        origins: dict[str, str | None] = {"name": "name"}
        for port, value in fixed.items():
            if el.attrs.get(port, value) != value:
                self.err(el, f'{tag}: only {port}="{value}" ({entry.name}) has a tree form', port)
        if not self.has_ports(el, m, ports, native):
            return None
        for ours, port in ports.items():
            if port in el.attrs:
                body[ours] = self.port_value(el, port, params, m.params[ours], native is not None)
                origins[ours] = port
        if "success_count" in ports.values():
            self.parallel(el, body)
        kind = entry.name
        alias = next((e.name for e in self.registry.builtins() if e.manifest.alias_of == kind), None)
        if name is not None and name == alias:  # the alias, written by the export under its default name
            kind = alias
            body.pop("name")
        if m.children == "list":
            body["children"] = kids
        else:
            body.update(
                zip(("condition", "child") if m.children == "guard" else ("child",), kids, strict=False)
            )
        return {kind: self.came_from(body, el, origins)}

    def has_ports(self, el: _El, m: Manifest, ports: dict[str, str], native: Native | None) -> bool:
        """Whether ``el`` gives every port its kind needs (each missing one is reported)."""
        tag = el.tag
        missing = [
            port
            for ours, port in ports.items()
            if port not in el.attrs and m.params[ours].required and ours not in m.one_of
        ]
        if m.one_of:
            if missing or sum(op in el.attrs for op in m.one_of) != 1:
                required = [p for p in ports.values() if p not in m.one_of]
                needs = " and ".join(repr(p) for p in required)
                self.err(el, f"{tag}: needs {needs} and exactly one of {', '.join(m.one_of)}")
                return False
        elif missing and native is not None and m.children == "none":
            self.err(el, f"{tag}: needs {' and '.join(repr(p) for p in ports.values())}")
            return False
        for port in missing:
            self.err(el, f"{tag}: missing port '{port}'")
        return not missing

    def children(self, el: _El, params: dict[str, Any], depth: int, shape: str) -> list[Any] | None:
        """The imported children of ``el`` in a kind's shape of children (None after an error)."""
        tag, kids = el.tag, el.children
        if shape == "none":
            if kids:
                self.err(kids[0], f"{printable(tag, 60)}: a leaf has no children")
            return []
        if shape == "list":
            nodes = [self.node(k, params, depth + 1) for k in kids]
            if not kids:
                self.err(el, f"{tag}: needs at least one child")
                return None
            return [n for n in nodes if n is not None]
        want = 2 if shape == "guard" else 1
        if len(kids) != want:
            what = "two children (condition, child)" if shape == "guard" else "exactly one child"
            self.err(el, f"{tag}: expected {what}, got {len(kids)}")
            return None
        nodes = [self.node(k, params, depth + 1) for k in kids]
        return None if any(n is None for n in nodes) else nodes

    def port_value(self, el: _El, port: str, params: dict[str, Any], f: Field, native: bool) -> Any:
        """Port ``port`` of ``el`` as the value of our parameter ``f``: BT.CPP's numeric ports read
        as numbers, a key without its braces, a duration in milliseconds as seconds."""
        if f.type == "key":
            text = el.attrs[port]
            m = BB_REF_RE.match(text)
            return m.group(1) if m else text
        v = self.value(el, port, params, "number" if native and port != "value" else f.type)
        if port == "num_cycles" and v == -1:
            return "forever"
        if port in _MS_PORTS and isinstance(v, int) and not isinstance(v, bool):
            return v // 1000 if v % 1000 == 0 else v / 1000  # whole seconds stay an int, as exported
        if port in _MS_PORTS and isinstance(v, float):
            return v / 1000
        return v

    def parallel(self, el: _El, body: dict[str, Any]) -> None:
        """``success_count``/``failure_count`` as ``success`` (only all or one have a tree form)."""
        sc, fc = el.attrs.get("success_count", "-1"), el.attrs.get("failure_count", "1")
        if fc != "1" or sc not in ("-1", "1"):
            self.err(
                el,
                "Parallel: only success_count -1 (all) or 1 (one) with failure_count 1 have a tree form",
                "success_count",
            )
        body.pop("success", None)
        if sc == "1":
            body["success"] = "one"

    def leaf(self, el: _El, params: dict[str, Any]) -> dict[str, Any] | None:
        """A skill or a SubTree."""
        tag = el.tag
        out: dict[str, Any] | None
        if tag == "SubTree":
            out = self.subtree(el, params)
        else:
            manifest = self.registry.manifest(tag)
            if manifest is None:
                known = [*self.registry.names(), *BY_TAG, *self.own, "SubTree"]
                self.err(el, f"unknown node '{printable(tag, 60)}'{did_you_mean(tag, known)}")
                return None
            out = self.skill(el, manifest, params)
        self.children(el, params, 0, "none")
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
            out["with"] = self.came_from(with_, el, {a: a for a in with_})
        if outs:
            out["out"] = self.came_from(outs, el, {a: a for a in outs})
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
                f"SubTree '{printable(ident, 60)}': no BehaviorTree or <include> defines it"
                f"{did_you_mean(ident, sorted(self.tree_ids))}",
                "ID",
            )
            return None
        model = self.models.get(ident, _Model())
        with_: dict[str, Any] = {}
        remap: dict[str, str] = {}
        for a, text in el.attrs.items():
            if a in ("ID", "name", "_autoremap"):
                continue
            if a in model.params:
                with_[a] = self.value(el, a, params)
            else:
                m = BB_REF_RE.match(text)
                if m and not a.startswith("_"):
                    remap[a] = m.group(1)
                    self.spend(1, el, a)
                else:
                    self.err(
                        el,
                        f"SubTree '{printable(ident, 60)}': unknown port '{printable(a, 60)}'"
                        f"{did_you_mean(a, list(model.params))} (a remap takes {{key}})",
                        a,
                    )
        body: dict[str, Any] = {"use": use}
        if with_:
            body["with"] = self.came_from(with_, el, {a: a for a in with_})
        if remap:
            body["remap"] = self.came_from(remap, el, {a: a for a in remap})
        return {"subtree": self.came_from(body, el, {"use": "ID"})}

    def tree_name(self, ident: str) -> str:
        """The tree file's name of BehaviorTree ``ident`` (the export's ``subtree_name``)."""
        model = self.models.get(ident)
        return str(model.meta.get("subtree_name") or ident) if model else ident

    def model(self, el: _El) -> None:
        ident = el.attrs.get("ID")
        if ident is None:
            self.err(el, "<SubTree> model without ID")
            return
        if ident in self.models:
            first = self.models[ident].el
            self.err(
                el,
                f"SubTree model '{printable(ident, 60)}' given twice"
                + (f" (first at line {first.line})" if first else ""),
                "ID",
            )
            return
        model = _Model(el)
        for c in el.children:
            if c.tag == "input_port" and "name" in c.attrs:
                pname = c.attrs["name"]
                model.params[pname] = self.literal(c, "default") if "default" in c.attrs else None
                model.places[pname] = (c, "default" if "default" in c.attrs else "name")
            elif c.tag == "MetadataFields":
                for m in c.children:
                    for k in m.attrs:
                        model.meta[k] = self.literal(
                            m, k, "text" if k in ("description", "subtree_name") else None
                        )
                        model.places[k] = (m, k)
        self.models[ident] = model


def _import(data: bytes | str, filename: str, registry: Registry) -> tuple[dict[str, Any], _Importer]:
    """The tree file (as plain data) of BT.CPP v4 XML, and the importer that knows where each
    of its parts came from; InputError with every located error."""
    root = parse_xml(data, filename)
    imp = _Importer(
        filename, data.encode("utf-8", "surrogatepass") if isinstance(data, str) else data, registry
    )
    if root.tag != "root":
        raise InputError(
            [Diagnostic(filename, root.line, root.col, f"expected <root>, got <{printable(root.tag, 60)}>")]
        )
    if root.attrs.get("BTCPP_format") != "4":
        imp.err(
            root,
            'expected BTCPP_format="4" on <root>',
            "BTCPP_format" if "BTCPP_format" in root.attrs else None,
        )
    trees: dict[str, _El] = {}
    for c in root.children:
        if c.tag == "TreeNodesModel":
            for m in c.children:
                if m.tag == "SubTree":
                    imp.model(m)
        elif c.tag == "include":
            path = c.attrs.get("path")
            if not path:
                imp.err(c, "<include> without path")
                continue
            use = path[:-4] + ".yaml" if path.endswith(".xml") else path
            imp.includes[Path(path).stem] = use  # the included tree: by the file's stem...
        elif c.tag == "BehaviorTree":
            ident = c.attrs.get("ID")
            if ident is None:
                imp.err(c, "<BehaviorTree> without ID")
            elif ident in trees:
                imp.err(
                    c,
                    f"BehaviorTree '{printable(ident, 60)}' given twice (first at line {trees[ident].line})",
                    "ID",
                )
            else:
                trees[ident] = c
        else:
            imp.err(c, f"unexpected <{printable(c.tag, 60)}> in <root>")
    # ... or, for a tree named otherwise than its file, by the one model no BehaviorTree has
    for ident in imp.models:
        if ident not in trees and ident not in imp.includes and len(imp.includes) == 1:
            imp.includes[ident] = next(iter(imp.includes.values()))
    imp.tree_ids = set(trees)
    main = root.attrs.get("main_tree_to_execute") or next(iter(trees), None)
    if not trees:
        if not imp.errors:  # (a BehaviorTree without ID or given twice is the error)
            imp.err(root, "no <BehaviorTree>")
        imp.raise_errors()
    if main not in trees:
        imp.err(
            root,
            f"main_tree_to_execute '{printable(str(main), 60)}' is not a BehaviorTree ID",
            "main_tree_to_execute",
        )
        imp.raise_errors()
    out: dict[str, Any] = {}
    subtrees: dict[str, Any] = {}
    for ident, t in trees.items():
        model = imp.models.get(ident, _Model())
        if len(t.children) != 1:
            imp.err(
                t,
                f"BehaviorTree '{printable(ident, 60)}': expected one root node, got {len(t.children)}",
            )
            continue
        root_node = imp.node(t.children[0], model.params)
        entry: dict[str, Any] = {}
        keys: dict[str, _Origin] = {"name": (t, "ID"), "root": (t, None)}
        if ident == main:
            entry["name"] = ident
        wanted = (
            ("description", "rate_hz", "params", "blackboard") if ident == main else ("description", "params")
        )
        for key in wanted:
            value = model.params if key == "params" else model.meta.get(key)
            if value is None or (key in ("params", "description") and not value):
                continue
            entry[key] = value
            keys[key] = model.places.get(key, (model.el or t, None))
        for pname in model.params:
            imp.key_origins[(id(model.params), pname)] = model.places[pname]
        entry["root"] = root_node
        imp.came_from(entry, t)
        imp.key_origins.update({(id(entry), k): v for k, v in keys.items()})
        if ident == main:
            out = entry
        else:
            subtrees[imp.tree_name(ident)] = entry
    if imp.errors:
        imp.raise_errors()
    if subtrees:
        root_node = out.pop("root")
        out["subtrees"] = subtrees
        out["root"] = root_node
    return out, imp


def import_xml(data: bytes | str, filename: str, registry: Registry) -> dict[str, Any]:
    """The tree file (as plain data) of BT.CPP v4 XML; InputError with every located error."""
    return _import(data, filename, registry)[0]


def imported_tree(
    data: bytes, filename: str, registry: Registry, config: dict[str, Any], base_dir: Path
) -> str:
    """The YAML tree file of BT.CPP v4 XML ``data``, validated like any tree (subtree files
    resolve from ``base_dir``); every error, the loader's too, at its place in the XML."""
    tree, imp = _import(data, filename, registry)
    text = f"# imported from {printable(Path(filename).name)} (BehaviorTree.CPP v4 XML)\n" + dump_yaml(tree)
    size = len(text.encode("utf-8", "surrogatepass"))
    if size > MAX_FILE_BYTES:
        raise InputError.at(
            filename,
            f"the imported tree would be {size // 1024} KiB of YAML, above the "
            f"{MAX_FILE_BYTES // 1024} KiB a tree file may have",
        )
    try:
        TreeLoader(registry, config).load_text(text, _IMPORTED, base_dir=base_dir)
    except InputError as exc:
        raise InputError(imp.map_back(exc.diagnostics, tree, text)) from None
    return text


def same_file(a: Path, b: Path) -> bool:
    """Whether paths ``a`` and ``b`` name one file (through links too)."""
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
        return a.resolve() == b.resolve()
    except (OSError, RuntimeError):  # a loop of links: not the same file as anything readable
        return False


def write_btcpp(args: Any, loader_factory: Any) -> int:
    """``show TREE --format btcpp [--out FILE]``: the XML to FILE or stdout; exit status."""
    from .engine.registry import builtin_registry

    out = None
    if args.out:
        out = inputs.writable_path(args.out, "BT.CPP XML file")  # before the work
        if same_file(out, loader_factory().find_tree(args.tree)):
            raise InputError.at(args.out, "--out is the tree file itself; the XML would replace the tree")
    text = export_tree(args.tree, loader_factory, builtin_registry())
    if out is not None:
        inputs.write_output(out, text, "BT.CPP XML file")
        print(f"wrote {args.out}")
    else:
        print(text, end="")
    return 0


class _Dumper(getattr(yaml, "CSafeDumper", yaml.SafeDumper)):  # type: ignore[misc]
    """Writes every value in place: no anchors and aliases, so that each part of the YAML maps
    back to the XML it came from."""

    def ignore_aliases(self, data: Any) -> bool:
        return True


def dump_yaml(tree: dict[str, Any]) -> str:
    return yaml.dump(tree, Dumper=_Dumper, sort_keys=False, allow_unicode=True, width=110)


__all__ = ["export_tree", "import_xml", "imported_tree", "literal", "nodes_model", "parse_literal"]
