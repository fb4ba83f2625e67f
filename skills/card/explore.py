"""The ``explore_push`` skill: the tactile exploration that pushes the grasp along the card until
its contact edge reaches a target on the gel (paper, Fig. 6)."""

from __future__ import annotations

from typing import Any

from py_trees import common

from bt_gripper.control.card import ExplorationSearch
from bt_gripper.engine.registry import register
from bt_gripper.engine.skill import Skill
from bt_gripper.engine.spec import REQUIRED, Field, Manifest, Port

from .._motion import arm_accel_mm_s2, arm_short_or_moving, tool_offset
from ._common import (
    CALIBRATION,
    CARD_WARM_UP,
    EDGES,
    REFERENCE,
    CardSense,
    GripperStill,
    calibration_of,
    holding,
    mm_per_px,
    need_reference,
)

Status = common.Status
BORDER_PX = 6
"""An edge read this close to the image's border lies beyond the view (the digits go on)."""


@register
class ExplorePush(Skill):
    """Tactile exploration (paper, Fig. 6): grasp, read the contact edge, release, push; repeat.

    Each round closes the gripper on the card standing on the table, reads the contact edge of
    the digits on a frame taken after the grip settled (``axis: x``: the last digit's edge,
    ``right``; ``axis: y``: the digits' upper edge, which after ``rotate_card`` shows as their
    ``left`` extent; ``edge`` overrides), and compares it with ``target_px``. If it is farther
    than ``tolerance_px``, the gripper opens to ``release_mm`` and the arm moves along the
    tool's x by 8, 4 or 2 mm, chosen from the remaining distance by a closed-loop search
    (:class:`~bt_gripper.control.card.ExplorationSearch`: an edge at the image's border lies
    beyond the view, so the push is the largest; after an overshoot the push is halved); the
    sliding fingers move the grasp along the card. With ``card.calibration`` on the blackboard
    (``calibrate_gel``) the target is moved to the gel as it is mounted and the distance read at
    the measured mm per pixel.
    ``image_sign`` is +1 when a tool move along +x moves the imprint toward smaller image x.
    Writes ``card.edge_px`` at every reading.

    Returns RUNNING while exploring; SUCCESS holding the card once the edge is within
    ``tolerance_px`` of the target; FAILURE when the gel sees no digits, the card is lost, or
    ``max_steps`` pushes did not bring the edge there. Halting stops the arm and the gripper.
    """

    WARM_UP = CARD_WARM_UP

    MANIFEST = Manifest(
        "explore_push",
        "grasp, read the contact edge, release, push by 2/4/8 mm; repeat until the edge reaches the target",
        params={
            "axis": Field(
                "string",
                "the card's edge explored: x (long edge) or y (short edge)",
                default=REQUIRED,
                choices=("x", "y"),
            ),
            "target_px": Field(
                "number",
                "image position the contact edge must reach",
                unit="px",
                default=REQUIRED,
                minimum=0,
                maximum=2000,
            ),
            "max_steps": Field("integer", "pushes allowed", default=12, minimum=0, maximum=100),
            "tolerance_px": Field(
                "number",
                "the edge has reached the target this close",
                unit="px",
                default=16.0,
                exclusive_minimum=0,
                maximum=500,
            ),
            "edge": Field(
                "string",
                "which extent of the digits' edges is read (null: by axis)",
                default=None,
                nullable=True,
                choices=EDGES,
            ),
            "release_mm": Field(
                "number",
                "opening while pushing",
                unit="mm",
                default=3.0,
                exclusive_minimum=0,
                maximum=68,
                limit="gripper.width_mm",
            ),
            "push_speed_mm_s": Field(
                "number",
                "arm speed of a push",
                unit="mm/s",
                default=20.0,
                exclusive_minimum=0,
                maximum=250,
                limit="arm.max_speed_mm_s",
            ),
            "grip_speed_mm_s": Field(
                "number",
                "gripper speed",
                unit="mm/s",
                default=20.0,
                exclusive_minimum=0,
                maximum=400,
                limit="gripper.max_speed_mm_s",
            ),
            "settle_frames": Field(
                "integer", "new frames to wait after the grip settles", default=2, minimum=1, maximum=25
            ),
            "image_sign": Field(
                "integer",
                "+1: a tool move along +x moves the imprint to smaller image x",
                default=1,
                choices=(-1, 1),
            ),
        },
        inputs={"reference": REFERENCE, "calibration": CALIBRATION},
        outputs={"edge_px": Port("card.edge_px", "the contact edge's image position at the last reading")},
    )

    def on_start(self) -> Status | None:
        missing = need_reference(self)
        if missing is not None:
            return missing
        self.sense = CardSense(self.robot.tactile, self.read("reference"), self.settings.tactile)
        self.calibration = calibration_of(self)
        self.mm_per_px = mm_per_px(self, self.calibration)
        self.edge = self.params["edge"] or ("right" if self.params["axis"] == "x" else "left")
        self.pushes = 0
        self.steps_mm: list[float] = []
        self.search = ExplorationSearch(float(self.params["tolerance_px"]) * self.mm_per_px)
        self._grasp()
        return None

    def on_running(self) -> Status:
        """One round: grasp, read the edge, release, push (each step below says when it is done)."""
        grip = self.robot.gripper.state()
        if self.phase == "grasp":
            waiting = self._grasped(grip)
            if waiting is not None:
                return waiting
        if self.phase == "read":
            return self._read_edge()
        if self.phase == "release":
            return self._released(grip)
        return self._pushed()

    def _grasp(self) -> None:
        self.phase = "grasp"
        self.frames = 0
        self.robot.gripper.move(0.0, float(self.params["grip_speed_mm_s"]))
        self.gripper = GripperStill(self)

    def _grasped(self, grip: Any) -> Status | None:
        """None once the gripper has closed on the card (the edge is read in the same tick);
        RUNNING while it closes, FAILURE if it closed on nothing."""
        if not self.gripper.still():
            self.feedback_message = f"closing on the card: {grip.width_mm:.1f} mm"
            return Status.RUNNING
        if not holding(grip):
            return self.fail(
                f"lost the card: the gripper closed to {grip.width_mm:.1f} mm on nothing "
                f"after {self.pushes} push(es)"
            )
        self.phase = "read"
        self.sense.fresh()  # the frame of this instant may predate the grip
        return None

    def _read_edge(self) -> Status:
        """The contact edge on a frame taken ``settle_frames`` new frames after the grip."""
        p = self.params
        image = self.sense.fresh()
        if image is None or self.frames + 1 < p["settle_frames"]:
            self.frames += image is not None
            self.feedback_message = "reading the contact edge"
            return Status.RUNNING
        edge = self.sense.edge_px(image, self.edge)
        if edge is None:
            return self.fail(f"no digits under the sensor: no contact edge to follow along {p['axis']}")
        self.write("edge_px", edge)
        size = image.shape[1] if self.edge in ("left", "right") else image.shape[0]
        beyond = edge <= BORDER_PX or edge >= size - 1 - BORDER_PX
        return self._decide(edge, self._target_px(image.shape[:2]), beyond)

    def _target_px(self, shape_px: tuple[int, int]) -> float:
        """``target_px``, moved to the gel as the calibration found it mounted (if it ran)."""
        target = float(self.params["target_px"])
        if self.calibration is None:
            return target
        return self.calibration.target_px(target, self.edge, shape_px)

    def _decide(self, edge: int, target_px: float, beyond_view: bool) -> Status:
        """SUCCESS at the target, FAILURE out of pushes, else release for the next push."""
        p = self.params
        remaining_px = float(edge) - target_px
        step = self.search.step_mm(remaining_px * self.mm_per_px, beyond_view=beyond_view)
        if step == 0.0:
            self.feedback_message = (
                f"{p['axis']}: edge at {edge} px, target {target_px:.0f} px, "
                f"after {self.pushes} push(es)"
            )
            return Status.SUCCESS
        if self.pushes >= p["max_steps"]:
            return self.fail(
                f"the {p['axis']} edge is at {edge} px after {self.pushes} pushes, "
                f"{abs(remaining_px):.0f} px from the target {target_px:.0f} px"
            )
        self.step_mm = step
        self.phase = "release"
        self.robot.gripper.move(float(p["release_mm"]), float(p["grip_speed_mm_s"]))
        self.gripper = GripperStill(self)
        self.feedback_message = f"edge at {edge} px: push {abs(step):.0f} mm"
        return Status.RUNNING

    def _released(self, grip: Any) -> Status:
        """Starts the push once the gripper has opened to ``release_mm``."""
        p = self.params
        if abs(grip.width_mm - float(p["release_mm"])) > 0.3:
            if self.gripper.still():
                return self.fail(f"the gripper stopped at {grip.width_mm:.1f} mm releasing the card")
            return Status.RUNNING
        pose = self.robot.arm.tcp_pose()
        self.target = tool_offset(pose, self.step_mm * float(p["image_sign"]), 0.0, 0.0)
        self.robot.arm.move_linear(self.target, float(p["push_speed_mm_s"]), arm_accel_mm_s2(self.settings))
        self.phase = "push"
        return Status.RUNNING

    def _pushed(self) -> Status:
        """Grasps again once the arm has made the push."""
        moving = f"pushing {abs(self.step_mm):.0f} mm along {self.params['axis']}"
        short = "the arm stopped short during a push"
        if (status := arm_short_or_moving(self, self.target, moving, short)) is not None:
            return status
        self.pushes += 1
        self.steps_mm.append(abs(self.step_mm))
        self._grasp()
        return Status.RUNNING

    def on_halted(self) -> None:
        self.robot.arm.stop()
        self.robot.gripper.stop()
