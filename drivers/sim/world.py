"""The simulated cell: one world with explicit state, advanced only by ``step(dt_s)``.

Order of one step from ``t0`` to ``t1 = t0 + dt``:

1. faults due in ``(t0, t1]`` start (and emit ``fault`` events);
2. the arm moves; a collision with the cell latches a protective stop;
3. the WSG samples its newest goal at its command instants and follows it, held back by
   what lies between the fingers (the scene objects' grip loads);
4. the finger actuators move toward their targets;
5. every scene object runs its own physics (:mod:`drivers.sim.scene`);
6. the clock reads ``t1`` and the step hooks run (the tactile sensor captures a frame if a
   sensor period began; capturing records what touches the gel, rendering waits for a read).

Everything random draws from ``rng(name)``: one stream per purpose, seeded from the config's
``seed``, so a run is reproducible and adding a new user of randomness does not shift others.
"""

from __future__ import annotations

import logging
import math
import zlib
from collections.abc import Callable
from typing import Any

import numpy as np

from drivers.base import EventListener, SafetyState
from drivers.sim.arm import ArmModel
from drivers.sim.cell import Cell
from drivers.sim.config import SimConfig, sim_config
from drivers.sim.faults import ActiveFault, FaultInjector
from drivers.sim.fingers import FingerModel
from drivers.sim.gripper import GripLoad, WsgModel
from drivers.sim.scene import GelSource, SceneObject, build_scene

log = logging.getLogger(__name__)


