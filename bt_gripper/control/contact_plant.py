"""A reference plant for closing the tactile MPC loop in tests and benchmarks (no I/O).

It models what the controller sees on the real cell, at the real rates:

- a WSG-like gripper in script mode: the newest goal ``(width_mm, speed_mm_s)`` is applied only
  every ``1 / goal_rate_hz`` s, and the width then follows it as a first-order lag (time
  constant ``lag_s``; 0 = no lag) whose rate is limited to the goal's speed;
- an object that the fingers touch at ``contact_width_mm``; the contact area grows linearly
  with the squeeze, ``c = stiffness * (contact_width - width)`` (clipped to the frame), the
  linear law the MPC's model assumes, with a stiffness that may differ from the model's;
- a tactile sensor that samples the area (plus Gaussian noise) at ``frame_rate_hz`` and
  delivers each frame ``frame_latency_s`` later.

Time advances only through :meth:`ContactPlant.step` (a virtual clock).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

_SUBSTEP_S = 1e-3
_FRAME_AREA_PX = 320 * 240


@dataclass(frozen=True)
class PlantParams:
    """Parameters of :class:`ContactPlant`."""

    stiffness_px_per_mm: float = 50000.0
    contact_width_mm: float = 30.0
    goal_rate_hz: float = 25.0
    lag_s: float = 0.04
    max_speed_mm_s: float = 400.0
    frame_rate_hz: float = 25.0
    frame_latency_s: float = 0.0
    noise_px: float = 50.0


@dataclass(frozen=True)
class PlantFrame:
    """One tactile sample as delivered to the controller."""

    frame_number: int
    timestamp_s: float
    contact_area_px: float


class ContactPlant:
    """Gripper + object + tactile sensor, advanced explicitly with :meth:`step`."""

    def __init__(self, params: PlantParams, *, width_mm: float, seed: int = 0) -> None:
        self.params = params
        self.time_s = 0.0
        self.width_mm = width_mm
        self._rng = np.random.default_rng(seed)
        self._goal = (width_mm, 0.0)
        self._latched = (width_mm, 0.0)
        self._next_latch_s = 0.0
        self._next_frame_s = 0.0
        self._frame_number = -1
        self._pending: list[PlantFrame] = []
        self._delivered: PlantFrame | None = None
        self._sample_frames()

    @property
    def true_area_px(self) -> float:
        """The contact area now, without sensor noise."""
        squeeze_mm = self.params.contact_width_mm - self.width_mm
        return min(max(0.0, self.params.stiffness_px_per_mm * squeeze_mm), _FRAME_AREA_PX)

    def set_goal(self, width_mm: float, speed_mm_s: float) -> None:
        """Store the newest goal; the gripper picks it up at its next latch instant."""
        self._goal = (width_mm, speed_mm_s)

    def latest_frame(self) -> PlantFrame | None:
        """The newest delivered tactile frame (None before the first one)."""
        return self._delivered

    def step(self, dt_s: float) -> None:
        """Advance the plant by ``dt_s`` of virtual time."""
        end_s = self.time_s + dt_s
        while self.time_s < end_s - 1e-12:
            if self.time_s >= self._next_latch_s - 1e-12:
                self._latched = self._goal
                self._next_latch_s += 1.0 / self.params.goal_rate_hz
            h = min(_SUBSTEP_S, end_s - self.time_s, max(self._next_latch_s - self.time_s, 1e-9))
            target, speed = self._latched
            speed = min(abs(speed), self.params.max_speed_mm_s)
            error = target - self.width_mm
            lag = self.params.lag_s
            rate = abs(error) / lag if lag > 0 else math.inf
            self.width_mm += math.copysign(min(abs(error), min(rate, speed) * h), error)
            self.time_s += h
            self._sample_frames()

    def _sample_frames(self) -> None:
        params = self.params
        while self.time_s >= self._next_frame_s - 1e-12:
            self._frame_number += 1
            noise = self._rng.normal(0.0, params.noise_px) if params.noise_px > 0 else 0.0
            area = max(0.0, self.true_area_px + noise)
            self._pending.append(PlantFrame(self._frame_number, self._next_frame_s, area))
            self._next_frame_s += 1.0 / params.frame_rate_hz
        while self._pending and (
            self._pending[0].timestamp_s + params.frame_latency_s <= self.time_s + 1e-12
        ):
            self._delivered = self._pending.pop(0)
