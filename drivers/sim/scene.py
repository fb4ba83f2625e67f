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

New object types register with :mod:`drivers.sim.scene_types` (a factory under a name, with
the typed section of their keys); the config's ``sim.scene`` list creates them, e.g. ``{type:
sphere, radius_mm: 8}``, checked with the rest of the configuration when it loads.
``sim.object: NAME`` adds one more: an object of type NAME with its defaults, or what a
registered *resolver* makes of NAME from the settings (e.g. an entry of the object catalogue);
``none`` adds nothing. Modules in the package :mod:`drivers.sim.objects` are imported
automatically, so a task issue adds a file there and edits nothing else.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from drivers.sim.scene_types import SceneItem, factory_of

if TYPE_CHECKING:
    from drivers.sim.arm import ArmModel
    from drivers.sim.cell import Cell
    from drivers.sim.config import SimConfig
    from drivers.sim.fingers import FingerModel
    from drivers.sim.gripper import GripLoad, WsgModel

GelSource = Callable[[], np.ndarray]
"""Returns an indentation map captured earlier (see :meth:`SceneObject.gel_source`)."""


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


def build_object(item: SceneItem) -> SceneObject:
    """Creates one object from its checked item."""
    obj: SceneObject = factory_of(item)(item)
    return obj


def build_scene(items: Sequence[SceneItem]) -> list[SceneObject]:
    """Creates every object of the scene list."""
    return [build_object(item) for item in items]
