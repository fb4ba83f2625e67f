"""Pure tactile perception (numpy, OpenCV, scipy; scikit-learn for calibration; no I/O).

- :class:`~bt_gripper.perception.reference.Reference`: the averaged no-contact image.
- :class:`~bt_gripper.perception.contact.ContactDetector`: contact mask, area, centroid, ellipse
  (``method: difference``, the default, or ``method: depth`` with a calibration).
- :class:`~bt_gripper.perception.depth.DepthCalibration`: a sensor's colour-to-slope table, and
  :mod:`~bt_gripper.perception.calibration` which fits it from ball presses.
- :class:`~bt_gripper.perception.card.CardDetector`: card contact edges and digit presence.
- :class:`~bt_gripper.perception.config.TactileConfig`: the ``tactile:`` configuration.
"""

from .card import CardDetector, CardEdges, DigitPresence
from .config import TactileConfig
from .contact import ContactDetector, ContactMeasurement, Ellipse
from .depth import DepthCalibration
from .reference import Reference

__all__ = ["CardDetector", "CardEdges", "ContactDetector", "ContactMeasurement", "DepthCalibration",
           "DigitPresence", "Ellipse", "Reference", "TactileConfig"]
