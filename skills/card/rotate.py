"""The ``rotate_card`` skill: in-hand rotation by the parallel DoF, the card swinging about the
grasp point until its short edge meets the table."""

from __future__ import annotations

import numpy as np
from py_trees import common

from bt_gripper.engine.registry import register
from bt_gripper.engine.skill import Skill
from bt_gripper.engine.spec import Field, Manifest

from .._motion import arm_accel_mm_s2
from ._common import CARD_WARM_UP, REFERENCE, CardSense, GripperStill, holding, need_reference

Status = common.Status


@register
class RotateCard(Skill):
    """In-hand rotation by the parallel DoF: the card turns about the grasp point under gravity
    until its short edge meets the table.

    Lifts the card by ``lift_mm``, opens the gripper to ``open_mm`` (the fingers still pin the
    card, which swings about the gel's centre until its centre of mass hangs below it), waits
    ``settle_s``, lowers at ``lower_speed_mm_s`` until the card's imprint slides by
    ``slide_px`` (its lower edge has met the table and it slides up in the loose grip), then
    closes again.

    Returns RUNNING throughout; SUCCESS holding the card on its short edge; FAILURE when the
    card is lost (the gel feels nothing) or does not meet the table before the arm is back
    where the lift began. Halting stops the arm and the gripper.
    """

    WARM_UP = CARD_WARM_UP

    MANIFEST = Manifest(
        "rotate_card",
        "in-hand rotation by the parallel DoF so the short edge meets the table",
        params={
            "lift_mm": Field(
                "number", "lift before the swing", unit="mm", default=70.0, exclusive_minimum=0, maximum=300
            ),
            "open_mm": Field(
                "number",
                "opening that lets the card pivot while pinned (1.4: above the thickest embossed "
                "card, 0.84 + 0.46 mm, within 0.5 mm of the thinnest, 0.68 + 0.30 mm; ISO/IEC 7810, 7811)",
                unit="mm",
                default=1.4,
                exclusive_minimum=0,
                maximum=68,
                limit="gripper.width_mm",
            ),
            "settle_s": Field("number", "time for the swing", unit="s", default=0.6, minimum=0, maximum=10),
            "lower_speed_mm_s": Field(
                "number",
                "speed of the descent to the table",
                unit="mm/s",
                default=5.0,
                exclusive_minimum=0,
                maximum=100,
                limit="arm.max_speed_mm_s",
            ),
            "slide_px": Field(
                "number",
                "imprint slide that shows the table contact",
                unit="px",
                default=4.0,
                exclusive_minimum=0,
                maximum=100,
            ),
            "contact_px": Field(
                "number", "contact area that shows the card on the gel", unit="px", default=300, minimum=1
            ),
            "speed_mm_s": Field(
                "number",
                "lift speed",
                unit="mm/s",
                default=40.0,
                exclusive_minimum=0,
                maximum=250,
                limit="arm.max_speed_mm_s",
            ),
        },
        inputs={"reference": REFERENCE},
    )

    def on_start(self) -> Status | None:
        missing = need_reference(self)
        if missing is not None:
            return missing
        self.sense = CardSense(self.robot.tactile, self.read("reference"), self.settings.tactile)
        self.slide = self.sense.slide_tracker()
        pose = self.robot.arm.tcp_pose()
        self.start_z = pose.z_mm
        self.target = pose._replace(z_mm=pose.z_mm + float(self.params["lift_mm"]))
        self.robot.arm.move_linear(
            self.target, float(self.params["speed_mm_s"]), arm_accel_mm_s2(self.settings)
        )
        self.phase = "lift"
        return None

    def _lost(self, image: np.ndarray | None) -> bool:
        return image is not None and not self.sense.touching(image, float(self.params["contact_px"]))

    def on_running(self) -> Status:
        image = self.sense.fresh() if self.phase in ("swing", "lower") else None
        if self.phase == "lift":
            return self._lifted()
        if self.phase == "swing":
            return self._swung(image)
        if self.phase == "lower":
            return self._lowered(image)
        return self._gripped()

    def _lifted(self) -> Status:
        """Lets the card swing once the lift is done."""
        if self.robot.arm.is_moving():
            self.feedback_message = "lifting the card"
            return Status.RUNNING
        self.robot.gripper.move(float(self.params["open_mm"]), 10.0)
        self.phase, self.since = "swing", self.now()
        return Status.RUNNING

    def _swung(self, image: np.ndarray | None) -> Status:
        """Lowers the card once it has hung for ``settle_s`` (and the gel still feels it)."""
        if self.now() - self.since < float(self.params["settle_s"]):
            self.feedback_message = "letting the card swing about the grasp point"
            return Status.RUNNING
        if self._lost(image):
            return self.fail("lost the card while it swung: the gel feels nothing")
        if image is None:
            return Status.RUNNING
        self.slide.start(image)
        # Back down to where the lift began: the card hangs longer now, so its short edge meets
        # the table before the arm gets there.
        arm = self.robot.arm
        self.target = arm.tcp_pose()._replace(z_mm=self.start_z)
        arm.move_linear(self.target, float(self.params["lower_speed_mm_s"]), arm_accel_mm_s2(self.settings))
        self.phase = "lower"
        return Status.RUNNING

    def _lowered(self, image: np.ndarray | None) -> Status:
        """Grips again once the imprint slides: the card's edge has met the table."""
        p, arm = self.params, self.robot.arm
        if image is not None:
            if self._lost(image):
                arm.stop()
                return self.fail("lost the card while lowering it: it tipped over on landing")
            if self.slide.update(image) >= float(p["slide_px"]):
                arm.stop()
                self.robot.gripper.move(0.0, 20.0)
                self.gripper = GripperStill(self)
                self.phase = "grip"
                return Status.RUNNING
        if not arm.is_moving():
            return self.fail(
                f"the card never met the table: lowered {p['lift_mm']:.0f} mm back to where "
                "the lift began without its edge touching down"
            )
        self.feedback_message = "lowering the card onto its short edge"
        return Status.RUNNING

    def _gripped(self) -> Status:
        grip = self.robot.gripper.state()
        if not self.gripper.still() or self.robot.arm.is_moving():
            return Status.RUNNING
        if not holding(grip):
            return self.fail(f"lost the card: the gripper closed to {grip.width_mm:.1f} mm on nothing")
        self.feedback_message = "the card stands on its short edge"
        return Status.SUCCESS

    def on_halted(self) -> None:
        self.robot.arm.stop()
        self.robot.gripper.stop()
