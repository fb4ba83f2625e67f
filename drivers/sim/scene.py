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

New object types register a factory under a name; the config's ``sim.scene`` list creates
them, e.g. ``{type: sphere, radius_mm: 8}``. ``sim.object: NAME`` adds one more: an object of
type NAME with its defaults, or what a registered *resolver* makes of NAME from the whole
config (``register_object_resolver``: e.g. an entry of an object catalogue); ``none`` adds
nothing. Modules in the package :mod:`drivers.sim.objects`
are imported automatically, so a task issue adds a file there and edits nothing else::

    @register_object_type("buried_object")
    def _make(r: FieldReader) -> SceneObject:
        return BuriedObject(radius_mm=r.number("radius_mm", gt=0))
"""

from __future__ import annotations

import dataclasses
import importlib
import pkgutil
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from drivers.base import ConfigFieldError, FieldReader

if TYPE_CHECKING:
    from drivers.sim.arm import ArmModel
    from drivers.sim.cell import Cell
    from drivers.sim.config import SimConfig
    from drivers.sim.fingers import FingerModel
    from drivers.sim.gripper import GripLoad, WsgModel

GelSource = Callable[[], np.ndarray]
"""Returns an indentation map captured earlier (see :meth:`SceneObject.gel_source`)."""

ObjectFactory = Callable[[FieldReader], "SceneObject"]
ObjectResolver = Callable[[Mapping[str, Any], str], "Mapping[str, Any] | None"]
"""``resolver(config, name)``: the scene item for ``sim.object: name``, or None if not its."""


class World(Protocol):
    """What a scene object may read and call on the world it is in.

    :class:`drivers.sim.world.SimWorld` is the world; the objects know it only as this, so the
    models below the world never import it.
    """

    config: SimConfig
    time_s: float
    arm: ArmModel
    gripper: WsgModel
    fingers: FingerModel
    cell: Cell
    sensor_shape: tuple[int, int]
    mm_per_px: float
    grip_object: SceneObject | None

    def rng(self, name: str) -> np.random.Generator:
        """A random stream for ``name``, fixed by the world's seed."""
        ...

    def emit(self, event: dict[str, Any]) -> None:
        """Sends ``event`` to the world's subscribers."""
        ...

    def series_load(self, width_mm: float, stiffness_n_per_mm: float) -> GripLoad:
        """A grip load of an object of ``width_mm`` in series with the gel and the pad."""
        ...

    def gel_indent_mm(self, obj: SceneObject) -> float:
        """How deep ``obj`` presses into the gel now."""
        ...


class SceneObject:
    """Base class of everything a task adds to the simulated cell; override what applies
    (every hook has a do-nothing default)."""

    name: str = "object"

    def attach(self, world: World) -> None:
        """Called once when the object is added to ``world``."""

    def step(self, world: World, dt_s: float) -> None:
        """Advances the object's own state by ``dt_s`` (after the devices moved)."""

    def grip_load(self, world: World) -> GripLoad | None:
        """What the fingers meet if the object is between them, else None."""
        return None

    def gel_source(self, world: World) -> GelSource | None:
        """A capture of the object's contact with the gel now, or None if it does not touch."""
        return None


_TYPES: dict[str, ObjectFactory] = {}
_RESOLVERS: list[ObjectResolver] = []
_plugins_loaded = False


def register_object_type(name: str) -> Callable[[ObjectFactory], ObjectFactory]:
    """Decorator registering ``factory(reader) -> SceneObject`` as scene type ``name``."""

    def deco(factory: ObjectFactory) -> ObjectFactory:
        if name in _TYPES and _TYPES[name] is not factory:
            raise ValueError(f"scene object type {name!r} is registered twice")
        _TYPES[name] = factory
        return factory

    return deco


def register_object_resolver(resolver: ObjectResolver) -> ObjectResolver:
    """Decorator registering a resolver of ``sim.object`` names (see the module docstring)."""
    if resolver not in _RESOLVERS:
        _RESOLVERS.append(resolver)
    return resolver


def resolve_object(config: Mapping[str, Any], name: str) -> Mapping[str, Any] | None:
    """The scene item a resolver makes of ``sim.object: name``, or None if none knows it."""
    _load_plugins()
    for resolver in _RESOLVERS:
        item = resolver(config, name)
        if item is not None:
            return item
    return None


def object_types() -> list[str]:
    """Names of every registered scene object type."""
    _load_plugins()
    return sorted(_TYPES)


def _load_plugins() -> None:
    global _plugins_loaded
    if _plugins_loaded:
        return
    _plugins_loaded = True
    package = importlib.import_module("drivers.sim.objects")
    for info in pkgutil.iter_modules(package.__path__):
        importlib.import_module(f"{package.__name__}.{info.name}")


def resolve_scene(sim: SimConfig, config: Mapping[str, Any]) -> SimConfig:
    """``sim`` with ``sim.object`` (``--object NAME``) added to its scene: what a resolver makes
    of NAME from the whole ``config`` (e.g. an ``objects:`` catalogue entry), else the scene type
    NAME with its defaults. Raises ConfigFieldError (``sim.object``) for a name neither knows."""
    name = sim.object_name
    if name is None:
        return sim
    item = resolve_object(config, name)
    if item is None:
        if name not in object_types():
            catalogue = config.get("objects")
            names = sorted(catalogue) if isinstance(catalogue, Mapping) else []
            raise ConfigFieldError("sim.object", f"unknown object {name!r}; catalogue "
                                                 f"(objects:): {', '.join(names) or 'none'}; "
                                                 f"scene types: {', '.join(object_types())}")
        item = {"type": name}
    return dataclasses.replace(sim, scene=(*sim.scene, item), object_name=None)


def build_object(item: Mapping[str, Any], key: str) -> SceneObject:
    """Creates one object from its config mapping (``type`` plus the type's own keys)."""
    _load_plugins()
    r = FieldReader(item, key)
    kind = r.raw("type")
    if kind not in _TYPES:
        raise ConfigFieldError(r.key("type"), f"unknown scene object type {kind!r}; known "
                                               f"types: {', '.join(sorted(_TYPES))}")
    obj = _TYPES[kind](r)
    r.finish()
    return obj


def build_scene(items: Sequence[Mapping[str, Any]], key: str = "sim.scene") -> list[SceneObject]:
    """Creates every object of the config's scene list."""
    return [build_object(item, f"{key}[{i}]") for i, item in enumerate(items)]
