"""The tactile picture the monitor shows: a GelSight frame with its contact mask drawn over it.

Runs on the monitor's (or the record writer's) thread, never on the tick thread: the contact
is measured with :mod:`bt_gripper.perception` against the run's no-contact reference (the
blackboard's ``tactile.reference``), as the skills measure it.
"""

from __future__ import annotations

import logging
from typing import Any

import cv2
import numpy as np

log = logging.getLogger(__name__)

REFERENCE_KEY = "tactile.reference"
MASK_BGR = (60, 220, 60)


class ContactOverlay:
    """Measures contact on frames against a reference and draws the mask over the frame."""

    def __init__(self, config: dict[str, Any]) -> None:
        self.config = config
        self._reference_id: int | None = None
        self._detector: Any = None

    def set_reference(self, image: Any) -> None:
        """Use ``image`` (HxWx3, float or uint8) as the no-contact reference from now on."""
        if image is None or id(image) == self._reference_id:
            return
        from bt_gripper.engine.config import settings_of
        from bt_gripper.perception.reference import Reference
        from bt_gripper.tactile_files import contact_detector

        try:
            params = settings_of(self.config).tactile
            ref = Reference(np.asarray(image, np.float32), 1)
            # The configured method, as the skills measure it (method: depth loads its table).
            self._detector = contact_detector(ref, params.contact, mm_per_px=params.mm_per_px)
            self._reference_id = id(image)
        except Exception as exc:  # a bad reference: frames are shown without a mask
            log.warning("monitor: no contact mask (%s)", exc)
            self._detector = None

    def measure(self, image: np.ndarray) -> tuple[np.ndarray | None, int | None]:
        """(mask, area in px) of ``image``; (None, None) before a reference is known."""
        if self._detector is None:
            return None, None
        try:
            m = self._detector.measure(image)
        except Exception as exc:
            log.warning("monitor: contact measurement failed: %s", exc)
            return None, None
        return m.mask, m.area_px


def draw(image: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
    """The frame with the mask tinted and outlined (a new BGR image)."""
    out = np.array(image, np.uint8, copy=True)
    if mask is not None and mask.shape[:2] == out.shape[:2] and mask.any():
        tint = out.copy()
        tint[mask > 0] = MASK_BGR
        cv2.addWeighted(tint, 0.35, out, 0.65, 0, dst=out)
        contours, _ = cv2.findContours(
            (mask > 0).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE
        )
        cv2.drawContours(out, contours, -1, MASK_BGR, 1)
    return out


def jpeg(image: np.ndarray, quality: int = 85) -> bytes:
    ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, quality])
    return bytes(buf) if ok else b""
