"""The loader: a generic walk of a tree file over the registry's node kinds.

The walker reads each node mapping, finds its kind's entry in the registry (for ``skill:``,
the skill's), checks the body's keys and every parameter against the kind's
:class:`~..spec.Manifest` (the configured safety limits too), resolves values (:mod:`.values`),
walks the children in the manifest's shape and builds the node. Subtrees are expanded in
place (:mod:`.subtrees`). Every error is collected with its position, so that one pass reports
all errors of a file; the dataflow check runs last.
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ...errors import Diagnostic, InputError
from ...fields import did_you_mean
from ..nodes.base import Ref, has_refs
from ..registry import ENTRY_POINT_GROUP, KINDS, NODE_EXTRA_KEYS, Registry
from ..skill import Skill
from ..spec import BB_KEY_RE, Manifest, check_field, check_limit, is_number
from ..spec import describe_value as show
from ..yamlsrc import INVALID_VALUE, Mark, YList, YMap, parse_text
from . import names
from .dataflow import Built, Flow, FlowRead, check_dataflow
from .files import FileReader, TreeFile, find_tree
from .subtrees import expand_subtree
from .tree import LoadedTree
from .values import PARAM_NAME_RE, Scope, ValueResolver, is_bad

MAX_NODE_DEPTH = 64
MAX_NODES = 20_000
MAX_TREE_NAME_CHARS = 64
TREE_NAME_RE = re.compile(r"^[a-z0-9_]+$")


def repo_root() -> Path:
    return Path(__file__).resolve().parents[3]


def _refs_in(v: Any) -> list[str]:
    if isinstance(v, Ref):
        return [v.key]
    if isinstance(v, list):
        return [k for x in v for k in _refs_in(x)]
    if isinstance(v, dict):
        return [k for x in v.values() for k in _refs_in(x)]
    return []


class TreeLoader:
    """Loads tree files against a skill registry and a configuration.

    Args:
        registry: the node kinds and skills that trees may use.
        config: the loaded configuration (for ``$config`` references and named poses).
        search_path: folders where tree files named without a path are found (``trees/``);
            subtree files must lie inside one of them or beside the top-level tree file.
        strict_dataflow: a read of a key that no earlier node writes is a load error (the
            command line); otherwise it is kept in :attr:`LoadedTree.dataflow_errors` (tests
            and tools that fill the blackboard themselves).
        on_warning: called with each warning of a loaded tree (the command line prints them).
        settings: the checked settings of ``config`` (``bt_gripper.settings.Settings``, as the
            composition root gives them): the safety limits tree values are checked against
            (``limits``), the default rate (``rate_hz``) and the search path (``trees.path``).
            Without them they are read from ``config`` (a test's or a tool's plain mapping).
    """

    def __init__(
        self,
        registry: Registry,
        config: dict[str, Any] | None = None,
        search_path: list[Path] | None = None,
        *,
        strict_dataflow: bool = False,
        on_warning: Callable[[Diagnostic], None] | None = None,
        settings: Any = None,
    ) -> None:
        self.registry = registry
        self.config = config or {}
        if settings is not None:
            trees, rate, self._limits = settings.trees.path, settings.rate_hz, settings.limits
        else:  # a plain mapping (a test's, a tool's): what it leaves out, the default configuration says
            trees, rate, self._limits = self._plain_settings()
        if search_path is None:
            search_path = [Path(p) if Path(p).is_absolute() else repo_root() / p for p in trees]
        self.search_path = [p.resolve() for p in search_path]
        self.strict_dataflow = strict_dataflow
        self.on_warning = on_warning
        self.default_rate_hz = float(rate)
        self._errors: list[Diagnostic] = []
        self.files = FileReader(self._err, self._errors)
        self.values = ValueResolver(self.config, self._err)
        self.roots: list[Path] = []
        self._node_count = 0
        self.extra_blackboard: list[tuple[str, Any]] = []
        self.base_dir_for_text = Path.cwd()
        poses = self.config.get("poses")
        self._poses = poses if isinstance(poses, dict) else None

    def _plain_settings(self) -> tuple[list[str], float, Any]:
        """The search path, default rate and limits of a plain config mapping: its own where it
        has them (without ``limits:`` no value is checked against a limit), else the default
        configuration's."""
        trees = (self.config.get("trees") or {}).get("path")
        rate = self.config.get("rate_hz")
        if not trees or not (is_number(rate) and rate > 0):
            from ..config import default_settings

            defaults = default_settings()
            trees = trees or defaults.trees.path
            rate = rate if is_number(rate) and rate > 0 else defaults.rate_hz
        return list(trees), float(rate), self.config.get("limits")

    # -- entry points -----------------------------------------------------------------------
    def find_tree(self, name: str) -> Path:
        """A tree given as a path, or as a name (with or without ``.yaml``) in the search path."""
        return find_tree(name, self.search_path)

    def load(self, name: str | Path) -> LoadedTree:
        """Load, validate and build a tree file; raises :class:`InputError` with every error."""
        path = self.find_tree(str(name))
        self.roots = [*self.search_path, path.parent]
        return self._finish(self.files.read(path))

    def load_text(self, text: str, filename: str = "<tree>", base_dir: Path | None = None) -> LoadedTree:
        """Load a tree from a string (tests, tools); subtree files resolve from ``base_dir``."""
        base = (base_dir or Path.cwd()).resolve()
        self.roots = [*self.search_path, base]
        self.base_dir_for_text = base
        doc, errors = parse_text(text, filename)
        self._errors += errors
        return self._finish(self.files.make(None, filename, doc) if doc is not None else None)

    # -- the tree ---------------------------------------------------------------------------
    def _finish(self, file: TreeFile | None) -> LoadedTree:
        tree = self._build_tree(file) if file is not None else None
        if tree is not None and self.strict_dataflow:
            self._errors += tree.dataflow_errors
        if self._errors or tree is None:
            errors = sorted(set(self._errors), key=lambda d: (d.file, d.line, d.col, d.message))
            raise InputError(
                errors or [Diagnostic(file.display if file else "<tree>", 1, 1, "tree could not be loaded")]
            )
        if self.on_warning is not None:
            for warning in tree.warnings:
                self.on_warning(warning)
        return tree

    def _build_tree(self, file: TreeFile) -> LoadedTree | None:
        doc = file.doc
        name = doc.get("name")
        if "name" not in doc:
            self._missing(doc, "name", doc.mark, "missing 'name' (the tree's name, [a-z0-9_]+)")
        elif not isinstance(name, str) or not TREE_NAME_RE.match(name):
            self._err(doc.value_mark("name"), f"name: expected [a-z0-9_]+, got {show(name)[:80]}")
        elif len(name) > MAX_TREE_NAME_CHARS:
            self._err(
                doc.value_mark("name"),
                f"name: at most {MAX_TREE_NAME_CHARS} characters (it names the run folder), got {len(name)}",
            )
        description = doc.get("description", "")
        if not isinstance(description, str):
            self._err(doc.value_mark("description"), "description: expected text")
            description = ""
        rate_hz = doc.get("rate_hz", self.default_rate_hz)
        if not is_number(rate_hz) or not 0 < rate_hz <= 1000:
            self._err(
                doc.value_mark("rate_hz"), f"rate_hz: expected a number in (0, 1000] Hz, got {show(rate_hz)}"
            )
            rate_hz = self.default_rate_hz
        scope = Scope(file, {}, {}, None, (file.ident,))
        scope.params = self.declared_params(doc, scope)
        init = self.initial_blackboard(doc, scope)
        if "root" not in doc:
            self._missing(doc, "root", doc.mark, "missing 'root' (exactly one node)")
            return None
        built = self.node(
            doc["root"],
            doc.value_mark("root"),
            scope,
            names.default_name(doc["root"], 0, [doc["root"]]),
            "",
            1,
        )
        if built is None:
            return None
        files = sorted(f.display for f in self.files.files.values() if f is not None)
        blackboard = init + self.extra_blackboard
        errors, warnings = check_dataflow(built.flow, {k for k, _ in blackboard})
        return LoadedTree(
            name=str(name),
            description=description,
            file=file.display,
            rate_hz=float(rate_hz),
            root=built.node,
            blackboard=blackboard,
            files=files or [file.display],
            warnings=warnings,
            dataflow_errors=errors,
        )

    def initial_blackboard(self, doc: YMap, scope: Scope) -> list[tuple[str, Any]]:
        raw = doc.get("blackboard")
        if raw is None:
            return []
        if not isinstance(raw, YMap):
            self._err(doc.value_mark("blackboard"), "blackboard: expected a mapping of key to value")
            return []
        out = []
        for key, value in raw.items():
            if not BB_KEY_RE.match(key):
                self._err(raw.key_mark(key), f"blackboard: bad key '{key}' (expected a dot path like a.b_c)")
                continue
            resolved = self.values.value(value, raw.value_mark(key), scope, f"blackboard.{key}")
            if has_refs(resolved):
                self._err(raw.value_mark(key), f"blackboard.{key}: initial values cannot read the blackboard")
            out.append((scope.map_key(key), resolved))
        return out

    def declared_params(self, owner: YMap, scope: Scope) -> dict[str, Any]:
        """A tree's or subtree's params: declared defaults, overridden by the caller's ``with``."""
        raw = owner.get("params")
        declared: dict[str, Any] = {}
        if raw is not None and not isinstance(raw, YMap):
            self._err(owner.value_mark("params"), "params: expected a mapping of name to default")
        elif raw is not None:
            for pname, default in raw.items():
                if not PARAM_NAME_RE.match(pname):
                    self._err(raw.key_mark(pname), f"params: bad name '{pname}'")
                declared[pname] = self.values.value(
                    default, raw.value_mark(pname), scope, f"params.{pname}", allow_params=False
                )
        return declared

    # -- errors -----------------------------------------------------------------------------
    def _err(self, mark: Mark, message: str) -> None:
        self._errors.append(mark.error(message))

    def err(self, mark: Mark, message: str) -> None:
        self._err(mark, message)

    def _missing(self, where: dict[str, Any], key: str, mark: Mark, message: str) -> None:
        """Report a missing key, unless a misspelt key already named it as 'did you mean'."""
        if not difflib.get_close_matches(key, [k for k in where if k != key], n=1, cutoff=0.6):
            self._err(mark, message)

    # -- nodes ------------------------------------------------------------------------------
    def node(self, y: Any, mark: Mark, scope: Scope, name: str, parent_path: str, depth: int) -> Built | None:
        """Check and build one node (and its children); None after an error."""
        if y is INVALID_VALUE:
            return None
        if depth > MAX_NODE_DEPTH:
            self._err(mark, f"nodes nested deeper than {MAX_NODE_DEPTH} levels")
            return None
        self._node_count += 1
        if self._node_count > MAX_NODES:
            if self._node_count == MAX_NODES + 1:
                self._err(mark, f"tree has more than {MAX_NODES} nodes (after subtree expansion)")
            return None
        if not isinstance(y, YMap):
            self._err(mark, f"a node must be a mapping with one kind key ({', '.join(KINDS)}), got {show(y)}")
            return None
        kinds = [k for k in y if k in KINDS]
        if len(kinds) > 1:
            self._err(y.key_mark(kinds[1]), f"node has two kind keys: '{kinds[0]}' and '{kinds[1]}'")
            return None
        if not kinds:
            unknown = [k for k in y if k != "name"]
            if unknown:
                key = unknown[0]
                self._err(y.key_mark(key), f"unknown node kind '{key}'{did_you_mean(key, KINDS)}")
            else:
                self._err(mark, f"node has no kind key (one of {', '.join(KINDS)})")
            return None
        kind = kinds[0]
        allowed = NODE_EXTRA_KEYS.get(kind, ("name",))
        for key in y:
            if key != kind and key not in allowed:
                self._err(y.key_mark(key), f"{kind}: unknown key '{key}'{did_you_mean(key, allowed)}")
        explicit = y.get("name")
        if explicit is not None:
            why = names.name_problem(explicit)
            if why:
                self._err(y.value_mark("name"), f"name: {why}")
        path = f"{parent_path}/{name}" if parent_path else name
        built: Built | None
        if kind == "skill":
            built = self._skill(y, scope, name)
        elif kind == "subtree":
            built = expand_subtree(self, y, scope, name, path, depth)
        else:
            entry = self.registry.builtin(kind)
            assert entry is not None
            built = self._builtin(entry.manifest, y, scope, name, path, depth)
        if built is not None:
            built.node.path = path  # type: ignore[attr-defined]
            if kind != "subtree":  # an expanded subtree is its root node, of the root's kind
                built.node.kind = kind  # type: ignore[attr-defined]
        return built

    def body(self, spec: Manifest, y: YMap) -> YMap | None:
        """The node's body mapping, its keys checked against the manifest (shorthands expanded)."""
        kind = spec.name
        raw = y[kind]
        if spec.children == "list" and isinstance(raw, YList):  # `sequence: [child, ...]`
            body = YMap({"children": raw})
            body.mark, body.key_marks = raw.mark, {"children": raw.mark}
            body.value_marks = {"children": y.value_mark(kind)}
            return body
        if (
            spec.children == "one"
            and not spec.params
            and isinstance(raw, YMap)
            and "child" not in raw
            and names.peek(raw)[0]
        ):  # `inverter: {skill: x}`
            body = YMap({"child": raw})
            body.mark, body.key_marks, body.value_marks = raw.mark, {"child": raw.mark}, {"child": raw.mark}
            return body
        if not isinstance(raw, YMap):
            self._err(y.value_mark(kind), f"{kind}: expected a mapping, got {show(raw)}")
            return None
        allowed = spec.allowed_keys()
        for key in raw:
            if key not in allowed:
                self._err(raw.key_mark(key), f"{kind}: unknown key '{key}'{did_you_mean(key, allowed)}")
        if "name" in raw and "name" in y:
            beside = y.key_mark("name")
            self._err(
                raw.key_mark("name"),
                f"{kind}: name given twice, here inside the mapping and beside '{kind}' at line "
                f"{beside.line}, column {beside.col} (give it once)",
            )
        if "name" in raw and raw["name"] is not None:
            why = names.name_problem(raw["name"])
            if why:
                self._err(raw.value_mark("name"), f"name: {why}")
        return raw

    def fields(
        self,
        spec: Manifest,
        body: YMap,
        scope: Scope,
        where: str,
        kind_mark: Mark,
        *,
        report_missing: bool = True,
    ) -> tuple[dict[str, Any], list[FlowRead], bool]:
        """(given values, checked; the references they read; all fine) of a body's fields."""
        values: dict[str, Any] = {}
        reads: list[FlowRead] = []
        ok = True
        present = [f for f in spec.one_of if f in body]
        if spec.one_of and len(present) != 1:
            at = body.key_mark(present[1]) if len(present) > 1 else kind_mark
            self._err(
                at,
                f"{where}: expected exactly one of {', '.join(spec.one_of)}"
                + (f", got {', '.join(present)}" if present else ""),
            )
            ok = False
        for fname, f in spec.params.items():
            if fname not in body:
                if f.required and fname not in spec.one_of and report_missing:
                    self._missing(body, fname, kind_mark, f"{where}: missing '{fname}'")
                    ok = False
                elif not f.required and f.limit:  # a default the configured limits refuse
                    why = check_limit(f, f.default, self._limits)
                    if why:
                        self._err(kind_mark, f"{where}.{fname}: the default: {why} (give '{fname}')")
                        ok = False
                continue
            mark = body.value_mark(fname)
            v = self.values.value(body[fname], mark, scope, f"{where}.{fname}")
            if is_bad(v):
                ok = False
                continue
            refs = _refs_in(v)
            if refs and not f.refs:
                self._err(
                    mark,
                    f"{where}.{fname}: blackboard references are not allowed here "
                    "(a value is needed at load)",
                )
                ok = False
                continue
            if refs:  # checked when the node starts, against the values read
                if isinstance(v, Ref) or f.type in ("list", "any", "pose"):
                    reads += [FlowRead(k, mark, f"{where}.{fname}") for k in refs]
                    values[fname] = v
                    continue
                self._err(mark, f'{where}.{fname}: a reference must be the whole value, as "{{key}}"')
                ok = False
                continue
            why = check_field(f, v, self._poses) or check_limit(f, v, self._limits)
            if why:
                self._err(mark, f"{where}.{fname}: {why}")
                ok = False
                continue
            values[fname] = scope.map_key(v) if f.type == "key" else v
        return values, reads, ok

    def _builtin(
        self, spec: Manifest, y: YMap, scope: Scope, name: str, path: str, depth: int
    ) -> Built | None:
        kind = spec.name
        body = self.body(spec, y)
        if body is None:
            return None
        values, reads, ok = self.fields(spec, body, scope, kind, y.key_mark(kind))
        children: list[Built | None] = []
        if spec.children == "list":
            if "children" not in body:
                self._missing(
                    body,
                    "children",
                    y.key_mark(kind),
                    f"{kind}: missing 'children' (a non-empty list of nodes)",
                )
                return None
            items = body["children"]
            if not isinstance(items, YList) or not items:
                self._err(
                    body.value_mark("children"),
                    f"{kind}.children: expected a non-empty list of nodes, got {show(items)}",
                )
                return None
            child_names = names.children_names(items, name, self._err)
            children = [
                self.node(c, items.item_mark(i), scope, child_names[i], path, depth + 1)
                for i, c in enumerate(items)
            ]
        elif spec.children in ("one", "guard"):
            slots = ("condition", "child") if spec.children == "guard" else ("child",)
            for slot in slots:
                if slot not in body:
                    what = "one node" if slot == "child" else "a node"
                    self._missing(body, slot, y.key_mark(kind), f"{kind}: missing '{slot}' ({what})")
                    return None
            given = [body[s] for s in slots]
            for i, slot in enumerate(slots):
                child_name = names.default_name(body[slot], i, given)
                children.append(
                    self.node(body[slot], body.value_mark(slot), scope, child_name, path, depth + 1)
                )
        if not ok or any(c is None for c in children):
            return None
        kids = [c for c in children if c is not None]
        entry = self.registry.builtin(kind)
        assert entry is not None
        node = entry.build(name, values, [k.node for k in kids])
        node.spec = values  # type: ignore[attr-defined]
        writes = {values[spec.writes]} if spec.writes and spec.writes in values else set()
        flow = Flow(spec.flow, reads, writes, [k.flow for k in kids], values.get("success", "all") != "one")
        return Built(node, flow)

    def _skill(self, y: YMap, scope: Scope, name: str) -> Built | None:
        skill_name = y["skill"]
        if not isinstance(skill_name, str):
            self._err(y.value_mark("skill"), f"skill: expected a skill name, got {show(skill_name)}")
            return None
        entry = self.registry.skill(skill_name)
        if entry is None:
            known = self.registry.names()
            hint = did_you_mean(skill_name, known) or (
                "" if known else f" (no skills are registered: no installed package declares the "
                f"'{ENTRY_POINT_GROUP}' entry point; pip install -e . declares the shipped ones)"
            )
            self._err(y.value_mark("skill"), f"unknown skill '{skill_name}'{hint}")
            return None
        spec = entry.manifest
        ok = True
        raw = y.get("with")
        if raw is None:
            raw = YMap()
            raw.mark, raw.key_marks, raw.value_marks = y.mark, {}, {}
        elif not isinstance(raw, YMap):
            self._err(y.value_mark("with"), f"{skill_name}.with: expected a mapping of parameter to value")
            return None
        for pname in raw:
            if pname not in spec.params:
                known = ", ".join(spec.params) or "none"
                self._err(
                    raw.key_mark(pname),
                    f"{skill_name}: unknown parameter '{pname}'{did_you_mean(pname, spec.params)} "
                    f"(parameters: {known})",
                )
                ok = False
        for pname, f in spec.params.items():
            if f.required and pname not in raw:
                self._err(y.value_mark("skill"), f"{skill_name}: missing required parameter '{pname}'")
                ok = False
        params, reads, fields_ok = self.fields(
            spec, raw, scope, skill_name, y.value_mark("skill"), report_missing=False
        )
        ok = ok and fields_ok
        outputs = self._outputs(y, spec, skill_name)
        if outputs is None or not ok:
            return None
        final_out = {p: scope.map_key(outputs.get(p, port.key)) for p, port in spec.outputs.items()}
        final_in = {p: scope.map_key(port.key) for p, port in spec.inputs.items()}
        if not issubclass(entry.cls, Skill) and any(_refs_in(v) for v in params.values()):
            self._err(
                y.value_mark("skill"),
                f"{skill_name}: a plain py_trees behaviour takes its parameters at load, not as {{key}}",
            )
            return None
        node = entry.build(name, params, None, final_in, final_out)
        node_spec: dict[str, Any] = {"skill": skill_name, **params}
        if outputs:
            node_spec["out"] = {p: final_out[p] for p in outputs}
        node.spec = node_spec
        mark = y.value_mark("skill")
        reads += [
            FlowRead(final_in[p], mark, f"{skill_name}: input '{p}'")
            for p, port in spec.inputs.items()
            if port.required
        ]
        return Built(node, Flow("leaf", reads, set(final_out.values())))

    def _outputs(self, y: YMap, spec: Manifest, skill_name: str) -> dict[str, str] | None:
        """The ``out:`` renames by output port, or None after an error."""
        raw_out = y.get("out")
        if raw_out is None:
            return {}
        if not isinstance(raw_out, YMap):
            self._err(
                y.value_mark("out"), f"{skill_name}.out: expected a mapping of output to blackboard key"
            )
            return None
        outputs: dict[str, str] = {}
        ok = True
        by_key = {port.key: pname for pname, port in spec.outputs.items()}
        for out_name, new_key in raw_out.items():
            port_name = out_name if out_name in spec.outputs else by_key.get(out_name)
            if port_name is None:
                known = [*spec.outputs, *by_key]
                self._err(
                    raw_out.key_mark(out_name),
                    f"{skill_name}: no output '{out_name}'{did_you_mean(out_name, known)}"
                    f" (outputs: {', '.join(known) or 'none'})",
                )
                ok = False
            elif not isinstance(new_key, str) or not BB_KEY_RE.match(new_key):
                self._err(
                    raw_out.value_mark(out_name),
                    f"{skill_name}.out.{out_name}: expected a blackboard key, got {show(new_key)}",
                )
                ok = False
            else:
                outputs[port_name] = new_key
        return outputs if ok else None
