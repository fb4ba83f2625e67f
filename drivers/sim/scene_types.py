"""The scene object types: what ``sim.scene`` entries and ``sim.object`` names may be.

A task registers a factory under a type name with the typed section of the type's keys (a
:class:`SceneItem`), and may register a *resolver* that makes a scene item of a ``sim.object``
name (an entry of the object catalogue). The config's ``sim:`` section checks its entries
against this registry when the configuration loads, so it sits below the config and knows no
object, no world and no scene physics (:mod:`drivers.sim.scene`); the modules of
:mod:`drivers.sim.objects`, which register the types, are imported the first time a type is
asked for::

    class Pebble(SceneItem):
        radius_mm: Number = Field(8.0, gt=0, description="its radius, mm")

    @register_object_type("pebble", Pebble)
    def _make(item: Pebble) -> SceneObject:
        return PebbleObject(item.radius_mm)
"""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Callable
from typing import Annotated, Any

from pydantic import AfterValidator, WithJsonSchema

from bt_gripper.sections import ConfigFieldError, Field, Section, Text, Words, validate_as


class SceneItem(Section):
    """One scene object as the config writes it: its ``type`` and that type's own keys."""

    type: Text = Field(description="a registered scene object type")


ObjectFactory = Callable[[Any], Any]
"""``factory(item) -> SceneObject`` from the type's checked :class:`SceneItem`."""
ObjectResolver = Callable[[Any, str], "SceneItem | None"]
"""``resolver(settings, name)``: the scene item for ``sim.object: name``, or None if not its."""

_TYPES: dict[str, tuple[type[SceneItem], ObjectFactory, bool]] = {}
_RESOLVERS: list[ObjectResolver] = []
_plugins_loaded = False


def register_object_type(name: str, item: type[SceneItem], *, listed: bool = True
                         ) -> Callable[[ObjectFactory], ObjectFactory]:
    """Decorator registering ``factory(item) -> SceneObject`` as scene type ``name``, whose keys
    ``item`` declares; ``listed=False``: a type only a resolver makes (not in ``sim.scene``)."""

    def deco(factory: ObjectFactory) -> ObjectFactory:
        if name in _TYPES and _TYPES[name][1] is not factory:
            raise ValueError(f"scene object type {name!r} is registered twice")
        _TYPES[name] = (item, factory, listed)
        return factory

    return deco


def register_object_resolver(resolver: ObjectResolver) -> ObjectResolver:
    """Decorator registering a resolver of ``sim.object`` names (see the module docstring)."""
    if resolver not in _RESOLVERS:
        _RESOLVERS.append(resolver)
    return resolver


def resolve_object(settings: Any, name: str) -> SceneItem | None:
    """The scene item a resolver makes of ``sim.object: name``, or None if none knows it."""
    _load_plugins()
    for resolver in _RESOLVERS:
        item = resolver(settings, name)
        if item is not None:
            return item
    return None


def object_types() -> list[str]:
    """Names of the scene object types a config may list in ``sim.scene``."""
    _load_plugins()
    return sorted(name for name, (_, _, listed) in _TYPES.items() if listed)


def factory_of(item: SceneItem) -> ObjectFactory:
    """The registered factory of ``item``'s type."""
    _load_plugins()
    return _TYPES[item.type][1]


def scene_item(value: Any) -> SceneItem:
    """A ``sim.scene`` entry as its type's checked item."""
    _load_plugins()
    if not isinstance(value, dict) or "type" not in value:
        raise ValueError(f"expected a mapping with a 'type', got {value!r}")
    kind = value["type"]
    entry = _TYPES.get(kind) if isinstance(kind, str) else None
    if entry is None or not entry[2]:
        if kind == "buried_object":
            raise ConfigFieldError("type", "buried_object is created from the objects: catalogue with "
                                           "sim.object: NAME")
        raise ConfigFieldError("type", f"unknown scene object type {kind!r}; known types: "
                                       f"{', '.join(object_types())}")
    return validate_as(entry[0], value)


SceneEntry = Annotated[Any, AfterValidator(scene_item), Words("{type: NAME, ...}"),
                       WithJsonSchema({"type": "object", "required": ["type"],
                                       "properties": {"type": {"type": "string"}}})]
"""A ``sim.scene`` list item: a mapping with a registered ``type`` and that type's keys."""


def _load_plugins() -> None:
    global _plugins_loaded
    if _plugins_loaded:
        return
    _plugins_loaded = True
    package = importlib.import_module("drivers.sim.objects")
    for info in pkgutil.iter_modules(package.__path__):
        importlib.import_module(f"{package.__name__}.{info.name}")
