"""The card skills' decision rules (paper, section IV-B and V-B), as pure functions of numbers.

- :func:`exploration_step_mm`: the exploration's push, 8, 4 or 2 mm (Fig. 6);
- :class:`StillWatch`: when the gripper's width has stopped changing, on its readings' own time;
- :func:`scoop_outcome`: what a closing scoop has come to;
- :func:`slot_correction_mm`: the sideways move that centres a card over the reader's slot.

The skills in :mod:`skills.card` read the devices and the tactile images and act on these.
"""

from __future__ import annotations

import math

STEPS_MM = (8.0, 4.0, 2.0)
"""The paper's exploration steps (Fig. 6): s_x, s_y in {2, 4, 8} mm."""
STILL_S = 0.25
"""The gripper counts as stopped when its width has not changed for this long."""
STILL_MM = 0.01
"""Width changes up to this are no motion."""


def exploration_step_mm(remaining_mm: float, tolerance_mm: float) -> float:
    """The push for a contact edge ``remaining_mm`` from its target (signed; 0: reached).

    The largest of the paper's 8, 4 and 2 mm steps that does not carry the edge more than
    ``tolerance_mm`` past the target, so far edges close fast and the last pushes are fine;
    the edge has reached the target within ``tolerance_mm`` (which should be at least half the
    smallest step, or the last steps would oscillate about the target).
    """
    left = abs(remaining_mm)
    if left <= tolerance_mm:
        return 0.0
    step = next((s for s in STEPS_MM if s <= left + tolerance_mm), STEPS_MM[-1])
    return math.copysign(step, remaining_mm)


class StillWatch:
    """Whether a gripper's width has stopped changing, judged on its readings' own timestamps.

    Only readings that span ``still_s`` without motion make it still: a gripper that stopped
    answering (its readings' timestamp does not advance) is never taken for a stopped one.
    """

    def __init__(self, still_s: float = STILL_S) -> None:
        self.still_s = still_s
        self.last_mm = math.nan
        self.since_s = math.nan

    def still(self, width_mm: float, timestamp_s: float) -> bool:
        """Takes one reading; True once the width has held for ``still_s``."""
        if math.isnan(self.last_mm) or abs(width_mm - self.last_mm) > STILL_MM:
            self.last_mm, self.since_s = width_mm, timestamp_s
        return timestamp_s - self.since_s >= self.still_s


def scoop_outcome(width_mm: float, holding: bool, still: bool, max_card_mm: float) -> str | None:
    """What the closing jaws of a scoop have come to: ``"held"`` (at rest on something no wider
    than a turned-up card), ``"empty"`` (closed on nothing), ``"flat"`` (stopped wider: the card
    stayed flat between them), or None while they still move."""
    if not still:
        return None
    if width_mm > max_card_mm:
        return "flat"
    return "held" if holding else "empty"


def slot_correction_mm(offset_mm: float | None, max_shift_mm: float, image_sign: int) -> float:
    """The move along the tool's x that makes up a card's ``offset_mm`` off the slot's centre (as
    the tactile image shows it, None: unknown), at most ``max_shift_mm`` either way; ``image_sign``
    is +1 when a tool move along +x moves the imprint toward smaller image x."""
    if offset_mm is None:
        return 0.0
    return max(-max_shift_mm, min(max_shift_mm, -offset_mm * float(image_sign)))