class SimWorld:
    """State of the simulated cell and the rules that advance it."""

    def __init__(self, config: SimConfig) -> None:
        self.config = config
        self.seed = config.seed
        self.time_s = 0.0
        self.steps = 0
        self.arm = ArmModel(config.arm)
        self.gripper = WsgModel(config.gripper)
        self.fingers = FingerModel(config.fingers)
        self.cell = Cell(config.cell)
        self.faults = FaultInjector(config.faults, self.rng("faults"))
        self.gripper_link_lost = False
        self.gripper_silent_since_s: float | None = None
        self.grip_object: SceneObject | None = None
        self.objects: list[SceneObject] = []
        self._listeners: list[EventListener] = []
        self._hooks: list[Callable[[float], None]] = []
        render = config.tactile.render
        self.sensor_shape: tuple[int, int] = (render.height_px, render.width_px)
        self.mm_per_px: float = render.mm_per_px
        self._zero_map = np.zeros(self.sensor_shape, np.float32)
        self._zero_map.setflags(write=False)
        self._register_fault_effects()
        for obj in build_scene(config.scene):
            self.add_object(obj)
        # --- card task hook (drivers/sim/card): the card is a fixture of the cell, not one of
        # `objects`; it joins their grip loads, gel sources and steps through _all_objects().
        self.card: SceneObject | None = None
        self._card_fixtures: list[SceneObject] = []
        if config.card.present:
            from drivers.sim.card.model import Card
            from drivers.sim.card.reader import ReaderTarget

            self.card = Card(config.card)
            self.card.attach(self)
            # The reader's body as the gel feels it (the calibration target), a fixture too.
            self._card_fixtures = [self.card, ReaderTarget(self.card)]

    @classmethod
    def from_config(cls, settings: Any) -> SimWorld:
        """Builds the world from checked settings (``seed``, ``poses``, ``faults``, ``sim``,
        ``objects``, ``media``: ``bt_gripper.settings.RobotSettings`` or the whole
        configuration's)."""
        return cls(sim_config(settings))

    # ------------------------------------------------------------------ services for objects

    def rng(self, name: str) -> np.random.Generator:
        """A random stream for ``name``, fixed by the world's seed."""
        return np.random.default_rng([self.seed, zlib.crc32(name.encode())])

    def add_object(self, obj: SceneObject) -> None:
        """Adds a scene object (see :mod:`drivers.sim.scene`)."""
        self.objects.append(obj)
        obj.attach(self)

    def _all_objects(self) -> list[SceneObject]:
        """The scene objects and the card fixtures (card task hook)."""
        return self.objects if self.card is None else [*self.objects, *self._card_fixtures]

    def remove_object(self, obj: SceneObject) -> None:
        """Removes a scene object."""
        self.objects.remove(obj)
        if self.grip_object is obj:
            self.grip_object = None

    def series_load(self, width_mm: float, stiffness_n_per_mm: float) -> GripLoad:
        """A grip load for an object of ``width_mm`` whose own stiffness is in series with the
        gel's and the pad's."""
        c = self.config.contact
        compliance = (1.0 / c.gel_stiffness_n_per_mm + 1.0 / c.pad_stiffness_n_per_mm
                      + 1.0 / stiffness_n_per_mm)
        return GripLoad(float(width_mm), 1.0 / compliance)

    def gel_indent_mm(self, obj: SceneObject) -> float:
        """How deep ``obj`` presses into the gel now (0 unless it is the squeezed object)."""
        if obj is not self.grip_object:
            return 0.0
        c = self.config.contact
        return min(self.gripper.force_n / c.gel_stiffness_n_per_mm, c.gel_max_indent_mm)

    def gel_sources(self) -> tuple[GelSource, ...]:
        """Captures of everything touching the gel now (cheap: nothing is rendered)."""
        out = []
        for obj in self._all_objects():
            source = obj.gel_source(self)
            if source is not None:
                out.append(source)
        return tuple(out)

    def gel_height_mm(self, sources: tuple[GelSource, ...] | None = None) -> np.ndarray:
        """The gel's indentation map (mm) from ``sources`` (default: captured now)."""
        if sources is None:
            sources = self.gel_sources()
        if not sources:
            return self._zero_map
        height = sources[0]()
        for source in sources[1:]:
            height = np.maximum(height, source())
        return height

    # ------------------------------------------------------------------ events and hooks

    def subscribe(self, fn: EventListener) -> None:
        """Receives the world's events (faults, collisions)."""
        self._listeners.append(fn)

    def emit(self, event: dict[str, Any]) -> None:
        """Sends ``event`` to the subscribers."""
        log.info("sim event: %s", event)
        for fn in list(self._listeners):
            fn(event)

    def on_step(self, hook: Callable[[float], None]) -> None:
        """Calls ``hook(time_s)`` at the end of every step."""
        self._hooks.append(hook)

    # ------------------------------------------------------------------ stepping

    def step(self, dt_s: float) -> None:
        """Advances the world by ``dt_s`` seconds (>= 0)."""
        if not (dt_s >= 0.0 and math.isfinite(dt_s)):
            raise ValueError(f"dt_s must be a finite number >= 0, got {dt_s!r}")
        t0, t1 = self.time_s, self.time_s + dt_s
        if self.faults.specs:
            self.faults.step(t0, t1, self.emit)
        arm = self.arm
        if arm.moving:
            prev = arm.pose[0], arm.pose[1], arm.pose[2]
            arm.step(dt_s)
            hit = self.cell.collision(prev, (arm.pose[0], arm.pose[1], arm.pose[2]))
            if hit is not None and arm.safety is SafetyState.NORMAL:
                arm.halt(SafetyState.PROTECTIVE_STOP, f"collision: {hit}")
                self.emit({"kind": "fault", "device": "arm", "fault": "protective_stop",
                           "detail": f"t={t1:.3f} s: collision: {hit}"})
        self.gripper.step(t0, dt_s, self._grip_load())
        self.fingers.step(dt_s)
        for obj in self._all_objects():
            obj.step(self, dt_s)
        self.time_s = t1
        self.steps += 1
        for hook in self._hooks:
            hook(t1)

    def _grip_load(self) -> GripLoad | None:
        best: GripLoad | None = None
        self.grip_object = None
        for obj in self._all_objects():
            load = obj.grip_load(self)
            if load is not None and (best is None or load.width_mm > best.width_mm):
                best, self.grip_object = load, obj
        return best

    # ------------------------------------------------------------------ fault effects

    def _register_fault_effects(self) -> None:
        f = self.faults
        f.on_start("gripper_link_drop", self._drop_gripper_link)
        f.on_start("gripper_silent", self._silence_gripper)
        f.on_start("finger_serial_timeout", self._finger_timeout)
        f.on_start("arm_protective_stop", self._protective_stop)
        f.on_start("camera_stall", lambda _: "no new frames from the camera")
        f.on_start("black_frames", lambda _: "the camera delivers black frames")
        f.on_start("duplicated_frames", lambda _: "the camera repeats its last frame")

    def _drop_gripper_link(self, fault: ActiveFault) -> str:
        self.gripper.halt()
        self.gripper_link_lost = True
        return f"gripper link dropped; fast stop at {self.gripper.width_mm:.2f} mm"

    def _silence_gripper(self, fault: ActiveFault) -> str:
        self.gripper_silent_since_s = fault.start_s
        return f"gripper stopped answering at {self.gripper.width_mm:.2f} mm"

    def _finger_timeout(self, fault: ActiveFault) -> str:
        self.fingers.halt()
        return "servo controller stopped answering (serial timeout); actuators stopped"

    def _protective_stop(self, fault: ActiveFault) -> str:
        self.arm.halt(SafetyState.PROTECTIVE_STOP, "injected protective stop")
        return "arm protective stop"
