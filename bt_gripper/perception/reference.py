"""The no-contact reference image of a GelSight sensor.

Contact is measured as the change of a frame against this reference, so the reference is the
average of several frames taken while nothing touches the gel (the GelSight SDK zeroes over
50 frames; 10 already bring the reference's noise to a third of a frame's, sigma 1.5 -> 0.5
grey levels). :meth:`Reference.adapted` follows slow illumination drift by blending new
no-contact pixels in; per-frame uniform drift is removed by the detectors themselves.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np


def check_frame(frame: np.ndarray, name: str = "frame", shape: tuple[int, ...] | None = None) -> None:
    """Raise ValueError unless ``frame`` is an HxWx3 uint8 BGR image (of ``shape`` if given)."""
    if not isinstance(frame, np.ndarray) or frame.dtype != np.uint8 or frame.ndim != 3 or frame.shape[2] != 3:
        got = (
            f"{frame.dtype} array of shape {frame.shape}"
            if isinstance(frame, np.ndarray)
            else type(frame).__name__
        )
        raise ValueError(f"{name}: expected an HxWx3 uint8 BGR image, got {got}")
    if shape is not None and frame.shape != shape:
        raise ValueError(f"{name}: expected shape {shape} (the reference's), got {frame.shape}")


@dataclass(frozen=True)
class Reference:
    """A no-contact image: float32 BGR mean and derived views.

    Attributes:
        mean_bgr: float32 HxWx3 average of the no-contact frames.
        frames: how many frames went into it.
    """

    mean_bgr: np.ndarray
    frames: int

    @classmethod
    def from_frames(cls, frames: Sequence[np.ndarray]) -> Reference:
        """Average no-contact frames (all HxWx3 uint8 of one shape)."""
        if len(frames) == 0:
            raise ValueError("reference: at least one no-contact frame is needed")
        check_frame(frames[0], "reference frame 0")
        total = np.zeros(frames[0].shape, np.float32)
        for index, frame in enumerate(frames):
            check_frame(frame, f"reference frame {index}", frames[0].shape)
            cv2.accumulate(frame, total)
        total /= np.float32(len(frames))
        total.setflags(write=False)
        return cls(total, len(frames))

    @property
    def shape(self) -> tuple[int, int, int]:
        return self.mean_bgr.shape  # type: ignore[return-value]

    @property
    def grey(self) -> np.ndarray:
        """The reference in grey levels (uint8), e.g. to find the gel's markers."""
        return cv2.cvtColor(np.clip(np.rint(self.mean_bgr), 0, 255).astype(np.uint8), cv2.COLOR_BGR2GRAY)

    def adapted(self, frame: np.ndarray, *, rate: float, contact_mask: np.ndarray | None = None) -> Reference:
        """A reference with ``frame`` blended in at ``rate`` (0..1) outside ``contact_mask``.

        Call it with frames (and their contact masks) to follow slow illumination drift; pixels
        in contact keep their old reference value.
        """
        check_frame(frame, "frame", self.shape)
        if not 0.0 <= rate <= 1.0:
            raise ValueError(f"rate: expected a value in [0, 1], got {rate:g}")
        mean = self.mean_bgr.copy()
        mask = None if contact_mask is None else cv2.bitwise_not((contact_mask > 0).astype(np.uint8) * 255)
        cv2.accumulateWeighted(frame, mean, rate, mask)
        mean.setflags(write=False)
        return Reference(mean, self.frames)

    def light_directions(self) -> np.ndarray:
        """Unit in-plane direction (x right, y down) toward which each channel brightens.

        GelSight LEDs light the gel from its sides, so each colour channel of the reference
        grows toward its LED; a slope of the gel facing that LED also brightens the channel.
        Returned shape ``(3, 2)``, rows B, G, R, from a least-squares plane per channel.
        """
        h, w, _ = self.shape
        step = max(1, min(h, w) // 60)
        ys, xs = np.mgrid[0:h:step, 0:w:step]
        design = np.column_stack([np.ones(xs.size), (xs.ravel() - w / 2) / w, (ys.ravel() - h / 2) / w])
        samples = self.mean_bgr[::step, ::step].reshape(-1, 3)
        coef = np.linalg.lstsq(design, samples, rcond=None)[0][1:].T  # (3, 2)
        norms = np.linalg.norm(coef, axis=1, keepdims=True)
        return coef / np.maximum(norms, 1e-9)
