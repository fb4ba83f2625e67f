"""The skill registry: skill classes by catalogue name, with their manifests; discovery.

A skill class declares a :class:`Manifest` (parameters as :class:`Param` fields with type,
unit, default, range; blackboard inputs and outputs as :class:`Port`; its config settings).
Each registered skill becomes an entry of the node-type spec (:mod:`.spec`), from which the
loader, the ``skills`` listing, the JSON Schema and the docs are all made.

Skills are found through the entry-point group ``bt_gripper.skills``: any installed
distribution can add skills by naming, in its metadata, a callable that returns skill classes
(or registers them into the registry it is given), an iterable of classes, or a module whose
import registers them with :func:`register`. The engine imports no skill package by name.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from .spec import FIELD_TYPES, REQUIRED, Field, check_field, did_you_mean

if TYPE_CHECKING:
    from .skill import Skill

log = logging.getLogger(__name__)

ENTRY_POINT_GROUP = "bt_gripper.skills"
PARAM_TYPES = FIELD_TYPES

__all__ = [
    "ENTRY_POINT_GROUP",
    "REQUIRED",
    "Manifest",
    "Param",
    "Port",
    "SkillRegistry",
    "builtin_registry",
    "check_value",
    "did_you_mean",
    "discover_registry",
    "format_manifest",
    "register",
]


class Param(Field):
    """One skill parameter: a :class:`~.spec.Field` (type, description, default, unit, range).

    ``type`` is one of :data:`PARAM_TYPES`. A ``pose`` is a named pose of the config or a list
    ``[x_mm, y_mm, z_mm, rx_deg, ry_deg, rz_deg]``. ``default=REQUIRED`` makes it required;
    ``refs=False`` refuses ``{bb.key}`` references for it.
    """


@dataclass(frozen=True)
class Port:
    """A blackboard entry a skill reads (input) or writes (output), under its default key.

    ``required`` (inputs): the skill cannot run without it, so ``validate`` checks that the
    tree writes it before the skill runs. An input the skill reads with a default, or only
    after ``has()``, is ``required=False``.
    """

    key: str
    description: str
    required: bool = True


@dataclass(frozen=True)
class Manifest:
    """What a skill is, takes, reads and writes, and which config settings it reads.

    ``settings`` are keys under ``skills.<name>.`` of the configuration; ``shared_settings``
    keys directly under ``skills.`` that several skills read. Both are checked when the
    configuration loads, like every other config section.
    """

    name: str
    description: str
    params: dict[str, Param] = field(default_factory=dict)
    inputs: dict[str, Port] = field(default_factory=dict)
    outputs: dict[str, Port] = field(default_factory=dict)
    settings: dict[str, Param] = field(default_factory=dict)
    shared_settings: dict[str, Param] = field(default_factory=dict)


def check_value(param: Field, value: Any, poses: Iterable[str] | None = None) -> str | None:
    """Why ``value`` is not acceptable for ``param`` (None when it is); see :func:`.spec.check_field`."""
    return check_field(param, value, poses)


class SkillRegistry:
    """Skill classes by catalogue name, with their manifests; a duplicate name is an error.

    A skill is a subclass of :class:`~.skill.Skill` with a ``MANIFEST``, or any py_trees
    behaviour registered with a manifest (``register(cls, manifest)``): the loader builds the
    latter as ``cls(name=NAME, **parameters)``, as py_trees' own behaviours are written.
    """

    def __init__(self) -> None:
        self._skills: dict[str, type[Any]] = {}
        self._manifests: dict[str, Manifest] = {}

    def register(self, cls: type[Any], manifest: Manifest | None = None) -> type[Any]:
        """Register ``cls`` under its manifest's name; usable as a class decorator."""
        manifest = manifest if manifest is not None else getattr(cls, "MANIFEST", None)
        if not isinstance(manifest, Manifest):
            raise TypeError(
                f"{cls.__name__} has no MANIFEST (a bt_gripper.engine.registry.Manifest); "
                "give one: registry.register(cls, Manifest(...))"
            )
        if manifest.name in self._skills:
            first = self._skills[manifest.name]
            raise ValueError(
                f"skill '{manifest.name}' is already registered by {first.__module__}.{first.__qualname__}"
            )
        self._skills[manifest.name] = cls
        self._manifests[manifest.name] = manifest
        return cls

    def get(self, name: str) -> type[Any] | None:
        return self._skills.get(name)

    def manifest(self, name: str) -> Manifest | None:
        return self._manifests.get(name)

    def names(self) -> list[str]:
        return sorted(self._skills)

    def classes(self) -> list[type[Any]]:
        return [self._skills[n] for n in self.names()]

    def manifests(self) -> Iterator[Manifest]:
        for name in self.names():
            yield self._manifests[name]

    def __contains__(self, name: object) -> bool:
        return name in self._skills

    def __len__(self) -> int:
        return len(self._skills)


#: The registry the built-in skills (``skills/``) register into.
SKILLS = SkillRegistry()


def register(cls: type[Skill]) -> type[Skill]:
    """Class decorator: register a built-in skill in :data:`SKILLS`."""
    return SKILLS.register(cls)


def _add(registry: SkillRegistry, obj: Any, source: str) -> None:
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


