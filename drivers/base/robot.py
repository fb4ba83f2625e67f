"""The device bundle a skill sees, and what a backend's factory returns before wrapping."""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from .interfaces import Arm, Device, FingerActuators, ParallelGripper, TactileSensor
from .values import FingerState, GripperState, TactileFrame

log = logging.getLogger(__name__)

EventListener = Callable[[dict[str, Any]], None]
"""Receives device events: ``command``, ``refused`` and ``fault`` dicts (see :class:`Robot`)."""

ReadingListener = Callable[[str, Any], None]
"""Receives ``(device name, reading)`` for each reading the safety layer passes (see
:meth:`Robot.note_reading`)."""


@dataclass(frozen=True)
class Observation:
    """The newest reading of each device that the run itself took (see :meth:`Robot.observe`).

    None where no reading has been taken yet, or where the last attempt raised (a fault, a stale
    reading, the latched stop).
    """

    gripper: GripperState | None = None
    fingers: FingerState | None = None
    frame: TactileFrame | None = None


@dataclass
class Devices:
    """What a backend's ``build_devices(config, *, now)`` returns: raw (unchecked) devices.

    ``step`` advances the simulated world (None on hardware). ``subscribe`` lets the
    :class:`Robot` receive the backend's own events (faults); None if it has none.
    ``sim_world`` is the simulated world for tests and dry-run tools (None on hardware);
    skills never touch it. ``clock`` is the time the devices stamp their readings on, against
    which the safety layer judges a reading's age: the simulated world's own time, so that a
    tick that comes late never reads as a silent device (None: the run's clock, on which the
    real drivers' reader threads stamp each reading as it arrives).
    """

    arm: Arm
    gripper: ParallelGripper
    fingers: FingerActuators
    tactile: TactileSensor
    step: Callable[[float], None] | None = None
    subscribe: Callable[[EventListener], None] | None = None
    sim_world: Any | None = None
    clock: Callable[[], float] | None = None


class Robot:
    """The bundle a skill sees: ``arm``, ``gripper``, ``fingers``, ``tactile``.

    Built by :func:`drivers.make_robot`, which wraps each device in the safety layer. Events
    go to the listeners added with :meth:`add_listener`:

    - ``{"kind": "command", "device", "op", "args": {...}}``: a command passed the limits;
    - ``{"kind": "refused", "device", "op", "limit", "value", "allowed"}``: it did not;
    - ``{"kind": "fault", "device", "fault", "detail"}``: a device fault (real or injected);
      the safety layer's latch adds ``"latched": true`` to the one that stopped the run.

    After a latched safety event every device call raises it; :meth:`safe_stop` alone still
    commands the devices (its commands carry ``"safe_stop": true``).

    Observers (the monitor, the records) see the run through :meth:`add_listener` (what the devices
    were commanded, and their faults) and :meth:`observe` (what they last read), never by calling
    a device: a real driver hands a pending fault to its caller once, and the simulated camera
    renders a frame when asked.
    """

    def __init__(self, arm: Arm, gripper: ParallelGripper, fingers: FingerActuators,
                 tactile: TactileSensor, *, step: Callable[[float], None] | None = None,
                 sim_world: Any | None = None, latch: Any | None = None) -> None:
        self.arm = arm
        self.gripper = gripper
        self.fingers = fingers
        self.tactile = tactile
        self.sim_world = sim_world
        self._step = step
        self.latch = latch  # drivers.safety.SafetyLatch: the run's first safety event
        self._listeners: list[EventListener] = []
        self._connected: list[Device] = []
        self._readings: dict[str, Any] = {}

    @property
    def devices(self) -> tuple[Device, ...]:
        """The four devices in connect order."""
        return (self.arm, self.gripper, self.fingers, self.tactile)

    def add_listener(self, fn: EventListener) -> None:
        """Adds a receiver of device events (called synchronously, in order of adding)."""
        self._listeners.append(fn)

    def remove_listener(self, fn: EventListener) -> None:
        """Removes a listener added before; unknown listeners are ignored."""
        if fn in self._listeners:
            self._listeners.remove(fn)

    def emit(self, event: dict[str, Any]) -> None:
        """Delivers ``event`` to every listener; a failing listener is logged, not raised."""
        for fn in list(self._listeners):
            try:
                fn(event)
            except Exception:
                log.exception("device event listener %r failed on %r", fn, event.get("kind"))

    def note_reading(self, device: str, reading: Any | None) -> None:
        """Notes ``reading``, just passed to its caller by ``device`` (None: the read raised). The
        safety layer calls it for every gripper and finger state and every tactile frame, its
        own once-per-tick :meth:`watch` reads included."""
        self._readings[device] = reading

    def observe(self) -> Observation:
        """The newest readings the run took, without any device I/O (empty without the safety
        layer, which :func:`drivers.make_robot` always adds)."""
        r = self._readings
        return Observation(r.get("gripper"), r.get("fingers"), r.get("tactile"))

    def connect(self) -> None:
        """Connects every device; if one fails, closes those already open and re-raises."""
        for device in self.devices:
            if device in self._connected:
                continue
            try:
                device.connect()
            except Exception:
                self.close()
                raise
            self._connected.append(device)

    def close(self) -> None:
        """Closes every device (last connected first); raises the first error after trying all."""
        first: BaseException | None = None
        for device in reversed(self.devices):
            try:
                device.close()
            except Exception as exc:
                log.warning("closing %s failed: %s", device.name, exc)
                first = first or exc
        self._connected.clear()
        if first is not None:
            raise first

    def safe_stop(self) -> None:
        """Stops every motion (arm, gripper, fingers hold where they are); never raises.

        Runs past a latched safety event (the one thing allowed after it).
        """
        if self.latch is not None:
            with self.latch.safe_stopping():
                self._safe_stop()
        else:
            self._safe_stop()

    def _safe_stop(self) -> None:
        for device, stop in ((self.arm, self.arm.stop), (self.gripper, self.gripper.stop)):
            try:
                stop()
            except Exception as exc:
                log.warning("safe_stop: %s.stop() failed: %s", device.name, exc)
        try:
            state = self.fingers.state()
            self.fingers.set_targets(left_mm=state.left_mm, right_mm=state.right_mm,
                                     left_deg=state.left_deg, right_deg=state.right_deg)
        except Exception as exc:
            log.warning("safe_stop: holding the fingers failed: %s", exc)

    def step(self, dt_s: float) -> None:
        """Advances the simulated world by ``dt_s`` seconds (a no-op on the real backend), then
        watches every device once (:meth:`watch`)."""
        if self._step is not None:
            self._step(dt_s)
        self.watch()

    def watch(self) -> None:
        """Calls each device's ``watch()`` (the safety layer's devices have one): the arm's
        safety state, a gripper and a finger reading, the newest tactile frame. A fault raises
        (and latches) here, before the tree ticks, so no node drives a device after it."""
        for device in self.devices:
            watch = getattr(device, "watch", None)
            if watch is not None:
                watch()
