"""The registry: every node kind a tree may use, by name (BehaviorTree.CPP's factory).

:data:`BUILTINS` is the explicit list of the built-in node classes (:mod:`.nodes`); a class may
be registered a second time under another name with some of its arguments fixed, as BT.CPP
registers ``SequenceNode`` a second time as ``AsyncSequence`` (``reactive_sequence`` is
``Sequence`` with ``memory: false``; ``fallback`` is another name of ``selector``). The skills
come from the entry-point group ``bt_gripper.skills``: any installed distribution can add skills
by naming, in its metadata, a callable that returns skill classes (or registers them into the
registry it is given), an iterable of classes, or a module whose import registers them with
:func:`register`. The engine imports no skill package by name. One name is one node kind: a
second registration of a name is an error.

Every entry carries its class's :class:`~.spec.Manifest`, from which the loader, the JSON
Schema, the ``skills`` listing, ``docs/skills.md`` and the BT.CPP export are all made.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

from py_trees import behaviour

from .nodes import (
    Check,
    Delay,
    ForceFailure,
    ForceSuccess,
    Guard,
    Inverter,
    OneShot,
    Parallel,
    Repeat,
    Retry,
    Selector,
    Sequence,
    SetValue,
    Timeout,
    Wait,
)
from .skill import Skill
from .spec import Field, Manifest

ENTRY_POINT_GROUP = "bt_gripper.skills"
#: kind keys the loader expands itself: a skill by catalogue name, a subtree by name or file
STRUCTURAL_KINDS = ("skill", "subtree")
#: keys a node mapping may carry besides its kind key, per structural kind
NODE_EXTRA_KEYS = {"skill": ("name", "with", "out"), "subtree": ("name", "with", "remap")}


@dataclass(frozen=True)
class Entry:
    """One registered node kind: its manifest, its class, and the arguments its registration fixes."""

    manifest: Manifest
    cls: type
    fixed: Mapping[str, Any] = field(default_factory=dict)
    skill: bool = False

    @property
    def name(self) -> str:
        return self.manifest.name

    def build(
        self,
        name: str,
        values: dict[str, Any],
        children: list[behaviour.Behaviour] | None = None,
        inputs: dict[str, str] | None = None,
        outputs: dict[str, str] | None = None,
    ) -> behaviour.Behaviour:
        """The node ``name`` from checked values (defaults filled in here) and built children.

        A plain py_trees behaviour registered as a skill is built as
        ``cls(name=NAME, **parameters)``, as py_trees' own behaviours are written.
        """
        if self.skill and issubclass(self.cls, Skill):
            return self.cls(name, params=values, inputs=inputs, outputs=outputs)
        full = {**self.manifest.defaults(), **values, **self.fixed}
        if self.skill:
            return self.cls(name=name, **full)  # type: ignore[no-any-return]
        return self.cls.build(name, full, children or [])  # type: ignore[attr-defined,no-any-return]


def builtin(
    cls: type, name: str | None = None, description: str = "", *, alias_of: str | None = None, **fixed: Any
) -> Entry:
    """``cls`` under its manifest's name, or under ``name`` with the arguments ``fixed`` (no
    longer parameters there); ``alias_of`` names the kind this one is another spelling of."""
    manifest: Manifest = cls.MANIFEST  # type: ignore[attr-defined]
    if name is not None:
        manifest = dataclasses.replace(
            manifest,
            name=name,
            description=description or f"another name of {alias_of}",
            params={k: f for k, f in manifest.params.items() if k not in fixed},
            alias_of=alias_of,
        )
    return Entry(manifest, cls, fixed)


#: the built-in node kinds, in the order of the docs
BUILTINS: tuple[Entry, ...] = (
    builtin(Sequence),
    builtin(
        Sequence, "reactive_sequence", "as sequence, but re-ticks earlier children every tick", memory=False
    ),
    builtin(Selector),
    builtin(Selector, "fallback", alias_of="selector"),
    builtin(
        Selector, "reactive_selector", "as selector, but re-ticks earlier children every tick", memory=False
    ),
    builtin(Selector, "reactive_fallback", alias_of="reactive_selector", memory=False),
    builtin(Parallel),
    builtin(Retry),
    builtin(Repeat),
    builtin(Timeout),
    builtin(Delay),
    builtin(Inverter),
    builtin(ForceSuccess),
    builtin(ForceFailure),
    builtin(OneShot),
    builtin(Guard),
    builtin(Check),
    builtin(SetValue),
    builtin(Wait),
)
#: every kind key a node may have, in the order of the docs
KINDS = (*(e.name for e in BUILTINS), *STRUCTURAL_KINDS)


class Registry:
    """Every node kind by name: the built-ins and the registered skills (BT.CPP's factory).

    A skill is a subclass of :class:`~.skill.Skill` with a ``MANIFEST``, or any py_trees
    behaviour registered with a manifest (``register(cls, manifest)``). The skill methods
    (:meth:`names`, :meth:`manifests`, ``len``, ``in``) see the skills only.
    """

    def __init__(self) -> None:
        self._builtins = {e.name: e for e in BUILTINS}
        self._skills: dict[str, Entry] = {}

    def register(self, cls: type[Any], manifest: Manifest | None = None) -> type[Any]:
        """Register skill ``cls`` under its manifest's name; usable as a class decorator."""
        manifest = manifest if manifest is not None else getattr(cls, "MANIFEST", None)
        if not isinstance(manifest, Manifest):
            raise TypeError(
                f"{cls.__name__} has no MANIFEST (a bt_gripper.engine.spec.Manifest); "
                "give one: registry.register(cls, Manifest(...))"
            )
        name = manifest.name
        if name in self._skills:
            first = self._skills[name].cls
            raise ValueError(
                f"skill '{name}' is already registered by {first.__module__}.{first.__qualname__}"
            )
        if name in self._builtins or name in STRUCTURAL_KINDS:
            raise ValueError(f"skill '{name}': the name of a built-in node kind")
        self._skills[name] = Entry(manifest, cls, skill=True)
        return cls

    def builtin(self, kind: str) -> Entry | None:
        return self._builtins.get(kind)

    def builtins(self) -> tuple[Entry, ...]:
        return BUILTINS

    def skill(self, name: str) -> Entry | None:
        return self._skills.get(name)

    def skills(self) -> list[Entry]:
        return [self._skills[n] for n in self.names()]

    def get(self, name: str) -> type[Any] | None:
        """The class of skill ``name``."""
        entry = self._skills.get(name)
        return entry.cls if entry is not None else None

    def manifest(self, name: str) -> Manifest | None:
        entry = self._skills.get(name)
        return entry.manifest if entry is not None else None

    def names(self) -> list[str]:
        return sorted(self._skills)

    def classes(self) -> list[type[Any]]:
        return [e.cls for e in self.skills()]

    def manifests(self) -> Iterator[Manifest]:
        for entry in self.skills():
            yield entry.manifest

    def __contains__(self, name: object) -> bool:
        return name in self._skills

    def __len__(self) -> int:
        return len(self._skills)


#: The registry the built-in skills (``skills/``) register into.
SKILLS = Registry()


def register(cls: type[Skill]) -> type[Skill]:
    """Class decorator: register a built-in skill in :data:`SKILLS`."""
    return SKILLS.register(cls)


def _add(registry: Registry, obj: Any, source: str) -> None:
    """Register what an entry point names: a module, a callable or an iterable of classes."""
    import inspect
    import types

    if isinstance(obj, types.ModuleType):
        return  # a module: loading it ran its @register decorators (see discover_registry)
    if isinstance(obj, type):
        items: Any = [obj]
    elif callable(obj):
        try:
            takes_registry = bool(inspect.signature(obj).parameters)
        except (TypeError, ValueError):
            takes_registry = False
        items = obj(registry) if takes_registry else obj()
    else:
        items = obj
    for cls in items or ():
        if registry.get(cls.MANIFEST.name) is not cls:  # classes listed must carry their MANIFEST
            try:
                registry.register(cls)
            except ValueError as exc:
                raise ValueError(f"{exc}; entry point {source}") from None


def discover_registry(group: str = ENTRY_POINT_GROUP) -> Registry:
    """A new registry with every skill that installed distributions declare in ``group``.

    Skills registered with :func:`register` by an import (lab code) are included too.
    """
    from importlib.metadata import entry_points

    registry = Registry()
    for ep in sorted(entry_points(group=group), key=lambda e: (e.name, e.value)):
        source = f"'{ep.name} = {ep.value}' ({group})"
        _add(registry, ep.load(), source)
    _merge(registry, SKILLS)
    return registry


def _merge(registry: Registry, other: Registry) -> None:
    for name in other.names():
        cls, manifest = other.get(name), other.manifest(name)
        if registry.get(name) is not cls:
            registry.register(cls, manifest)  # type: ignore[arg-type]


_DISCOVERED: list[Registry] = []


def builtin_registry() -> Registry:
    """The skills of every installed distribution (discovered once per process)."""
    if not _DISCOVERED:
        _DISCOVERED.append(discover_registry())
    registry = _DISCOVERED[0]
    _merge(registry, SKILLS)  # registered by an import since the discovery
    return registry


def format_manifest(m: Manifest, *, width: int = 100) -> list[str]:
    """Lines of text describing one skill for the ``skills`` listing."""
    lines = [f"{m.name}: {m.description}"]
    for pname, p in m.params.items():
        lines.append(f"    {pname}: {p.describe()} - {p.description}")
    for title, ports in (("reads", m.inputs), ("writes", m.outputs)):
        for pname, port in ports.items():
            optional = " (optional)" if title == "reads" and not port.required else ""
            lines.append(f"    {title} {port.key} ({pname}){optional} - {port.description}")
    for sname, p in m.settings.items():
        lines.append(f"    config skills.{m.name}.{sname}: {p.describe()} - {p.description}")
    for sname, p in m.shared_settings.items():
        lines.append(f"    config skills.{sname}: {p.describe()} - {p.description}")
    return lines


# -- the catalogue, generated from the spec (``skills --format``, docs/skills.md) -------------------
def field_json(f: Field) -> dict[str, Any]:
    """A field as plain data: what a tool needs to offer and check a value."""
    out: dict[str, Any] = {"type": f.type, "description": f.description, "required": f.required}
    if not f.required:
        out["default"] = f.default
    for name in ("unit", "minimum", "maximum", "exclusive_minimum", "exclusive_maximum"):
        if getattr(f, name) is not None:
            out[name] = getattr(f, name)
    if f.choices is not None:
        out["choices"] = list(f.choices)
    if f.also:
        out["also"] = list(f.also)
    if f.nullable:
        out["nullable"] = True
    if f.limit:
        out["limit"] = f"limits.{f.limit}"
    out["references"] = f.refs
    return out


def catalogue_json(registry: Registry) -> list[dict[str, Any]]:
    """Every skill's spec entry as plain data (``skills --format json``)."""
    out = []
    for m in registry.manifests():
        out.append(
            {
                "name": m.name,
                "description": m.description,
                "params": {n: field_json(p) for n, p in m.params.items()},
                "inputs": {
                    n: {"key": p.key, "description": p.description, "required": p.required}
                    for n, p in m.inputs.items()
                },
                "outputs": {n: {"key": p.key, "description": p.description} for n, p in m.outputs.items()},
                "settings": {f"skills.{m.name}.{n}": field_json(p) for n, p in m.settings.items()}
                | {f"skills.{n}": field_json(p) for n, p in m.shared_settings.items()},
            }
        )
    return out


def _md(text: str) -> str:
    return text.replace("|", "\\|")


_NONE = "-"


def _field_row(name: str, f: Field, alternative: bool = False) -> str:
    rng = f.allowed()
    if f.also:
        rng = " or ".join(x for x in (rng, ", ".join(map(str, f.also))) if x)
    rng = _md(rng)
    if f.limit:
        rng = ", ".join(x for x in (rng, f"within `limits.{f.limit}`") if x)
    if alternative:
        default = "one of these"
    elif f.required:
        default = "required"
    else:
        default = f"`{json.dumps(f.default)}`" if f.default is not None else "`null`"
    ref = "yes" if f.refs else "no"
    cells = [f"`{name}`", f.type, f.unit or _NONE, rng or _NONE, default, ref, _md(f.description)]
    return "| " + " | ".join(cells) + " |"


CATEGORY_TITLES = {
    "composite": "Composites",
    "decorator": "Decorators",
    "condition": "Conditions",
    "leaf": "Leaves",
}
_FIELD_HEADER = (
    "| parameter | type | unit | range | default | `{key}` | description |\n|---|---|---|---|---|---|---|"
)


def catalogue_markdown(registry: Registry) -> str:
    """``docs/skills.md``: every node kind and every skill of the registry, as Markdown."""
    lines = [
        "# Node kinds and skills",
        "",
        "<!-- Generated from the node classes' manifests by `python main.py skills --format markdown`;",
        "     do not edit by hand (tests/test_docs.py fails when this file is stale). -->",
        "",
        "Every parameter is checked when a tree loads: type, unit, range, required or default.",
        'The `{key}` column says whether a `"{bb.key}"` reference (read when the node starts) may stand',
        "for the value; `$params.NAME` and `$config.A.B` may stand for any value. A value within",
        "`limits.KEY` is checked against that safety limit of the configuration when the tree loads",
        "(a `{key}` value when the node starts, and every command by the safety layer).",
        "",
        "## Built-in node kinds",
        "",
    ]
    shapes = {
        "list": "`children:` (a non-empty list)",
        "one": "`child:` (one node)",
        "guard": "`condition:` and `child:`",
    }
    for category, title in CATEGORY_TITLES.items():
        lines += [f"### {title}", ""]
        for m in (e.manifest for e in BUILTINS if e.manifest.category == category):
            alias = f" (another name of `{m.alias_of}`)" if m.alias_of else ""
            lines.append(f"#### `{m.name}`{alias}")
            lines += ["", m.description[0].upper() + m.description[1:] + ".", ""]
            if m.children in shapes:
                lines += [f"Children: {shapes[m.children]}.", ""]
            if m.one_of:
                lines += [f"Exactly one of: {', '.join(f'`{o}`' for o in m.one_of)}.", ""]
            if m.params:
                rows = [_field_row(n, f, n in m.one_of) for n, f in m.params.items()]
                lines += [_FIELD_HEADER, *rows, ""]
    lines += [
        "## Skills",
        "",
        "`skill: NAME`, with parameters under `with:` and output renames under `out:`.",
        "",
    ]
    for m in registry.manifests():
        lines += [f"### `{m.name}`", "", m.description[0].upper() + m.description[1:] + ".", ""]
        if m.params:
            lines += [_FIELD_HEADER, *(_field_row(n, p) for n, p in m.params.items()), ""]
        for title, ports in (("Reads", m.inputs), ("Writes", m.outputs)):
            if ports:
                lines.append(f"{title}:")
                lines.append("")
                for pname, port in ports.items():
                    optional = " (optional)" if title == "Reads" and not port.required else ""
                    lines.append(f"- `{port.key}` (`{pname}`){optional}: {port.description}")
                lines.append("")
        settings = [(f"skills.{m.name}.{n}", p) for n, p in m.settings.items()]
        settings += [(f"skills.{n}", p) for n, p in m.shared_settings.items()]
        if settings:
            lines += ["Configuration:", ""]
            lines += [f"- `{key}`: {p.describe()}: {p.description}" for key, p in settings]
            lines.append("")
    return "\n".join(lines).rstrip() + "\n"