def discover_registry(group: str = ENTRY_POINT_GROUP) -> SkillRegistry:
    """A new registry with every skill that installed distributions declare in ``group``.

    Skills registered with :func:`register` by an import (lab code) are included too.
    """
    from importlib.metadata import entry_points

    registry = SkillRegistry()
    for ep in sorted(entry_points(group=group), key=lambda e: (e.name, e.value)):
        source = f"'{ep.name} = {ep.value}' ({group})"
        _add(registry, ep.load(), source)
    _merge(registry, SKILLS)
    return registry


def _merge(registry: SkillRegistry, other: SkillRegistry) -> None:
    for name in other.names():
        cls, manifest = other.get(name), other.manifest(name)
        if registry.get(name) is not cls:
            registry.register(cls, manifest)  # type: ignore[arg-type]


_DISCOVERED: list[SkillRegistry] = []


def builtin_registry() -> SkillRegistry:
    """The skills of every installed distribution (discovered once per process)."""
    if not _DISCOVERED:
        _DISCOVERED.append(discover_registry())
    registry = _DISCOVERED[0]
    _merge(registry, SKILLS)  # registered by an import since the discovery
    return registry


def skill_settings_problems(registry: SkillRegistry, data: dict[str, Any]) -> list[tuple[str, str]]:
    """(dotted key, message) for every bad value under the config's ``skills:`` section.

    ``skills.<skill>.<setting>`` is checked against that skill's ``Manifest.settings`` and
    ``skills.<setting>`` against the ``shared_settings`` of the skills, with the same field
    check as tree parameters; unknown keys are errors with a did-you-mean.
    """
    section = data.get("skills")
    if section is None:
        return []
    if not isinstance(section, dict):
        return [("skills", "expected a mapping of skill name to settings")]
    per_skill = {m.name: m.settings for m in registry.manifests() if m.settings}
    shared: dict[str, Param] = {}
    for m in registry.manifests():
        shared.update(m.shared_settings)
    problems: list[tuple[str, str]] = []
    for name, value in section.items():
        key = f"skills.{name}"
        if name in shared:
            why = check_field(shared[name], value)
            if why:
                problems.append((key, why))
        elif name in per_skill:
            if not isinstance(value, dict):
                known_names = ", ".join(per_skill[name])
                problems.append((key, f"expected a mapping of setting to value ({known_names})"))
                continue
            for sname, svalue in value.items():
                known = per_skill[name]
                if sname not in known:
                    hint = did_you_mean(sname, known)
                    message = f"unknown setting{hint} (settings: {', '.join(known)})"
                    problems.append((f"{key}.{sname}", message))
                    continue
                why = check_field(known[sname], svalue)
                if why:
                    problems.append((f"{key}.{sname}", why))
        else:
            names = [*per_skill, *shared]
            hint = did_you_mean(name, names)
            if isinstance(value, dict) and value:  # located where its first value was written
                key = f"{key}.{next(iter(value))}"
                hint = f" '{name}'{hint}"
            problems.append((key, f"unknown skill setting{hint} (known: {', '.join(names) or 'none'})"))
    return problems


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
    out["references"] = f.refs
    return out


def catalogue_json(registry: SkillRegistry) -> list[dict[str, Any]]:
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
    rng = f.describe_range()
    if f.also:
        rng = " or ".join(x for x in (rng, ", ".join(map(str, f.also))) if x)
    if alternative:
        default = "one of these"
    elif f.required:
        default = "required"
    else:
        default = f"`{json.dumps(f.default)}`" if f.default is not None else "`null`"
    ref = "yes" if f.refs else "no"
    cells = [f"`{name}`", f.type, f.unit or _NONE, _md(rng) or _NONE, default, ref, _md(f.description)]
    return "| " + " | ".join(cells) + " |"


_FIELD_HEADER = (
    "| parameter | type | unit | range | default | `{key}` | description |\n|---|---|---|---|---|---|---|"
)


def catalogue_markdown(registry: SkillRegistry) -> str:
    """``docs/skills.md``: every node kind and every skill of the spec, as Markdown."""
    from .spec import BUILTIN_SPECS

    lines = [
        "# Node kinds and skills",
        "",
        "<!-- Generated from the node-type spec by `python main.py skills --format markdown`;",
        "     do not edit by hand (tests/test_docs.py fails when this file is stale). -->",
        "",
        "Every parameter is checked when a tree loads: type, unit, range, required or default.",
        'The `{key}` column says whether a `"{bb.key}"` reference (read when the node starts) may stand',
        "for the value; `$params.NAME` and `$config.A.B` may stand for any value.",
        "",
        "## Built-in node kinds",
        "",
    ]
    shapes = {
        "list": "`children:` (a non-empty list)",
        "one": "`child:` (one node)",
        "guard": "`condition:` and `child:`",
    }
    for category in ("composite", "decorator", "leaf"):
        lines += [f"### {category.capitalize()}s", ""]
        for spec in BUILTIN_SPECS:
            if spec.category != category:
                continue
            alias = f" (another name of `{spec.alias_of}`)" if spec.alias_of else ""
            lines.append(f"#### `{spec.kind}`{alias}")
            lines += ["", spec.description[0].upper() + spec.description[1:] + ".", ""]
            if spec.children in shapes:
                lines += [f"Children: {shapes[spec.children]}.", ""]
            if spec.one_of:
                lines += [f"Exactly one of: {', '.join(f'`{o}`' for o in spec.one_of)}.", ""]
            if spec.fields:
                rows = [_field_row(n, f, n in spec.one_of) for n, f in spec.fields.items()]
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
