"""Fault injection for the simulated cell.

A fault is given in the config's ``faults:`` list, or on the command line:

- ``{kind: camera_stall, at_s: 3.0}``: starts at tree time 3.0 s (``--fault camera_stall@3``);
- ``{kind: camera_stall, probability: 0.05}``: starts at random, 0.05 times per second on
  average, seeded by the config's ``seed`` (``--fault camera_stall~0.05``);
- optional ``duration_s``: the fault ends after that long (``--fault camera_stall@3+0.5``);
  without it, it lasts to the end of the run.

Faults surface through the same interfaces and exceptions as faults of the real devices, from
the first world step that reaches ``at_s``, and each start emits a ``fault`` event.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from pydantic import model_validator

from bt_gripper.sections import ConfigFieldError, Field, Number, Section

# Tree time is a sum of float ticks (60 x 1/60 s is 0.9999999999999999 s): a fault due at
# 1.0 s must still start on that tick.
_TIME_EPS_S = 1e-9

FAULT_KINDS: dict[str, tuple[str, str]] = {
    "gripper_link_drop": ("gripper", "the gripper's link drops: it fast-stops and every call "
                                     "raises DeviceDisconnectedError until reconnected"),
    "gripper_silent": ("gripper", "the gripper stops answering: its newest reading stops "
                                  "advancing and goals are lost; the reading turns stale"),
    "finger_serial_timeout": ("fingers", "the finger controller stops answering: the actuators "
                                         "stop and every call raises DeviceTimeoutError"),
    "camera_stall": ("tactile", "no new frames: latest() returns the last one, then raises "
                                "StaleSensorError once it is older than stale_after_s"),
    "black_frames": ("tactile", "new frames are black"),
    "duplicated_frames": ("tactile", "new frames repeat the image of the last good frame"),
    "arm_protective_stop": ("arm", "the arm halts in a protective stop; moves raise "
                                   "ProtectiveStopError until unlocked"),
}
"""Fault kind -> (device, what happens)."""


FaultKind = Literal["gripper_link_drop", "gripper_silent", "finger_serial_timeout", "camera_stall",
                   "black_frames", "duplicated_frames", "arm_protective_stop"]


class FaultSpec(Section):
    """One configured fault: at a time (``at_s``) or at random (``probability``, per second)."""

    kind: FaultKind = Field(description="what fails (see drivers/sim/faults.py)")
    at_s: Number | None = Field(None, ge=0, description="tree time the fault starts, s")
    rate_per_s: Number | None = Field(None, ge=0, alias="probability", description="it starts at "
                                      "random, this many times per second on average (seeded)")
    duration_s: Number | None = Field(None, gt=0, description="it ends after this long (default: "
                                      "it lasts the run), s")

    @model_validator(mode="after")
    def _one_start(self) -> FaultSpec:
        if (self.at_s is None) == (self.rate_per_s is None):
            raise ConfigFieldError("", "give exactly one of at_s (seconds) or probability (per second)")
        return self

    @property
    def device(self) -> str:
        """The device the fault hits."""
        return FAULT_KINDS[self.kind][0]

    def as_dict(self) -> dict[str, Any]:
        """The config form of this fault."""
        return self.model_dump(by_alias=True, exclude_none=True)


def _known() -> str:
    return ", ".join(FAULT_KINDS)


_ARG = re.compile(r"^\s*(?P<kind>[A-Za-z_]+)\s*(?P<op>[@~])\s*(?P<value>[^+\s]+)"
                  r"(?:\s*\+\s*(?P<duration>\S+))?\s*$")


def parse_fault_arg(text: str) -> dict[str, Any]:
    """Parses ``KIND@SECONDS``, ``KIND~PROBABILITY`` (per second) or either with ``+DURATION_S``.

    Returns the config form, e.g. ``{"kind": "camera_stall", "at_s": 3.0}``. Raises ValueError
    for anything else, with a message (without the argument's name, which the caller adds)
    naming the known kinds.
    """
    m = _ARG.match(text)
    if m is None:
        raise ValueError(f"expected KIND@SECONDS or KIND~PROBABILITY (optionally +DURATION_S), "
                         f"got {text!r}; known kinds: {_known()}")
    kind = m["kind"]
    if kind not in FAULT_KINDS:
        raise ValueError(f"unknown fault kind {kind!r}; known kinds: {_known()}")
    what = "at_s" if m["op"] == "@" else "probability"
    out: dict[str, Any] = {"kind": kind, what: _arg_number(m["value"], what)}
    if m["duration"] is not None:
        out["duration_s"] = _arg_number(m["duration"], "duration_s")
        if out["duration_s"] <= 0:
            raise ValueError(f"duration_s must be > 0, got {m['duration']!r}")
    return out


def _arg_number(value: str, what: str) -> float:
    try:
        number = float(value)
    except ValueError:
        raise ValueError(f"{what} must be a number, got {value!r}") from None
    if not math.isfinite(number) or number < 0:
        raise ValueError(f"{what} must be a finite number >= 0, got {value!r}")
    return number


@dataclass
class ActiveFault:
    """A fault that has started; ``end_s`` is None if it lasts to the end of the run."""

    spec: FaultSpec
    start_s: float
    end_s: float | None

    def covers(self, t_s: float) -> bool:
        """True while the fault is in effect at tree time ``t_s``."""
        return (self.start_s <= t_s + _TIME_EPS_S
                and (self.end_s is None or t_s < self.end_s - _TIME_EPS_S))


FaultHandler = Callable[[ActiveFault], str]
"""Applies a fault's start to the world and returns the event's detail text."""


class FaultInjector:
    """Starts configured faults as the world's time passes; answers which are in effect."""

    def __init__(self, specs: Sequence[FaultSpec], rng: np.random.Generator) -> None:
        self.specs = list(specs)
        self._rng = rng
        self._fired_at: set[int] = set()
        self._active: list[ActiveFault] = []
        self._handlers: dict[str, FaultHandler] = {}

    def on_start(self, kind: str, handler: FaultHandler) -> None:
        """Registers what the world does when a fault of ``kind`` starts."""
        if kind not in FAULT_KINDS:
            raise ValueError(f"unknown fault kind {kind!r}; known kinds: {_known()}")
        self._handlers[kind] = handler

    def add(self, spec: FaultSpec | Mapping[str, Any]) -> FaultSpec:
        """Adds a fault at run time (a FaultSpec or its config form)."""
        if not isinstance(spec, FaultSpec):
            spec = FaultSpec.parse(spec, "fault")
        self.specs.append(spec)
        return spec

    def step(self, t0_s: float, t1_s: float,
             emit: Callable[[dict[str, Any]], None]) -> list[ActiveFault]:
        """Starts the faults due in ``(t0_s, t1_s]`` (timed) or drawn in it (random)."""
        started: list[ActiveFault] = []
        dt = t1_s - t0_s
        for i, spec in enumerate(self.specs):
            if spec.at_s is not None:
                if i in self._fired_at or spec.at_s > t1_s + _TIME_EPS_S:
                    continue
                self._fired_at.add(i)
                start = spec.at_s
            else:
                assert spec.rate_per_s is not None
                if dt <= 0 or spec.rate_per_s <= 0 or self._in_effect(spec, t1_s):
                    continue
                # One draw per spec and step keeps the stream reproducible for a tick rate.
                if self._rng.random() >= -math.expm1(-spec.rate_per_s * dt):
                    continue
                start = t1_s
            end = None if spec.duration_s is None else start + spec.duration_s
            fault = ActiveFault(spec, start, end)
            self._active.append(fault)
            started.append(fault)
            handler = self._handlers.get(spec.kind)
            detail = handler(fault) if handler is not None else FAULT_KINDS[spec.kind][1]
            emit({"kind": "fault", "device": spec.device, "fault": spec.kind,
                  "detail": f"injected at t={start:.3f} s: {detail}"})
        return started

    def _in_effect(self, spec: FaultSpec, t_s: float) -> bool:
        return any(f.spec is spec and f.covers(t_s) for f in self._active)

    def active(self, kind: str, t_s: float) -> ActiveFault | None:
        """The fault of ``kind`` in effect at ``t_s``, or None."""
        for fault in self._active:
            if fault.spec.kind == kind and fault.covers(t_s):
                return fault
        return None

    def history(self) -> list[ActiveFault]:
        """Every fault started so far, in order."""
        return list(self._active)
