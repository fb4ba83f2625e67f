"""The ``calibrate_gel`` skill: the GelSight's mounting offset and true mm per pixel, from two
presses on a corner of the card reader (whose pose is taught): ``trees/calibrate_card.yaml``."""

from __future__ import annotations

import numpy as np
from py_trees import common

from bt_gripper.control.card import GelCalibration, gel_calibration
from bt_gripper.engine.registry import register
from bt_gripper.engine.skill import Skill
from bt_gripper.engine.spec import Field, Manifest

from .._motion import arm_accel_mm_s2, arm_short_or_moving, tool_offset
from ._common import (
    CALIBRATION_OUT,
    CARD_WARM_UP,
    REFERENCE,
    CardSense,
    GripperStill,
    holding,
    need_reference,
)

Status = common.Status
MIN_COLUMN_PX = 5
"""A column (row) of the imprint counts when this many of its pixels are in contact."""


def imprint_corner_px(mask: np.ndarray) -> tuple[float, float] | None:
    """The right and top extent ``(x, y)`` of a contact mask (the corner of a face cut off by an
    edge to its right and one above), or None when too little is in contact."""
    cols = np.flatnonzero((mask > 0).sum(axis=0) >= MIN_COLUMN_PX)
    rows = np.flatnonzero((mask > 0).sum(axis=1) >= MIN_COLUMN_PX)
    if cols.size == 0 or rows.size == 0:
        return None
    return float(cols[-1]), float(rows[0])


