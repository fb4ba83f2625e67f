"""The GelSight Mini behind the TactileSensor interface: a capture thread keeps the latest frame.

The thread reads the source (``VideoCapture.read`` blocks for a frame period on a live camera),
drops the first ``discard_frames`` (the Mini starts with dark frames), crops the borders,
resizes to 320 x 240 and stamps each frame with the tree time of its arrival. ``latest()`` never
waits: it returns the newest frame, or raises StaleSensorError once that frame is older than
``stale_after_s`` (a stalled camera, or a recording that ended), DeviceDisconnectedError once
reads keep failing. Recordings are replayed at ``fps`` unless ``pace`` is off.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any

import cv2
import numpy as np

from drivers.base import (
    DeviceDisconnectedError,
    DeviceTimeoutError,
    FaultReporter,
    StaleSensorError,
    TactileFrame,
    TactileSensor,
)
from drivers.gelsight_camera.config import GelSightConfig
from drivers.gelsight_camera.processing import crop_and_resize
from drivers.gelsight_camera.source import (
    ResolvedSource,
    SourceNotFoundError,
    open_capture,
    resolve_source,
)

log = logging.getLogger(__name__)


class GelSightMini(FaultReporter, TactileSensor):
    """GelSight Mini (or a recording of one) read through OpenCV."""

    name = "tactile"

    def __init__(self, config: GelSightConfig, *, now: Callable[[], float],
                 name: str = "tactile") -> None:
        self.config = config
        self.name = name
        self._now = now
        self._cond = threading.Condition()
        self._closing = threading.Event()
        self._thread: threading.Thread | None = None
        self._capture: Any = None
        self._resolved: ResolvedSource | None = None
        self._frame: TactileFrame | None = None
        self._count = 0
        self._lost: str | None = None
        self._ended = False
        self.raw_shape: tuple[int, ...] | None = None


    # ------------------------------------------------------------------ interface

    @property
    def resolution(self) -> tuple[int, int]:
        """``(width_px, height_px)`` of delivered frames."""
        return (self.config.width_px, self.config.height_px)

    @property
    def mm_per_px(self) -> float:
        """Gel size of one delivered pixel."""
        return self.config.mm_per_px

    @property
    def fps(self) -> float:
        """Nominal frame rate."""
        return self.config.fps

    def connect(self) -> None:
        """Opens the source and waits (at most ``open_timeout_s``) for the first kept frame."""
        self.close()
        self._closing.clear()
        self._lost, self._ended, self._frame, self._count = None, False, None, 0
        try:
            self._resolved = resolve_source(self.config.source)
        except SourceNotFoundError as exc:
            raise DeviceDisconnectedError(self.name, str(exc)) from exc
        self._thread = threading.Thread(target=self._capture_loop, name="gelsight-capture",
                                        daemon=True)
        self._thread.start()
        with self._cond:
            self._cond.wait_for(lambda: self._frame is not None or self._lost is not None
                                or self._ended, timeout=self.config.open_timeout_s)
            lost, frame = self._lost, self._frame
        if frame is None:
            self.close()
            if lost is not None:
                raise DeviceDisconnectedError(self.name, lost)
            raise DeviceTimeoutError(self.name, f"no frame from {self._resolved.target!r} "
                                                f"within {self.config.open_timeout_s} s")

    def close(self) -> None:
        """Stops the capture thread and releases the source."""
        self._closing.set()
        thread, self._thread = self._thread, None
        if thread is not None:
            # A live read returns within a frame period; do not wait forever on a hung one.
            thread.join(timeout=max(1.0, 3.0 / self.config.fps))
            if thread.is_alive():
                log.warning("%s: capture thread did not stop; leaving it", self.name)
                return
        capture, self._capture = self._capture, None
        if capture is not None:
            capture.release()

    def latest(self) -> TactileFrame:
        """The newest frame; StaleSensorError if it is too old, DeviceDisconnectedError if the
        camera is gone."""
        with self._cond:
            frame, lost = self._frame, self._lost
        if lost is not None:
            raise DeviceDisconnectedError(self.name, lost)
        if frame is None:
            raise StaleSensorError(self.name, "no frame yet (call connect())")
        age_s = self._now() - frame.timestamp_s
        if age_s > self.config.stale_after_s:
            why = "the recording ended" if self._ended else "the camera stalled"
            raise StaleSensorError(self.name, f"newest frame #{frame.frame_number} is "
                                              f"{age_s:.3f} s old ({why}; limit "
                                              f"{self.config.stale_after_s} s)")
        return frame

    def describe(self) -> dict[str, Any]:
        """What check-hardware prints: source, raw and delivered size, frame count."""
        resolved = self._resolved
        return {
            "source": None if resolved is None else resolved.target,
            "kind": None if resolved is None else resolved.kind,
            "raw_shape": self.raw_shape,
            "resolution": self.resolution,
            "crop_fraction": self.config.crop_fraction,
            "frames": self._count,
        }

    # ------------------------------------------------------------------ capture thread

    def _capture_loop(self) -> None:
        cfg = self.config
        resolved = self._resolved
        assert resolved is not None
        capture = open_capture(resolved, width_px=cfg.capture_width_px,
                               height_px=cfg.capture_height_px,
                               fourcc=cfg.fourcc if resolved.kind == "device" else None)
        self._capture = capture
        if not capture.isOpened():
            self._set_lost(f"cannot open {resolved.target!r}")
            return
        skipped, failures = 0, 0
        period_s = 1.0 / cfg.fps
        next_due = time.monotonic()
        while not self._closing.is_set():
            ok, image = capture.read()
            if not ok or image is None:
                if resolved.is_recording:
                    if cfg.loop and self._count > 0:
                        capture.set(cv2.CAP_PROP_POS_FRAMES, 0)
                        continue
                    with self._cond:
                        self._ended = True
                        self._cond.notify_all()
                    return
                failures += 1
                if failures >= cfg.max_read_failures:
                    self._set_lost(f"{failures} failed reads from {resolved.target!r}")
                    return
                self._closing.wait(period_s / 4)
                continue
            failures = 0
            if skipped < cfg.discard_frames:
                skipped += 1
                continue
            if resolved.is_recording and cfg.pace:
                # Replay at the sensor's rate, as the camera itself would deliver.
                delay_s = next_due - time.monotonic()
                if delay_s > 0 and self._closing.wait(delay_s):
                    return
                next_due = max(next_due + period_s, time.monotonic() - period_s)
            self._publish(image)

    def _publish(self, image: np.ndarray) -> None:
        cfg = self.config
        if image.ndim == 2:
            image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
        self.raw_shape = tuple(image.shape)
        processed = crop_and_resize(image, border_fraction=cfg.crop_fraction,
                                    size_px=(cfg.width_px, cfg.height_px),
                                    extra_top_px=cfg.crop_extra_top_px)
        processed.setflags(write=False)
        frame = TactileFrame(image=processed, timestamp_s=self._now(), frame_number=self._count)
        with self._cond:
            self._frame = frame
            self._count += 1
            self._cond.notify_all()

    def _set_lost(self, reason: str) -> None:
        log.warning("%s: %s", self.name, reason)
        with self._cond:
            self._lost = reason
            self._cond.notify_all()
        self.report_fault("disconnected", reason)
