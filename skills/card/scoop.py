"""The ``scoop`` skill: the fingernail scoop that turns a flat card up between the fingers."""

from __future__ import annotations

from typing import Any

from py_trees import common

from bt_gripper.control.card import scoop_outcome
from bt_gripper.engine.registry import register
from bt_gripper.engine.skill import Skill
from bt_gripper.engine.spec import Field, Manifest, Port

from .._motion import ARRIVED_MM, arm_accel_mm_s2, distance_mm, hold_fingers
from ._common import REFERENCE, GripperStill, holding

Status = common.Status


@register
class Scoop(Skill):
    """Fingernail scoop of a card lying on the table (the paper's Fig. 4 manoeuvre).

    First the GelSight (left) finger's servo turns to ``angle_deg`` (the angle theta of its push
    to the table in eqs. 7 to 10) and stays there; then the arm lowers the open gripper until
    the nail's tip is ``nail_mm`` over the table (the contact height d on the card's edge), and
    the WSG closes at ``speed_mm_s``: the jaws centre the card, the nail pushes its edge and, if
    the moment M_all is positive, the card turns up against the gel until it stands between
    the fingers. Writes ``card.grasped``.

    Returns RUNNING while turning the finger, lowering and closing; SUCCESS when the gripper
    comes to rest holding something no wider than ``max_card_mm``; FAILURE when the jaws
    close on nothing (no card under the nail), stall on a card that stayed flat, or when the
    GelSight finger moves during the scoop. Halting stops the arm and the gripper and holds the
    fingers.
    """

    MANIFEST = Manifest(
        "scoop",
        "fingernail scoop of a thin flat object lying on the table",
        params={
            "nail_mm": Field(
                "number",
                "height of the nail's tip over the table while it pushes (d)",
                unit="mm",
                default=0.5,
                minimum=0,
                maximum=5,
            ),
            "angle_deg": Field(
                "number",
                "GelSight finger's servo angle: its push's angle to the table (theta)",
                unit="deg",
                default=20.0,
                minimum=0,
                maximum=45,
                limit="fingers.angle_deg",
            ),
            "speed_mm_s": Field(
                "number",
                "closing speed of the jaws",
                unit="mm/s",
                default=15.0,
                exclusive_minimum=0,
                maximum=100,
                limit="gripper.max_speed_mm_s",
            ),
            "descend_speed_mm_s": Field(
                "number",
                "speed of the last descent to the table",
                unit="mm/s",
                default=20.0,
                exclusive_minimum=0,
                maximum=200,
                limit="arm.max_speed_mm_s",
            ),
            "max_card_mm": Field(
                "number",
                "a grip this narrow holds the turned-up card",
                unit="mm",
                default=3.0,
                exclusive_minimum=0,
                maximum=20,
            ),
        },
        inputs={"reference": REFERENCE},
        outputs={"grasped": Port("card.grasped", "true once the card stands between the fingers")},
        settings={
            "table_z_mm": Field(
                "number", "table plane in the arm's base frame (measured once on hardware)",
                unit="mm", default=0.0, minimum=-1000, maximum=1000,
            ),
            "nail_tip_below_tcp_mm": Field(
                "number", "how far the fingernail's tip reaches below the TCP",
                unit="mm", default=1.5, minimum=-50, maximum=50,
            ),
        },
    )

    def on_start(self) -> Status | None:
        scoop = self.settings.skills.scoop
        table, below = float(scoop.table_z_mm), float(scoop.nail_tip_below_tcp_mm)
        pose = self.robot.arm.tcp_pose()
        self.target = pose._replace(z_mm=table + float(self.params["nail_mm"]) + below)
        self.phase = "tilt"
        self.finger: tuple[float, float] | None = None
        self.gripper = GripperStill(self)
        self.robot.fingers.set_targets(left_deg=float(self.params["angle_deg"]))
        self.write("grasped", False)
        return None

    def on_running(self) -> Status:
        state = self.robot.fingers.state()
        if self.phase == "tilt" and not self._tilted(state):
            return Status.RUNNING
        moved = self._finger_moved(state)
        if moved is not None:
            return moved
        if self.phase == "descend":
            return self._descending()
        return self._closing()

    def _tilted(self, state: Any) -> bool:
        """Whether the GelSight finger stands at its angle (then the nail goes down)."""
        if self.robot.fingers.is_moving():
            self.feedback_message = f"turning the GelSight finger to {self.params['angle_deg']:.0f} deg"
            return False
        self.finger = (state.left_mm, state.left_deg)
        self.phase = "descend"
        self.robot.arm.move_linear(
            self.target, float(self.params["descend_speed_mm_s"]), arm_accel_mm_s2(self.settings)
        )
        return True

    def _finger_moved(self, state: Any) -> Status | None:
        """FAILURE once the GelSight finger has moved since the tilt, else None."""
        assert self.finger is not None
        moved_mm, moved_deg = abs(state.left_mm - self.finger[0]), abs(state.left_deg - self.finger[1])
        if moved_mm <= 0.2 and moved_deg <= 1.0:
            return None
        self.robot.arm.stop()
        return self._fail(
            f"the GelSight finger moved during the scoop ({moved_mm:.1f} mm, {moved_deg:.1f} deg): "
            "the card slides away; it must stay still while the nail pushes"
        )

    def _descending(self) -> Status:
        arm = self.robot.arm
        if arm.is_moving():
            self.feedback_message = f"lowering the nail to {self.params['nail_mm']:.1f} mm over the table"
            return Status.RUNNING
        off = distance_mm(arm.tcp_pose(), self.target)
        if off > ARRIVED_MM:
            return self.fail(f"the arm stopped {off:.1f} mm short of the table")
        self.phase = "close"
        self.robot.gripper.move(0.0, float(self.params["speed_mm_s"]))
        return Status.RUNNING

    def _closing(self) -> Status:
        grip = self.robot.gripper.state()
        outcome = scoop_outcome(grip.width_mm, holding(grip), self.gripper.still(),
                                float(self.params["max_card_mm"]))
        if outcome == "held":
            # The gripper's force is the evidence: the back of a card is flat and may show
            # little on the gel, which the side detection then reads as "back".
            self.write("grasped", True)
            self.feedback_message = f"card scooped: standing between the fingers ({grip.width_mm:.1f} mm)"
            return Status.SUCCESS
        if outcome == "empty":
            return self._fail(
                f"no card under the nail: the jaws closed to {grip.width_mm:.1f} mm without meeting one"
            )
        if outcome == "flat":
            return self._fail(
                f"the card did not turn up: the jaws stopped at {grip.width_mm:.1f} mm with it flat between "
                "them (the nail's push gives no positive moment M_all)"
            )
        self.feedback_message = f"closing: {grip.width_mm:.1f} mm"
        return Status.RUNNING

    def _fail(self, why: str) -> Status:
        self.robot.gripper.stop()
        return self.fail(why)

    def on_halted(self) -> None:
        self.robot.arm.stop()
        self.robot.gripper.stop()
        hold_fingers(self.robot.fingers)
