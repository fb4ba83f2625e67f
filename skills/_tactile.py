"""Reading contact from the GelSight stream: one measurement per new frame, against the reference."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from bt_gripper.perception.config import TactileConfig

DARK_MEAN_GREY = 8.0  # frames darker than this are the camera's start-up frames, not images


def is_dark(image: np.ndarray) -> bool:
    """True for the black frames a GelSight Mini delivers right after it starts."""
    return float(image[::8, ::8].mean()) < DARK_MEAN_GREY


def reference_image(value: Any) -> np.ndarray:
    """The reference from the blackboard (a float32 or uint8 HxWx3 image) as float32."""
    if not isinstance(value, np.ndarray) or value.ndim != 3 or value.shape[2] != 3:
        raise ValueError("tactile.reference is not an HxWx3 image: run capture_reference first")
    return value.astype(np.float32, copy=False)


@dataclass(frozen=True)
class ContactSample:
    """A contact area measured on one frame."""

    area_px: int
    frame_number: int
    timestamp_s: float


class ContactReader:
    """Measures the contact area of each new frame of ``tactile`` against ``reference``, with the
    run's checked ``tactile:`` settings."""

    def __init__(self, tactile: Any, reference: np.ndarray, params: TactileConfig) -> None:
        from bt_gripper.perception.reference import Reference
        from bt_gripper.tactile_files import contact_detector

        ref = Reference(reference_image(reference), 1)
        self.tactile = tactile
        # The configured method (method: depth loads its calibration file).
        self.detector = contact_detector(ref, params.contact, mm_per_px=float(tactile.mm_per_px))
        self.last_frame = -1
        self.latest: ContactSample | None = None

    def poll(self) -> ContactSample | None:
        """The measurement of a frame not seen before, or None if the sensor has nothing new."""
        frame = self.tactile.latest()
        if frame.frame_number == self.last_frame:
            return None
        self.last_frame = frame.frame_number
        area = self.detector.measure(frame.image).area_px
        self.latest = ContactSample(int(area), frame.frame_number, frame.timestamp_s)
        return self.latest