@register
class CalibrateGel(Skill):
    """Estimates the gel's mounting offset and its true mm per pixel on the cell.

    The arm stands with the open jaws either side of the card reader's body, the gel's view
    across the body's end and top (the corner ``corner_mm`` from the TCP, along the tool's x and
    z, from the taught poses). The gripper closes (the gel presses the body's side face), the
    imprint's corner is read, the gripper opens to ``release_mm``, the arm moves by ``step_mm``
    (tool x, and up), and the corner is read again. The corner's move over the arm's gives the
    mm per pixel along both image axes; the first corner against where a gel mounted as drawn
    (``gel_center_above_tcp_mm``) would see it gives the mounting offset. Writes
    ``card.calibration``: ``{offset_mm: [x, z], mm_per_px, nominal_mm_per_px}``.

    Returns RUNNING while pressing and moving; SUCCESS with the estimate; FAILURE when the
    jaws close on nothing, the imprint shows no corner, or the corner does not move with the
    arm. Halting stops the arm and the gripper.
    """

    WARM_UP = CARD_WARM_UP

    MANIFEST = Manifest(
        "calibrate_gel",
        "estimates the GelSight's mounting offset and mm per pixel from presses on the reader's corner",
        params={
            "corner_mm": Field("list", "the reader's corner from the TCP at the first press: "
                               "[along the tool's x, along its z (up is negative)]", unit="mm",
                               default=[-4.0, -25.0]),
            "step_mm": Field("list", "the arm's move between the presses: [along the tool's x, up]",
                             unit="mm", default=[3.0, 3.0]),
            "gel_center_above_tcp_mm": Field("number", "the gel's centre above the TCP as drawn",
                                             unit="mm", default=22.0, minimum=0, maximum=60),
            "release_mm": Field("number", "opening between the presses", unit="mm", default=40.0,
                                exclusive_minimum=0, maximum=68, limit="gripper.width_mm"),
            "grip_speed_mm_s": Field("number", "gripper speed", unit="mm/s", default=40.0,
                                     exclusive_minimum=0, maximum=400, limit="gripper.max_speed_mm_s"),
            "move_speed_mm_s": Field("number", "arm speed between the presses", unit="mm/s",
                                     default=20.0, exclusive_minimum=0, maximum=250,
                                     limit="arm.max_speed_mm_s"),
            "settle_frames": Field("integer", "new frames to wait after the grip settles", default=2,
                                   minimum=1, maximum=25),
        },
        inputs={"reference": REFERENCE},
        outputs={"calibration": CALIBRATION_OUT},
    )

    def on_start(self) -> Status | None:
        missing = need_reference(self)
        if missing is not None:
            return missing
        for name in ("corner_mm", "step_mm"):
            value = self.params[name]
            if len(value) != 2 or not all(isinstance(v, (int, float)) for v in value):
                return self.fail(f"{name} must be two numbers, got {value!r}")
        self.sense = CardSense(self.robot.tactile, self.read("reference"), self.settings.tactile)
        self.corners: list[tuple[float, float]] = []
        self.shape: tuple[int, int] = (0, 0)
        self._press()
        return None

    def _press(self) -> None:
        self.phase, self.frames = "press", 0
        self.robot.gripper.move(0.0, float(self.params["grip_speed_mm_s"]))
        self.gripper = GripperStill(self)

    def on_running(self) -> Status:
        if self.phase == "press":
            return self._pressed()
        if self.phase == "read":
            return self._read()
        if self.phase == "release":
            return self._released()
        return self._moved()

    def _pressed(self) -> Status:
        grip = self.robot.gripper.state()
        if not self.gripper.still():
            self.feedback_message = f"pressing the gel on the reader: {grip.width_mm:.1f} mm"
            return Status.RUNNING
        if not holding(grip):
            return self.fail(f"the jaws closed to {grip.width_mm:.1f} mm on nothing: the reader is not "
                             "between them")
        self.phase = "read"
        self.sense.fresh()  # the frame of this instant may predate the press
        return Status.RUNNING

    def _read(self) -> Status:
        image = self.sense.fresh()
        if image is None or self.frames + 1 < self.params["settle_frames"]:
            self.frames += image is not None
            return Status.RUNNING
        self.shape = image.shape[:2]
        corner = imprint_corner_px(self.sense.contact.measure(image).mask)
        if corner is None:
            return self.fail("the gel shows no corner of the reader: nothing pressed it")
        self.corners.append(corner)
        self.robot.gripper.move(float(self.params["release_mm"]), float(self.params["grip_speed_mm_s"]))
        self.gripper = GripperStill(self)
        self.phase = "release"
        return Status.RUNNING

    def _released(self) -> Status:
        grip = self.robot.gripper.state()
        if abs(grip.width_mm - float(self.params["release_mm"])) > 0.5:
            if self.gripper.still():
                return self.fail(f"the gripper stopped at {grip.width_mm:.1f} mm opening")
            return Status.RUNNING
        if len(self.corners) == 2:
            return self._estimate()
        dx, up = (float(v) for v in self.params["step_mm"])
        self.target = tool_offset(self.robot.arm.tcp_pose(), dx, 0.0, -up)
        self.robot.arm.move_linear(self.target, float(self.params["move_speed_mm_s"]),
                                   arm_accel_mm_s2(self.settings))
        self.phase = "move"
        return Status.RUNNING

    def _moved(self) -> Status:
        short = "the arm stopped short between the presses"
        if (status := arm_short_or_moving(self, self.target, None, short)) is not None:
            return status
        self._press()
        return Status.RUNNING

    def _estimate(self) -> Status:
        p = self.params
        try:
            cal: GelCalibration = gel_calibration(
                self.corners[0], self.corners[1], shape_px=self.shape,
                corner_mm=tuple(p["corner_mm"]), step_mm=tuple(p["step_mm"]),
                gel_above_tcp_mm=float(p["gel_center_above_tcp_mm"]),
                nominal_mm_per_px=float(self.robot.tactile.mm_per_px))
        except ValueError as exc:
            return self.fail(str(exc))
        self.write("calibration", cal.as_dict())
        self.feedback_message = (f"gel offset [{cal.offset_mm[0]:+.2f}, {cal.offset_mm[1]:+.2f}] mm, "
                                 f"{cal.mm_per_px:.4f} mm/px (nominal {cal.nominal_mm_per_px:.4f})")
        return Status.SUCCESS

    def on_halted(self) -> None:
        self.robot.arm.stop()
        self.robot.gripper.stop()
