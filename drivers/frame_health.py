"""Frame health of a camera-based tactile sensor, shared by the real and the simulated camera.

:class:`FrameHealthGuard` wraps a :class:`drivers.base.TactileSensor` and checks every frame
it hands out:

- **frozen by sequence**: ``frame_number`` has not advanced for ``periods`` frame periods
  (tree time) -> :class:`drivers.base.StaleSensorError`;
- **frozen by content**: new frame numbers whose image is identical or nearly so (mean
  absolute difference below ``frozen_diff_grey`` on a subsample; a live sensor's noise alone
  is about 1.2 grey levels) for ``periods`` frame periods -> StaleSensorError;
- checked on every read, and by :meth:`FrameHealthGuard.watch` (once per tick from the
  Robot) on one frame every ``watch_periods`` frame periods while no skill reads the camera;
- **black** (mean grey below ``dark_mean_grey``) or **saturated** (more than
  ``saturated_fraction`` of the pixels at or above ``saturated_grey``) for ``periods`` frame
  periods -> :class:`FrameFaultError`. Dark frames numbered below ``startup_frames`` are the
  camera's normal start-up frames and do not count.

Configured by ``frame_health:`` in ``sim.tactile`` and ``real.tactile`` (see
configs/default.yaml); every fault is a :class:`bt_gripper.fields.DeviceError`, so it ends
the run (exit 3).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from bt_gripper.sections import Field, Integer, Number, Section
from drivers.base import (
    DeviceError,
    StaleSensorError,
    TactileFrame,
    TactileSensor,
    TactileSensorWrapper,
)

_SUBSAMPLE = 4  # every 4th pixel in each direction: 80x60 of a 320x240 frame


class FrameFaultError(DeviceError):
    """The camera delivers frames that cannot be images of the gel (black, saturated)."""


class FrameHealthConfig(Section):
    """Thresholds of :class:`FrameHealthGuard` (``frame_health:`` of a tactile section)."""

    periods: Integer = Field(5, ge=1, le=1000, description="frame periods of frozen, black or "
                             "saturated frames after which the camera is a device fault")
    watch_periods: Integer = Field(5, ge=1, le=1000, description="while no skill reads the "
                                   "camera, one frame is checked every this many periods (the "
                                   "simulated camera renders only what is read)")
    startup_frames: Integer = Field(15, ge=0, description="dark frames numbered below this are "
                                    "the camera's normal start-up frames")
    dark_mean_grey: Number = Field(8.0, ge=0, le=255, description="a frame whose mean grey level "
                                   "is below this is black")
    saturated_grey: Number = Field(250.0, gt=0, le=255, description="a pixel at or above this "
                                   "grey level is saturated")
    saturated_fraction: Number = Field(0.9, gt=0, le=1, description="a frame with more saturated "
                                       "pixels than this share is saturated")
    frozen_diff_grey: Number = Field(0.05, ge=0, le=255, description="a frame whose mean absolute "
                                     "difference to the previous one is at most this is frozen")


@dataclass
class _Run:
    """A run of consecutive bad frames: the first one's number and time."""

    first_number: int = -1
    first_s: float = 0.0

    def start(self, frame: TactileFrame) -> None:
        if self.first_number < 0:
            self.first_number, self.first_s = frame.frame_number, frame.timestamp_s

    def clear(self) -> None:
        self.first_number = -1

    def periods(self, frame: TactileFrame) -> int:
        return frame.frame_number - self.first_number + 1 if self.first_number >= 0 else 0


