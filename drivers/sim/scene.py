"""Scene objects: the extension point through which task physics plugs into the world.

A scene object is anything in the cell beyond the arm, gripper and fingers: an object held
between the fingers, objects buried in rice, a credit card on the table. The world core does
not know any of them; each one implements :class:`SceneObject`:

- ``attach(world)``: called once when added (take a seeded RNG with ``world.rng(name)``);
- ``step(world, dt_s)``: its own physics, called every world step after the devices moved
  (e.g. follow the TCP when grasped, sink into rice). Must be cheap: no image work here;
- ``grip_load(world)``: if it lies between the fingers, a :class:`GripLoad` (the opening at
  which both fingers touch it and its stiffness), which stops the WSG when squeezed; build it
  with ``world.series_load(width_mm, stiffness_n_per_mm)``;
- ``gel_source(world)``: if it touches the gel, a zero-argument callable that *captures the
  current state* (copy the numbers it needs; never read the world later) and returns the
  (H, W) float32 indentation map in mm when called. The tactile sensor takes these at each
  frame instant and calls them only if that frame is actually read, so idle phases render
  nothing. Build the map with :mod:`drivers.sim.contact`; maps of several objects are
  combined with ``np.maximum``.

New object types register a factory under a name, with the typed section of their keys (a
:class:`SceneItem`); the config's ``sim.scene`` list creates them, e.g. ``{type: sphere,
radius_mm: 8}``, checked with the rest of the configuration when it loads. ``sim.object: NAME``
adds one more: an object of type NAME with its defaults, or what a registered *resolver* makes
of NAME from the settings (``register_object_resolver``: e.g. an entry of the object catalogue);
``none`` adds nothing. Modules in the package :mod:`drivers.sim.objects` are imported
automatically, so a task issue adds a file there and edits nothing else::

    class Pebble(SceneItem):
        radius_mm: Number = Field(8.0, gt=0, description="its radius, mm")

    @register_object_type("pebble", Pebble)
    def _make(item: Pebble) -> SceneObject:
        return PebbleObject(item.radius_mm)
"""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Annotated, Any

import numpy as np
from pydantic import AfterValidator, WithJsonSchema

from bt_gripper.sections import ConfigFieldError, Field, Section, Text, Words, validate_as

if TYPE_CHECKING:
    from drivers.sim.gripper import GripLoad
    from drivers.sim.world import SimWorld

GelSource = Callable[[], np.ndarray]
"""Returns an indentation map captured earlier (see :meth:`SceneObject.gel_source`)."""



class SceneItem(Section):
    """One scene object as the config writes it: its ``type`` and that type's own keys."""

    type: Text = Field(description="a registered scene object type")


ObjectFactory = Callable[[Any], "SceneObject"]
"""``factory(item) -> SceneObject`` from the type's checked :class:`SceneItem`."""
ObjectResolver = Callable[[Any, str], "SceneItem | None"]
"""``resolver(settings, name)``: the scene item for ``sim.object: name``, or None if not its."""


class SceneObject:
    """Base class of everything a task adds to the simulated cell; override what applies
    (every hook has a do-nothing default)."""

    name: str = "object"

    def attach(self, world: SimWorld) -> None:
        """Called once when the object is added to ``world``."""

    def step(self, world: SimWorld, dt_s: float) -> None:
        """Advances the object's own state by ``dt_s`` (after the devices moved)."""

    def grip_load(self, world: SimWorld) -> GripLoad | None:
        """What the fingers meet if the object is between them, else None."""
        return None

    def gel_source(self, world: SimWorld) -> GelSource | None:
        """A capture of the object's contact with the gel now, or None if it does not touch."""
        return None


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


def build_object(item: SceneItem) -> SceneObject:
    """Creates one object from its checked item."""
    _load_plugins()
    return _TYPES[item.type][1](item)


def build_scene(items: Sequence[SceneItem]) -> list[SceneObject]:
    """Creates every object of the scene list."""
    return [build_object(item) for item in items]
