"""The card skills' decision rules (paper, section IV-B and V-B), as pure functions of numbers.

- :func:`exploration_step_mm`: the exploration's push, 8, 4 or 2 mm (Fig. 6), and
  :class:`ExplorationSearch`, the closed loop around it;
- :class:`StillWatch`: when the gripper's width has stopped changing, on its readings' own time;
- :func:`scoop_outcome`: what a closing scoop has come to;
- :func:`slot_correction_mm`: the sideways move that centres a card over the reader's slot;
- :func:`gel_calibration` / :class:`GelCalibration`: the gel's mounting offset and true scale
  from two presses on a fixed corner, and image targets moved to the gel as it is mounted.

The skills in :mod:`skills.card` read the devices and the tactile images and act on these.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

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


class ExplorationSearch:
    """The exploration's closed loop: the paper's 8/4/2 mm pushes (:func:`exploration_step_mm`),
    made to converge from any start.

    - An edge read at the image's border is not where the edge is, only that it lies beyond
      the view: the push is then the largest step, toward it.
    - When the edge has crossed the target since the last push (an overshoot: slip, a wrong
      scale), the next push is at most half the last, so the search closes in instead of
      swinging about the target.
    """

    def __init__(self, tolerance_mm: float) -> None:
        self.tolerance_mm = tolerance_mm
        self.last_remaining_mm: float | None = None
        self.last_step_mm: float | None = None

    def step_mm(self, remaining_mm: float, *, beyond_view: bool = False) -> float:
        """The next push (signed, mm; 0: the edge is at the target) for an edge
        ``remaining_mm`` from the target (``beyond_view``: read at the image's border)."""
        if beyond_view:
            step = math.copysign(STEPS_MM[0], remaining_mm)
        else:
            step = exploration_step_mm(remaining_mm, self.tolerance_mm)
            crossed = (self.last_remaining_mm is not None and step != 0.0
                       and (remaining_mm > 0) != (self.last_remaining_mm > 0))
            if crossed and self.last_step_mm is not None:
                cap = max(STEPS_MM[-1], abs(self.last_step_mm) / 2)
                step = math.copysign(min(abs(step), cap), step)
        self.last_remaining_mm, self.last_step_mm = remaining_mm, (step or None)
        return step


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


@dataclass(frozen=True)
class GelCalibration:
    """The gel as the cell measured it: its centre's offset from where it is drawn, along the
    tool's x and z (mm), and its true mm per pixel (beside the sensor's nominal one)."""

    offset_mm: tuple[float, float]
    mm_per_px: float
    nominal_mm_per_px: float

    def as_dict(self) -> dict[str, Any]:
        return {"offset_mm": list(self.offset_mm), "mm_per_px": self.mm_per_px,
                "nominal_mm_per_px": self.nominal_mm_per_px}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> GelCalibration:
        x, z = data["offset_mm"]
        return cls((float(x), float(z)), float(data["mm_per_px"]), float(data["nominal_mm_per_px"]))

    def target_px(self, target_px: float, edge: str, shape_px: tuple[int, int]) -> float:
        """Where an image target for ``edge`` (left/right: image x, top/bottom: image y), set for a
        gel mounted as drawn at the nominal scale, lies on this gel: the same place on the tool,
        seen through the offset and the true scale."""
        axis = 0 if edge in ("left", "right") else 1
        centre = (shape_px[1 - axis] - 1) / 2
        on_tool_mm = (target_px - centre) * self.nominal_mm_per_px
        return centre + (on_tool_mm - self.offset_mm[axis]) / self.mm_per_px


def gel_calibration(
    first_px: tuple[float, float],
    second_px: tuple[float, float],
    *,
    shape_px: tuple[int, int],
    corner_mm: tuple[float, float],
    step_mm: tuple[float, float],
    gel_above_tcp_mm: float,
    nominal_mm_per_px: float,
) -> GelCalibration:
    """The gel's offset and scale from a fixed corner's image position ``(x, y)`` px at two arm
    poses ``step_mm`` apart (tool x, up). ``corner_mm`` is the corner from the TCP at the first
    press (tool x, tool z: up is negative); image x runs along the tool's x, image y along its z.

    Raises ValueError when the corner did not move with the arm (along an axis that moved)."""
    scales = []
    for axis, (moved_mm, sign) in enumerate(((step_mm[0], -1.0), (step_mm[1], 1.0))):
        if moved_mm == 0:
            continue
        # The corner moves against the arm along the tool's x, with it along up (image y is down).
        shift_px = (second_px[axis] - first_px[axis]) * sign * math.copysign(1.0, moved_mm)
        if shift_px <= 0.25 * abs(moved_mm) / nominal_mm_per_px:
            raise ValueError(f"the reader's corner moved {shift_px:.1f} px along image "
                             f"{'xy'[axis]} for an arm move of {moved_mm:g} mm: no estimate")
        scales.append(abs(moved_mm) / shift_px)
    if not scales:
        raise ValueError("step_mm moves the arm along neither axis: no scale")
    scale = sum(scales) / len(scales)
    h, w = shape_px
    seen_x = (first_px[0] - (w - 1) / 2) * scale
    seen_z = (first_px[1] - (h - 1) / 2) * scale
    # The corner is at corner - gel_centre in the gel's image, the gel's centre at
    # (0, -gel_above_tcp) + offset in the tool frame.
    offset_x = corner_mm[0] - seen_x
    offset_z = corner_mm[1] - seen_z + gel_above_tcp_mm
    return GelCalibration((offset_x, offset_z), scale, nominal_mm_per_px)
