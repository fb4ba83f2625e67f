"""Synthetic GelSight Mini device: frames at the sensor rate, rendered only when read.

The camera clock starts at ``connect()``: frame instants are ``start + k / fps``. At each
instant (checked at the end of every world step) the device *captures* what touches the gel
(:meth:`SimWorld.gel_sources`, no image work); ``latest()`` renders the newest capture once
and returns the same :class:`TactileFrame` until the next instant. Like the real camera:

- the first ``dark_frames`` frames after start are black;
- faults: ``camera_stall`` (no new frames; ``latest()`` raises StaleSensorError once the
  newest frame is older than ``stale_after_s``), ``black_frames``, ``duplicated_frames``
  (new frame numbers and timestamps, the image of the last good frame).

Frame ``n``'s noise depends only on the seed and ``n``, so the same seed gives the same bytes
however often (or rarely) frames are read.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from drivers.base import DeviceDisconnectedError, StaleSensorError, TactileFrame, TactileSensor
from drivers.sim.config import TactileSimConfig
from drivers.sim.gelsight import GelSightRenderer
from drivers.sim.scene import GelSource

if TYPE_CHECKING:
    from drivers.sim.world import SimWorld


@dataclass(frozen=True, eq=False)
class _Capture:
    """What frame content to render: black, or the gel state with its noise key."""

    black: bool
    noise_key: int = 0
    sources: tuple[GelSource, ...] = ()


@dataclass(frozen=True)
class _Pending:
    number: int
    timestamp_s: float
    capture: _Capture


class SimGelSight(TactileSensor):
    """The tactile sensor device of the simulated cell."""

    name = "tactile"

    def __init__(self, world: SimWorld, config: TactileSimConfig, *, seed: int) -> None:
        self._world = world
        self._config = config
        self._renderer = GelSightRenderer(config.render, seed=seed)
        h, w = self._renderer.shape
        self._black = np.zeros((h, w, 3), np.uint8)
        self._black.setflags(write=False)
        self._connected = False
        self._start_s = 0.0
        self._period_index = -1
        self._delivered = -1
        self._pending: _Pending | None = None
        self._frame: TactileFrame | None = None
        self._last_good: _Capture | None = None
        self._cache: tuple[_Capture, np.ndarray] | None = None
        self.renders = 0
        world.on_step(self._on_step)

    # ------------------------------------------------------------------ TactileSensor

    @property
    def resolution(self) -> tuple[int, int]:
        """(width_px, height_px)."""
        return self._config.render.width_px, self._config.render.height_px

    @property
    def mm_per_px(self) -> float:
        """Gel mm per image pixel."""
        return self._config.render.mm_per_px

    @property
    def fps(self) -> float:
        """Nominal frame rate."""
        return self._config.fps

    @property
    def renderer(self) -> GelSightRenderer:
        """The image model (for tests and tools)."""
        return self._renderer

    def connect(self) -> None:
        """Starts the stream: frame 0 is captured now (and is dark, like the real camera)."""
        self._connected = True
        self._start_s = self._world.time_s
        self._period_index = -1
        self._delivered = -1
        self._pending = None
        self._frame = None
        self._last_good = None
        self._on_step(self._world.time_s)

    def close(self) -> None:
        """Stops the stream."""
        self._connected = False

    def latest(self) -> TactileFrame:
        """The newest frame; raises StaleSensorError if it is older than ``stale_after_s``."""
        if not self._connected:
            raise DeviceDisconnectedError(self.name, "not connected")
        if self._frame is None:
            if self._pending is None:  # pragma: no cover - connect() always captures frame 0
                raise StaleSensorError(self.name, "no frame yet")
            p = self._pending
            self._frame = TactileFrame(self._image(p.capture), p.timestamp_s, p.number)
        age = self._world.time_s - self._frame.timestamp_s
        if age > self._config.stale_after_s:
            raise StaleSensorError(self.name, f"newest frame #{self._frame.frame_number} is "
                                              f"{age:.3f} s old (limit "
                                              f"{self._config.stale_after_s:g} s)")
        return self._frame

    # ------------------------------------------------------------------ capture and render

    def _on_step(self, t_s: float) -> None:
        if not self._connected:
            return
        index = math.floor((t_s - self._start_s) * self._config.fps + 1e-9)
        if index <= self._period_index:
            return
        # Frames of periods that passed within one long step count as delivered (never read).
        elapsed = index - self._period_index
        self._period_index = index
        faults = self._world.faults
        if faults.specs and faults.active("camera_stall", t_s) is not None:
            return
        number = self._delivered = self._delivered + elapsed
        timestamp = self._start_s + index / self._config.fps
        if number < self._config.dark_frames or (
                faults.specs and faults.active("black_frames", t_s) is not None):
            capture = _Capture(black=True)
        elif (faults.specs and self._last_good is not None
              and faults.active("duplicated_frames", t_s) is not None):
            capture = self._last_good
        else:
            capture = _Capture(False, number, self._world.gel_sources())
            self._last_good = capture
        self._pending = _Pending(number, timestamp, capture)
        self._frame = None

    def _image(self, capture: _Capture) -> np.ndarray:
        if capture.black:
            return self._black
        if self._cache is not None and self._cache[0] is capture:
            return self._cache[1]
        height = self._world.gel_height_mm(capture.sources)
        image = self._renderer.render(height, frame_number=capture.noise_key)
        image.setflags(write=False)
        self.renders += 1
        self._cache = (capture, image)
        return image
