"""Pure tactile perception (numpy, OpenCV, scipy; no I/O) for GelSight Mini frames.

- :class:`~bt_gripper.perception.reference.Reference`: the averaged no-contact image.
- :class:`~bt_gripper.perception.contact.ContactDetector`: contact mask, area, centroid, ellipse.
- :class:`~bt_gripper.perception.card.CardDetector`: card contact edges and digit presence.
- :class:`~bt_gripper.perception.config.TactileConfig`: the ``tactile:`` configuration.
"""

from .card import CardDetector, CardEdges, DigitPresence
from .config import TactileConfig
from .contact import ContactDetector, ContactMeasurement, Ellipse
from .reference import Reference

__all__ = ["CardDetector", "CardEdges", "ContactDetector", "ContactMeasurement",
           "DigitPresence", "Ellipse", "Reference", "TactileConfig"]
