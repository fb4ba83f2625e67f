"""The ``insert_card`` skill: the held card into the reader's slot, a jam told by its imprint
sliding in the grasp."""

from __future__ import annotations

from py_trees import common

from bt_gripper.control.card import slot_correction_mm
from bt_gripper.engine.registry import register
from bt_gripper.engine.skill import Skill
from bt_gripper.engine.spec import REQUIRED, Field, Manifest, Port

from .._motion import arm_accel_mm_s2, arm_short_or_moving, resolve_pose, tool_offset
from ._common import (
    CALIBRATION,
    CARD_WARM_UP,
    EDGES,
    REFERENCE,
    CardSense,
    calibration_of,
    mm_per_px,
    need_reference,
)

Status = common.Status


@register
class InsertCard(Skill):
    """Moves the held card into the reader's slot.

    Moves to ``pose`` (above the slot), then down by ``depth_mm`` at ``speed_mm_s``. If
    ``aligned_px`` is given, the imprint's ``edge`` there tells how far the card's centre is off
    the slot along the tool's x (``(edge - aligned_px)`` px); the descent makes up for it, by at
    most ``max_shift_mm`` (the exploration's half step of 1 mm: what its 2 mm steps cannot).
    This correction is an addition to the paper, which goes straight down; it stays because it
    earns its place: ``trees/card_insertion_no_side.yaml`` (``max_shift_mm: 0``) is its ablation.
    A card that meets the slot's edge instead of the slot stops while the arm goes on: it
    slides in the grasp, which the gel shows as its imprint moving; past ``slide_px`` the arm
    stops, and the failure reports how far off the card was.

    With ``card.calibration`` on the blackboard (``calibrate_gel``), ``aligned_px`` is moved to
    the gel as it is mounted and the offset read at its true mm per pixel.

    Returns RUNNING while moving; SUCCESS at depth with the card still; FAILURE with "no card in
    hand" when the gel feels no card over the slot, when the card jams (with how far it slid
    and, with ``aligned_px``, how far off it was), when ``card.side`` says the back faces the
    sensor, or when the arm stops short. Halting stops the arm.
    """

    WARM_UP = CARD_WARM_UP

    MANIFEST = Manifest(
        "insert_card",
        "moves the held card into the reader slot",
        params={
            "pose": Field(
                "pose",
                "pose above the slot: a name under poses: or a list",
                default=REQUIRED,
                limit="arm.workspace_mm",
            ),
            "depth_mm": Field(
                "number", "descent into the slot", unit="mm", default=30.0, exclusive_minimum=0, maximum=200
            ),
            "speed_mm_s": Field(
                "number", "insertion speed", unit="mm/s", default=10.0, exclusive_minimum=0, maximum=100,
                limit="arm.max_speed_mm_s",
            ),
            "approach_speed_mm_s": Field(
                "number", "speed to the pose", unit="mm/s", default=100.0, exclusive_minimum=0, maximum=250,
                limit="arm.max_speed_mm_s",
            ),
            "slide_px": Field(
                "number",
                "imprint slide that means a jam",
                unit="px",
                default=4.0,
                exclusive_minimum=0,
                maximum=100,
            ),
            "aligned_px": Field(
                "number",
                "image position of the edge when the card is centred on the slot",
                unit="px",
                default=None,
                nullable=True,
                minimum=0,
                maximum=2000,
            ),
            "edge": Field(
                "string",
                "which extent of the digits' edges aligned_px refers to",
                default="left",
                choices=EDGES,
            ),
            "max_shift_mm": Field(
                "number",
                "largest sideways correction from the tactile estimate (0: none)",
                unit="mm",
                default=1.0,
                minimum=0,
                maximum=10,
            ),
            "image_sign": Field(
                "integer",
                "+1: a tool move along +x moves the imprint to smaller image x",
                default=1,
                choices=(-1, 1),
            ),
            "contact_px": Field(
                "number", "contact area that shows a card on the gel", unit="px", default=300, minimum=1
            ),
            "clearance_mm": Field(
                "number",
                "the slot's play either side, for the report",
                unit="mm",
                default=1.0,
                minimum=0,
                maximum=20,
            ),
        },
        inputs={
            "reference": REFERENCE,
            "side": Port("card.side", "the face at the sensor (detect_card_side)"),
            "calibration": CALIBRATION,
        },
    )

    def on_start(self) -> Status | None:
        missing = need_reference(self)
        if missing is not None:
            return missing
        if self.has("side") and self.read("side") != "digits":
            return self.fail(
                "the back of the card faces the sensor: the reader needs the digits this side; flip it first"
            )
        self.sense = CardSense(self.robot.tactile, self.read("reference"), self.settings.tactile)
        self.slide = self.sense.slide_tracker()
        self.calibration = calibration_of(self)
        self.mm_per_px = mm_per_px(self, self.calibration)
        self.above = resolve_pose(self.params["pose"], self.settings)
        self.robot.arm.move_linear(
            self.above, float(self.params["approach_speed_mm_s"]), arm_accel_mm_s2(self.settings)
        )
        self.phase = "approach"
        self.offset_mm: float | None = None
        return None

    def on_running(self) -> Status:
        if self.phase == "approach":
            return self._approached()
        if self.phase == "align":
            return self._aligned()
        return self._inserted()

    def _approached(self) -> Status:
        """Over the slot: the card's offset from the tactile image, then the sideways correction."""
        p, arm = self.params, self.robot.arm
        if (status := arm_short_or_moving(self, self.above, "moving over the slot",
                                          "the arm stopped short of the pose over the slot")) is not None:
            return status
        image = self.sense.fresh()
        if image is None:
            return Status.RUNNING
        if not self.sense.touching(image, float(p["contact_px"])):
            return self.fail("no card in hand: the gel feels no card over the slot")
        self.slide.start(image)
        if p["aligned_px"] is not None:
            edge = self.sense.edge_px(image, p["edge"])
            aligned = float(p["aligned_px"])
            if self.calibration is not None:
                aligned = self.calibration.target_px(aligned, p["edge"], image.shape[:2])
            if edge is not None:
                self.offset_mm = (edge - aligned) * self.mm_per_px
        # The card sits offset_mm along the tool's x from where it should: the arm makes up what is
        # left of it, at most max_shift_mm (the exploration's half step).
        shift = slot_correction_mm(self.offset_mm, float(p["max_shift_mm"]), int(p["image_sign"]))
        # Sideways first, then straight down: a card moving sideways into the slot would catch.
        self.above = tool_offset(self.above, shift, 0.0, 0.0)
        arm.move_linear(self.above, float(p["speed_mm_s"]), arm_accel_mm_s2(self.settings))
        self.phase = "align"
        return Status.RUNNING

    def _aligned(self) -> Status:
        """Down into the slot once centred over it."""
        arm = self.robot.arm
        if arm.is_moving():
            self.feedback_message = "centring the card over the slot"
            return Status.RUNNING
        self.target = self.above._replace(z_mm=self.above.z_mm - float(self.params["depth_mm"]))
        arm.move_linear(self.target, float(self.params["speed_mm_s"]), arm_accel_mm_s2(self.settings))
        self.phase = "insert"
        return Status.RUNNING

    def _inserted(self) -> Status:
        """SUCCESS at depth; FAILURE when the imprint slides (a jam) or the arm stops short."""
        p, arm = self.params, self.robot.arm
        image = self.sense.fresh()
        if image is not None:
            slide = self.slide.update(image)
            if slide >= float(p["slide_px"]):
                arm.stop()
                return self.fail(self._jam(slide))
        inserted = f"inserting: {self.above.z_mm - arm.tcp_pose().z_mm:.1f} mm"
        short = "the arm stopped short in the slot"
        if (status := arm_short_or_moving(self, self.target, inserted, short)) is not None:
            return status
        self.feedback_message = f"card inserted {p['depth_mm']:.0f} mm into the slot"
        return Status.SUCCESS

    def _jam(self, slide_px: float) -> str:
        """Why the card jammed: how deep, how far it slid, and how far off the slot it was."""
        p = self.params
        depth = self.above.z_mm - self.robot.arm.tcp_pose().z_mm
        mm_per_px = self.mm_per_px
        off = ""
        if self.offset_mm is not None:
            left = abs(self.offset_mm) - float(p["max_shift_mm"])
            off = (
                f"; by the tactile image its centre was {abs(self.offset_mm):.1f} mm off the slot's "
                f"centre, {max(0.0, left):.1f} mm after the arm's correction "
                f"(clearance +-{p['clearance_mm']:.1f} mm)"
            )
        return (f"the card jammed on the slot's edge {depth:.1f} mm down: it slid "
                f"{slide_px * mm_per_px:.1f} mm in the grasp{off}")

    def on_halted(self) -> None:
        self.robot.arm.stop()