class FrameHealthGuard(TactileSensorWrapper):
    """A tactile sensor whose frames are checked (see the module docstring); ``now`` is tree
    time, for the frame number that does not advance."""

    def __init__(self, inner: TactileSensor, config: FrameHealthConfig,
                 now: Callable[[], float]) -> None:
        super().__init__(inner)
        self.config = config
        self._now = now
        self._reset()

    def _reset(self) -> None:
        self._last_read_s = -float("inf")
        self._last_number = -1
        self._last_new_s = 0.0
        self._last_sample: np.ndarray | None = None
        self._last_sample_number = -1  # the frame number of that sample
        self._last_image: np.ndarray | None = None  # the image it was taken from
        self._dark, self._saturated, self._frozen = _Run(), _Run(), _Run()

    @property
    def camera(self) -> TactileSensor:
        """The wrapped, unchecked camera."""
        return self._inner

    def connect(self) -> None:
        """Connects the camera and starts watching afresh."""
        self._inner.connect()
        self._reset()
        self._last_new_s = self._now()

    def latest(self) -> TactileFrame:
        """The newest frame if the stream is healthy; raises StaleSensorError (frozen) or
        FrameFaultError (black, saturated) once a fault has lasted ``periods`` frame periods."""
        frame = self._inner.latest()
        self._last_read_s = self._now()
        if frame.frame_number == self._last_number:
            self._check_sequence()
            return frame
        self._last_number = frame.frame_number
        self._last_new_s = self._now()
        self._check_content(frame)
        return frame

    def watch(self) -> None:
        """The checks of :meth:`latest` for a camera no one reads: one frame every
        ``watch_periods`` frame periods (nothing while skills read it)."""
        if self._now() - self._last_read_s >= self.config.watch_periods / float(self._inner.fps) - 1e-9:
            self.latest()

    def _limit_s(self) -> float:
        return self.config.periods / float(self._inner.fps)

    def _check_sequence(self) -> None:
        waited_s = self._now() - self._last_new_s
        if waited_s >= self._limit_s() - 1e-9:
            raise StaleSensorError(self.name, f"frozen stream: frame #{self._last_number} has "
                                              f"not advanced for {waited_s:.3f} s "
                                              f"({self.config.periods} frame periods)")

    def _check_content(self, frame: TactileFrame) -> None:
        c = self.config
        image = np.asarray(frame.image)
        sample = _subsample(image)
        mean = _mean(sample)
        dark = mean < c.dark_mean_grey and frame.frame_number >= c.startup_frames
        saturated = float(np.count_nonzero(sample >= c.saturated_grey)) > (
            c.saturated_fraction * sample.size)
        previous, self._last_sample = self._last_sample, sample
        previous_number, self._last_sample_number = self._last_sample_number, frame.frame_number
        previous_image, self._last_image = self._last_image, image
        frozen = (previous is not None and previous.shape == sample.shape and mean >= c.dark_mean_grey
                  and _mean_abs_difference(sample, previous, image is previous_image
                                           and not image.flags.writeable and image.base is None)
                  <= c.frozen_diff_grey)
        for run, bad, what, cls in (
                (self._dark, dark, f"black frames (mean grey {mean:.1f})", FrameFaultError),
                (self._saturated, saturated, "saturated frames", FrameFaultError),
                (self._frozen, frozen, "frozen frames (identical images under new frame "
                                       "numbers)", StaleSensorError)):
            if not bad:
                run.clear()
                continue
            if run is self._frozen:
                # The first repeat shows that the frame seen before it is the frozen image; when
                # nothing reads the camera that one is several frame numbers back (watch_periods).
                if run.first_number < 0:
                    run.first_number, run.first_s = previous_number, frame.timestamp_s
            else:
                run.start(frame)
            if run.periods(frame) >= c.periods:
                raise cls(self.name, f"{what} since frame #{run.first_number} "
                                     f"({run.periods(frame)} frame periods; limit {c.periods})")


def _subsample(image: np.ndarray) -> np.ndarray:
    """Every ``_SUBSAMPLE``-th pixel of every ``_SUBSAMPLE``-th row, contiguous: the checks
    below then run on one block of memory instead of a strided view. For an 8-bit image whose
    sides are multiples of the step, OpenCV's nearest-neighbour shrink picks exactly those
    pixels (source index ``step * i``) three times faster than numpy's strided copy."""
    import cv2

    h, w = image.shape[:2]
    if (image.dtype == np.uint8 and image.ndim in (2, 3) and h % _SUBSAMPLE == 0 and w % _SUBSAMPLE == 0
            and h and w and (image.ndim == 2 or image.shape[2] <= 4)):
        return cv2.resize(image, (w // _SUBSAMPLE, h // _SUBSAMPLE), interpolation=cv2.INTER_NEAREST)
    return np.ascontiguousarray(image[::_SUBSAMPLE, ::_SUBSAMPLE])


def _mean(sample: np.ndarray) -> float:
    """``sample.mean()`` (the same value for 8-bit images: their sum is an exact integer)."""
    import cv2  # when frames are checked: the configuration's checks need no OpenCV

    if sample.dtype == np.uint8 and sample.size:
        return float(cv2.sumElems(sample.reshape(sample.shape[0], -1))[0]) / sample.size
    return float(sample.mean())


def _mean_abs_difference(sample: np.ndarray, previous: np.ndarray, same_image: bool) -> float:
    """``mean(|sample - previous|)``: 0 without looking when both come from the same image
    object (a camera that hands out its last frame again), exact for 8-bit samples (an
    integer sum) by one OpenCV pass."""
    import cv2

    if same_image:
        return 0.0
    if sample.dtype == np.uint8 and previous.dtype == np.uint8 and sample.size:
        flat = sample.shape[0], -1
        return float(cv2.norm(sample.reshape(flat), previous.reshape(flat), cv2.NORM_L1)) / sample.size
    return float(np.abs(sample.astype(np.int16) - previous).mean())
