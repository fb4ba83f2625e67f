"""Card skills (paper, section IV-B and V-B): ``scoop``, ``detect_card_side``, ``flip``,
``explore_push``, ``rotate_card`` and ``insert_card``.

They use only the device interfaces and the card perception (:mod:`bt_gripper.perception.card`),
so they run on the real cell as on the simulated one. Conventions: the GelSight finger is the
left one, the nail the right one; the gel's image x runs along the tool's x, its image y along
the tool's z (toward the fingertips).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from py_trees import common

from bt_gripper.engine.registry import REQUIRED, Manifest, Param, Port, register
from bt_gripper.engine.skill import Skill
from drivers.base import GraspState, Pose

from ._motion import (
    ARRIVED_MM,
    arm_accel_mm_s2,
    distance_mm,
    hold_fingers,
    resolve_pose,
    skill_settings,
    tool_offset,
)
from ._tactile import is_dark, reference_image

Status = common.Status
STEPS_MM = (8.0, 4.0, 2.0)
"""The paper's exploration steps (Fig. 6): s_x, s_y in {2, 4, 8} mm."""
HOLDING = (GraspState.HOLDING, GraspState.GRASPING)
TURN_STEP_DEG = 30.0  # the flip's wrist turn is made of steps this large
STILL_S = 0.25  # the gripper counts as stopped when its width has not changed for this long
SLIDE_JITTER_PX = 0.5  # frame-to-frame imprint shifts below this are noise, not a slide
EDGES = ("left", "right", "top", "bottom")
REFERENCE = Port("tactile.reference", "no-contact reference image (capture_reference)")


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


#: what _CardSense imports when a card skill starts (SciPy's FFT for the digits' relief)
CARD_WARM_UP = ("bt_gripper.perception.card",)


class _CardSense:
    """The card seen on new GelSight frames against the reference."""

    def __init__(self, tactile: Any, reference: np.ndarray, config: dict[str, Any]) -> None:
        from bt_gripper.perception.card import CardDetector
        from bt_gripper.perception.config import TactileConfig
        from bt_gripper.perception.reference import Reference
        from bt_gripper.tactile_files import contact_detector

        params = TactileConfig.from_config(config)
        self.reference = Reference(reference_image(reference), 1)
        self.tactile = tactile
        self.cards = CardDetector(self.reference, params.card)
        # The configured method, as the singulation skills measure it (depth loads its table).
        self.contact = contact_detector(self.reference, params.contact, mm_per_px=float(tactile.mm_per_px))
        self.last_frame = -1

    def fresh(self) -> np.ndarray | None:
        """The image of a frame not seen before (dark start-up frames skipped), or None."""
        frame = self.tactile.latest()
        if frame.frame_number == self.last_frame:
            return None
        self.last_frame = frame.frame_number
        return None if is_dark(frame.image) else frame.image

    def touching(self, image: np.ndarray, contact_px: float) -> bool:
        return self.contact.measure(image).area_px >= contact_px

    def edge_px(self, image: np.ndarray, edge: str) -> int | None:
        found = self.cards.edges(image)
        return getattr(found, f"{edge}_px")

    def shift_px(self, before: np.ndarray, after: np.ndarray) -> float:
        from bt_gripper.perception.card import contact_shift_px

        dx, dy = contact_shift_px(before, after, self.reference)
        return math.hypot(dx, dy)


def _need_reference(skill: Skill) -> Status | None:
    if not skill.has("reference"):
        return skill.fail(
            f"no tactile reference on the blackboard ('{skill.input_key('reference')}'): "
            "run capture_reference first"
        )
    return None


class _SlideTracking:
    """For the skills that watch the held card slide in the grasp (``sense``, ``before``,
    ``slid_px`` set by the skill when it starts watching)."""

    sense: _CardSense
    before: np.ndarray
    slid_px: float

    def _slide(self, image: np.ndarray) -> float:
        """How far the imprint has slid since ``self.before`` was taken, px: summed from frame to
        frame (a card sliding along its number line repeats every digit, which would alias one
        long comparison), ignoring sub-pixel jitter."""
        step = self.sense.shift_px(self.before, image)
        self.before = image
        if step >= SLIDE_JITTER_PX:
            self.slid_px += step
        return self.slid_px


class _Gripper:
    """Tracks when the gripper's width stopped changing, on the readings' own timestamps.

    Only fresh readings that span ``STILL_S`` without motion make the gripper still: a gripper
    that stopped answering (its reading's timestamp does not advance) is never taken for a
    stopped one; its readings turn stale and the safety layer raises a device fault instead.
    """

    def __init__(self, skill: Skill) -> None:
        self.skill = skill
        self.last = math.nan
        self.since = math.nan

    def still(self) -> bool:
        state = self.skill.robot.gripper.state()
        if math.isnan(self.last) or abs(state.width_mm - self.last) > 0.01:
            self.last, self.since = state.width_mm, state.timestamp_s
        return state.timestamp_s - self.since >= STILL_S


def _holding(state: Any) -> bool:
    return state.force_n > 0.0 or state.grasp_state in HOLDING


# --------------------------------------------------------------------------- scoop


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
            "nail_mm": Param(
                "number",
                "height of the nail's tip over the table while it pushes (d)",
                unit="mm",
                default=0.5,
                minimum=0,
                maximum=5,
            ),
            "angle_deg": Param(
                "number",
                "GelSight finger's servo angle: its push's angle to the table (theta)",
                unit="deg",
                default=20.0,
                minimum=0,
                maximum=45,
            ),
            "speed_mm_s": Param(
                "number",
                "closing speed of the jaws",
                unit="mm/s",
                default=15.0,
                exclusive_minimum=0,
                maximum=100,
            ),
            "descend_speed_mm_s": Param(
                "number",
                "speed of the last descent to the table",
                unit="mm/s",
                default=20.0,
                exclusive_minimum=0,
                maximum=200,
            ),
            "max_card_mm": Param(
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
            "table_z_mm": Param(
                "number", "table plane in the arm's base frame (measured once on hardware)",
                unit="mm", default=0.0, minimum=-1000, maximum=1000,
            ),
            "nail_tip_below_tcp_mm": Param(
                "number", "how far the fingernail's tip reaches below the TCP",
                unit="mm", default=1.5, minimum=-50, maximum=50,
            ),
        },
    )

    def on_start(self) -> Status | None:
        settings = skill_settings(self.config, "scoop")
        table = float(settings.get("table_z_mm", 0.0))
        below = float(settings.get("nail_tip_below_tcp_mm", 1.5))
        pose = self.robot.arm.tcp_pose()
        self.target = pose._replace(z_mm=table + float(self.params["nail_mm"]) + below)
        self.phase = "tilt"
        self.finger: tuple[float, float] | None = None
        self.gripper = _Gripper(self)
        self.robot.fingers.set_targets(left_deg=float(self.params["angle_deg"]))
        self.write("grasped", False)
        return None

    def _fail(self, why: str) -> Status:
        self.robot.gripper.stop()
        return self.fail(why)

    def on_running(self) -> Status:
        fingers = self.robot.fingers
        state = fingers.state()
        if self.phase == "tilt":
            if fingers.is_moving():
                self.feedback_message = f"turning the GelSight finger to {self.params['angle_deg']:.0f} deg"
                return Status.RUNNING
            self.finger = (state.left_mm, state.left_deg)
            self.phase = "descend"
            self.robot.arm.move_linear(
                self.target, float(self.params["descend_speed_mm_s"]), arm_accel_mm_s2(self.config)
            )
        assert self.finger is not None
        moved_mm, moved_deg = abs(state.left_mm - self.finger[0]), abs(state.left_deg - self.finger[1])
        if moved_mm > 0.2 or moved_deg > 1.0:
            self.robot.arm.stop()
            return self._fail(
                f"the GelSight finger moved during the scoop ({moved_mm:.1f} mm, {moved_deg:.1f} deg): "
                "the card slides away; it must stay still while the nail pushes"
            )
        if self.phase == "descend":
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
        grip = self.robot.gripper.state()
        still = self.gripper.still()
        if grip.width_mm <= float(self.params["max_card_mm"]) and _holding(grip) and still:
            # The gripper's force is the evidence: the back of a card is flat and may show
            # little on the gel, which the side detection then reads as "back".
            self.write("grasped", True)
            self.feedback_message = f"card scooped: standing between the fingers ({grip.width_mm:.1f} mm)"
            return Status.SUCCESS
        if still and not _holding(grip) and grip.width_mm <= float(self.params["max_card_mm"]):
            return self._fail(
                f"no card under the nail: the jaws closed to {grip.width_mm:.1f} mm without meeting one"
            )
        if still and grip.width_mm > float(self.params["max_card_mm"]):
            return self._fail(
                f"the card did not turn up: the jaws stopped at {grip.width_mm:.1f} mm with it flat between "
                "them (the nail's push gives no positive moment M_all)"
            )
        self.feedback_message = f"closing: {grip.width_mm:.1f} mm"
        return Status.RUNNING

    def on_halted(self) -> None:
        self.robot.arm.stop()
        self.robot.gripper.stop()
        hold_fingers(self.robot.fingers)


# --------------------------------------------------------------------------- detect_card_side


@register
class DetectCardSide(Skill):
    """Tells from the tactile image which face of the held card touches the gel.

    Over ``frames`` new frames, each judged by the digit perception
    (:meth:`~bt_gripper.perception.card.CardDetector.digits`: raised characters in contact).
    Without digits the face at the gel is the back (a flat contact, or hardly any: the paper
    reads the absence of the digits' feedback as the back). Writes ``card.side``: ``digits``
    or ``back``, the majority of the frames.

    Returns RUNNING until the frames are in; SUCCESS with the side; FAILURE when the gripper
    holds nothing. Halting has no motion to stop.
    """

    WARM_UP = CARD_WARM_UP

    MANIFEST = Manifest(
        "detect_card_side",
        "tells from the tactile image whether the embossed digits face the sensor",
        params={"frames": Param("integer", "new frames to judge", default=3, minimum=1, maximum=25)},
        inputs={"reference": REFERENCE},
        outputs={"side": Port("card.side", "digits or back")},
    )

    def on_start(self) -> Status | None:
        missing = _need_reference(self)
        if missing is not None:
            return missing
        grip = self.robot.gripper.state()
        if not _holding(grip):
            return self.fail(f"no card in the grasp: the gripper holds nothing at {grip.width_mm:.1f} mm")
        self.sense = _CardSense(self.robot.tactile, self.read("reference"), self.config)
        self.sense.fresh()  # the frame of this instant may predate the grip: judge newer ones
        self.votes: list[str] = []
        return None

    def on_running(self) -> Status:
        image = self.sense.fresh()
        if image is not None:
            present = self.sense.cards.digits(image).present
            self.votes.append("digits" if present else "back")
        if len(self.votes) < self.params["frames"]:
            self.feedback_message = f"{len(self.votes)}/{self.params['frames']} frames"
            return Status.RUNNING
        side = max(("digits", "back"), key=self.votes.count)
        self.write("side", side)
        self.feedback_message = (
            f"the {side} face the sensor ({self.votes.count(side)}/{len(self.votes)} frames)"
        )
        return Status.SUCCESS


# --------------------------------------------------------------------------- flip


@register
class Flip(Skill):
    """Turns the held card over, so that its other face touches the gel.

    The card stands on the table between the fingers: the gripper opens to ``open_mm`` (it
    leans on the fingers and stays standing), the wrist turns by 180 degrees about the tool's z
    axis (the fingers go round the card, the gel comes to its other face), and the gripper
    closes on it again.

    Returns RUNNING while opening, turning and closing; SUCCESS once it holds the card again;
    FAILURE if the gripper closes on nothing or the arm stops short. Halting stops the arm and
    the gripper.
    """

    MANIFEST = Manifest(
        "flip",
        "in-hand reorientation that turns the held card over",
        params={
            "open_mm": Param(
                "number",
                "opening while the wrist turns",
                unit="mm",
                default=3.0,
                exclusive_minimum=0,
                maximum=68,
            ),
            "turn_speed_deg_s": Param(
                "number",
                "wrist speed (as TCP speed, 1 deg = 1 mm)",
                unit="mm/s",
                default=120.0,
                exclusive_minimum=0,
                maximum=250,
            ),
            "speed_mm_s": Param(
                "number", "gripper speed", unit="mm/s", default=20.0, exclusive_minimum=0, maximum=400
            ),
        },
    )

    def on_start(self) -> Status | None:
        self.phase = "open"
        self.robot.gripper.move(float(self.params["open_mm"]), float(self.params["speed_mm_s"]))
        self.gripper = _Gripper(self)
        return None

    def on_running(self) -> Status:
        grip = self.robot.gripper.state()
        arm = self.robot.arm
        if self.phase == "open":
            if abs(grip.width_mm - float(self.params["open_mm"])) > 0.3:
                if self.gripper.still():
                    return self.fail(f"the gripper stopped at {grip.width_mm:.1f} mm opening for the flip")
                self.feedback_message = f"opening: {grip.width_mm:.1f} mm"
                return Status.RUNNING
            self.start = arm.tcp_pose()
            self.turned = 0
            self._next_turn()
            self.phase = "turn"
            return Status.RUNNING
        if self.phase == "turn":
            if arm.is_moving():
                self.feedback_message = (
                    f"turning the wrist about the card: {self.turned * TURN_STEP_DEG:.0f} deg"
                )
                return Status.RUNNING
            if distance_mm(arm.tcp_pose(), self.target) > ARRIVED_MM:
                return self.fail("the arm stopped short while turning the wrist")
            if self.turned * TURN_STEP_DEG < 180.0 - 1e-6:
                self._next_turn()
                return Status.RUNNING
            self.phase = "close"
            self.robot.gripper.move(0.0, float(self.params["speed_mm_s"]))
            self.gripper = _Gripper(self)
            return Status.RUNNING
        if _holding(grip) and self.gripper.still():
            self.feedback_message = f"holding the card's other face ({grip.width_mm:.1f} mm)"
            return Status.SUCCESS
        if self.gripper.still():
            return self.fail(
                f"lost the card in the flip: the gripper closed to {grip.width_mm:.1f} mm on nothing"
            )
        self.feedback_message = f"closing: {grip.width_mm:.1f} mm"
        return Status.RUNNING

    def _next_turn(self) -> None:
        # In steps, so that an arm interpolating its orientation's rotation vector (rather than
        # turning about the tool's axis) keeps the tool pointing down on the way.
        self.turned += 1
        self.target = _turned(self.start, self.turned * TURN_STEP_DEG)
        self.robot.arm.move_linear(
            self.target, float(self.params["turn_speed_deg_s"]), arm_accel_mm_s2(self.config)
        )

    def on_halted(self) -> None:
        self.robot.arm.stop()
        self.robot.gripper.stop()


def _turned(pose: Pose, yaw_deg: float) -> Pose:
    """``pose`` turned by ``yaw_deg`` about its own z axis (the TCP stays)."""
    from scipy.spatial.transform import Rotation  # slow to import: only when a skill runs

    rot = Rotation.from_rotvec(np.radians([pose.rx_deg, pose.ry_deg, pose.rz_deg]))
    out = (rot * Rotation.from_euler("z", yaw_deg, degrees=True)).as_rotvec(degrees=True)
    return pose._replace(rx_deg=float(out[0]), ry_deg=float(out[1]), rz_deg=float(out[2]))


# --------------------------------------------------------------------------- explore_push


@register
class ExplorePush(Skill):
    """Tactile exploration (paper, Fig. 6): grasp, read the contact edge, release, push; repeat.

    Each round closes the gripper on the card standing on the table, reads the contact edge of
    the digits on a frame taken after the grip settled (``axis: x``: the last digit's edge,
    ``right``; ``axis: y``: the digits' upper edge, which after ``rotate_card`` shows as their
    ``left`` extent; ``edge`` overrides), and compares it with ``target_px``. If it is farther
    than ``tolerance_px``, the gripper opens to ``release_mm`` and the arm moves along the
    tool's x by 8, 4 or 2 mm, chosen from the remaining distance
    (:func:`exploration_step_mm`); the sliding fingers move the grasp along the card.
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
            "axis": Param(
                "string",
                "the card's edge explored: x (long edge) or y (short edge)",
                default=REQUIRED,
                choices=("x", "y"),
            ),
            "target_px": Param(
                "number",
                "image position the contact edge must reach",
                unit="px",
                default=REQUIRED,
                minimum=0,
                maximum=2000,
            ),
            "max_steps": Param("integer", "pushes allowed", default=12, minimum=0, maximum=100),
            "tolerance_px": Param(
                "number",
                "the edge has reached the target this close",
                unit="px",
                default=16.0,
                exclusive_minimum=0,
                maximum=500,
            ),
            "edge": Param(
                "string",
                "which extent of the digits' edges is read (null: by axis)",
                default=None,
                nullable=True,
                choices=EDGES,
            ),
            "release_mm": Param(
                "number", "opening while pushing", unit="mm", default=3.0, exclusive_minimum=0, maximum=68
            ),
            "push_speed_mm_s": Param(
                "number", "arm speed of a push", unit="mm/s", default=20.0, exclusive_minimum=0, maximum=250
            ),
            "grip_speed_mm_s": Param(
                "number", "gripper speed", unit="mm/s", default=20.0, exclusive_minimum=0, maximum=400
            ),
            "settle_frames": Param(
                "integer", "new frames to wait after the grip settles", default=2, minimum=1, maximum=25
            ),
            "image_sign": Param(
                "integer",
                "+1: a tool move along +x moves the imprint to smaller image x",
                default=1,
                choices=(-1, 1),
            ),
        },
        inputs={"reference": REFERENCE},
        outputs={"edge_px": Port("card.edge_px", "the contact edge's image position at the last reading")},
    )

    def on_start(self) -> Status | None:
        missing = _need_reference(self)
        if missing is not None:
            return missing
        self.sense = _CardSense(self.robot.tactile, self.read("reference"), self.config)
        self.mm_per_px = float(self.robot.tactile.mm_per_px)
        self.edge = self.params["edge"] or ("right" if self.params["axis"] == "x" else "left")
        self.pushes = 0
        self.steps_mm: list[float] = []
        self._grasp()
        return None

    def _grasp(self) -> None:
        self.phase = "grasp"
        self.frames = 0
        self.robot.gripper.move(0.0, float(self.params["grip_speed_mm_s"]))
        self.gripper = _Gripper(self)

    def on_running(self) -> Status:
        p = self.params
        grip = self.robot.gripper.state()
        if self.phase == "grasp":
            if not self.gripper.still():
                self.feedback_message = f"closing on the card: {grip.width_mm:.1f} mm"
                return Status.RUNNING
            if not _holding(grip):
                return self.fail(
                    f"lost the card: the gripper closed to {grip.width_mm:.1f} mm on nothing "
                    f"after {self.pushes} push(es)"
                )
            self.phase = "read"
            self.sense.fresh()
        if self.phase == "read":
            image = self.sense.fresh()
            if image is None or self.frames + 1 < p["settle_frames"]:
                self.frames += image is not None
                self.feedback_message = "reading the contact edge"
                return Status.RUNNING
            edge = self.sense.edge_px(image, self.edge)
            if edge is None:
                return self.fail(f"no digits under the sensor: no contact edge to follow along {p['axis']}")
            self.write("edge_px", edge)
            remaining_px = float(edge) - float(p["target_px"])
            step = exploration_step_mm(
                remaining_px * self.mm_per_px, float(p["tolerance_px"]) * self.mm_per_px
            )
            if step == 0.0:
                self.feedback_message = (
                    f"{p['axis']}: edge at {edge} px, target {p['target_px']:.0f} px, "
                    f"after {self.pushes} push(es)"
                )
                return Status.SUCCESS
            if self.pushes >= p["max_steps"]:
                return self.fail(
                    f"the {p['axis']} edge is at {edge} px after {self.pushes} pushes, "
                    f"{abs(remaining_px):.0f} px from the target {p['target_px']:.0f} px"
                )
            self.step_mm = step
            self.phase = "release"
            self.robot.gripper.move(float(p["release_mm"]), float(p["grip_speed_mm_s"]))
            self.gripper = _Gripper(self)
            self.feedback_message = f"edge at {edge} px: push {abs(step):.0f} mm"
            return Status.RUNNING
        if self.phase == "release":
            if abs(grip.width_mm - float(p["release_mm"])) > 0.3:
                if self.gripper.still():
                    return self.fail(f"the gripper stopped at {grip.width_mm:.1f} mm releasing the card")
                return Status.RUNNING
            pose = self.robot.arm.tcp_pose()
            self.target = tool_offset(pose, self.step_mm * float(p["image_sign"]), 0.0, 0.0)
            self.robot.arm.move_linear(self.target, float(p["push_speed_mm_s"]), arm_accel_mm_s2(self.config))
            self.phase = "push"
            return Status.RUNNING
        arm = self.robot.arm
        if arm.is_moving():
            self.feedback_message = f"pushing {abs(self.step_mm):.0f} mm along {p['axis']}"
            return Status.RUNNING
        if distance_mm(arm.tcp_pose(), self.target) > ARRIVED_MM:
            return self.fail("the arm stopped short during a push")
        self.pushes += 1
        self.steps_mm.append(abs(self.step_mm))
        self._grasp()
        return Status.RUNNING

    def on_halted(self) -> None:
        self.robot.arm.stop()
        self.robot.gripper.stop()


# --------------------------------------------------------------------------- rotate_card


@register
class RotateCard(_SlideTracking, Skill):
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
            "lift_mm": Param(
                "number", "lift before the swing", unit="mm", default=70.0, exclusive_minimum=0, maximum=300
            ),
            "open_mm": Param(
                "number",
                "opening that lets the card pivot while pinned",
                unit="mm",
                default=1.5,
                exclusive_minimum=0,
                maximum=68,
            ),
            "settle_s": Param("number", "time for the swing", unit="s", default=0.6, minimum=0, maximum=10),
            "lower_speed_mm_s": Param(
                "number",
                "speed of the descent to the table",
                unit="mm/s",
                default=5.0,
                exclusive_minimum=0,
                maximum=100,
            ),
            "slide_px": Param(
                "number",
                "imprint slide that shows the table contact",
                unit="px",
                default=4.0,
                exclusive_minimum=0,
                maximum=100,
            ),
            "contact_px": Param(
                "number", "contact area that shows the card on the gel", unit="px", default=300, minimum=1
            ),
            "speed_mm_s": Param(
                "number", "lift speed", unit="mm/s", default=40.0, exclusive_minimum=0, maximum=250
            ),
        },
        inputs={"reference": REFERENCE},
    )

    def on_start(self) -> Status | None:
        missing = _need_reference(self)
        if missing is not None:
            return missing
        self.sense = _CardSense(self.robot.tactile, self.read("reference"), self.config)
        pose = self.robot.arm.tcp_pose()
        self.start_z = pose.z_mm
        self.target = pose._replace(z_mm=pose.z_mm + float(self.params["lift_mm"]))
        self.robot.arm.move_linear(
            self.target, float(self.params["speed_mm_s"]), arm_accel_mm_s2(self.config)
        )
        self.phase = "lift"
        return None

    def _lost(self, image: np.ndarray | None) -> bool:
        return image is not None and not self.sense.touching(image, float(self.params["contact_px"]))

    def on_running(self) -> Status:
        p = self.params
        arm, gripper = self.robot.arm, self.robot.gripper
        image = self.sense.fresh() if self.phase in ("swing", "lower") else None
        if self.phase == "lift":
            if arm.is_moving():
                self.feedback_message = "lifting the card"
                return Status.RUNNING
            gripper.move(float(p["open_mm"]), 10.0)
            self.phase, self.since = "swing", self.now()
            return Status.RUNNING
        if self.phase == "swing":
            if self.now() - self.since < float(p["settle_s"]):
                self.feedback_message = "letting the card swing about the grasp point"
                return Status.RUNNING
            if self._lost(image):
                return self.fail("lost the card while it swung: the gel feels nothing")
            if image is None:
                return Status.RUNNING
            self.before, self.slid_px = image, 0.0
            # Back down to where the lift began: the card hangs longer now, so its short edge meets
            # the table before the arm gets there.
            self.target = arm.tcp_pose()._replace(z_mm=self.start_z)
            arm.move_linear(self.target, float(p["lower_speed_mm_s"]), arm_accel_mm_s2(self.config))
            self.phase = "lower"
            return Status.RUNNING
        if self.phase == "lower":
            if image is not None:
                if self._lost(image):
                    arm.stop()
                    return self.fail("lost the card while lowering it: it tipped over on landing")
                if self._slide(image) >= float(p["slide_px"]):
                    arm.stop()
                    gripper.move(0.0, 20.0)
                    self.gripper = _Gripper(self)
                    self.phase = "grip"
                    return Status.RUNNING
            if not arm.is_moving():
                return self.fail(
                    f"the card never met the table: lowered {p['lift_mm']:.0f} mm back to where "
                    "the lift began without its edge touching down"
                )
            self.feedback_message = "lowering the card onto its short edge"
            return Status.RUNNING
        grip = gripper.state()
        if not self.gripper.still() or arm.is_moving():
            return Status.RUNNING
        if not _holding(grip):
            return self.fail(f"lost the card: the gripper closed to {grip.width_mm:.1f} mm on nothing")
        self.feedback_message = "the card stands on its short edge"
        return Status.SUCCESS

    def on_halted(self) -> None:
        self.robot.arm.stop()
        self.robot.gripper.stop()


# --------------------------------------------------------------------------- insert_card


@register
class InsertCard(_SlideTracking, Skill):
    """Moves the held card into the reader's slot.

    Moves to ``pose`` (above the slot), then down by ``depth_mm`` at ``speed_mm_s``. If
    ``aligned_px`` is given, the imprint's ``edge`` there tells how far the card's centre is off
    the slot along the tool's x (``(edge - aligned_px)`` px); the descent makes up for it, by at
    most ``max_shift_mm`` (the exploration's half step of 1 mm: what its 2 mm steps cannot).
    A card that meets the slot's edge instead of the slot stops while the arm goes on: it
    slides in the grasp, which the gel shows as its imprint moving; past ``slide_px`` the arm
    stops, and the failure reports how far off the card was.

    Returns RUNNING while moving; SUCCESS at depth with the card still; FAILURE when the card
    jams (with how far it slid and, with ``aligned_px``, how far off it was), when
    ``card.side`` says the back faces the sensor, or when the arm stops short. Halting stops the
    arm.
    """

    WARM_UP = CARD_WARM_UP

    MANIFEST = Manifest(
        "insert_card",
        "moves the held card into the reader slot",
        params={
            "pose": Param("pose", "pose above the slot: a name under poses: or a list", default=REQUIRED),
            "depth_mm": Param(
                "number", "descent into the slot", unit="mm", default=30.0, exclusive_minimum=0, maximum=200
            ),
            "speed_mm_s": Param(
                "number", "insertion speed", unit="mm/s", default=10.0, exclusive_minimum=0, maximum=100
            ),
            "approach_speed_mm_s": Param(
                "number", "speed to the pose", unit="mm/s", default=100.0, exclusive_minimum=0, maximum=250
            ),
            "slide_px": Param(
                "number",
                "imprint slide that means a jam",
                unit="px",
                default=4.0,
                exclusive_minimum=0,
                maximum=100,
            ),
            "aligned_px": Param(
                "number",
                "image position of the edge when the card is centred on the slot",
                unit="px",
                default=None,
                nullable=True,
                minimum=0,
                maximum=2000,
            ),
            "edge": Param(
                "string",
                "which extent of the digits' edges aligned_px refers to",
                default="left",
                choices=EDGES,
            ),
            "max_shift_mm": Param(
                "number",
                "largest sideways correction from the tactile estimate (0: none)",
                unit="mm",
                default=1.0,
                minimum=0,
                maximum=10,
            ),
            "image_sign": Param(
                "integer",
                "+1: a tool move along +x moves the imprint to smaller image x",
                default=1,
                choices=(-1, 1),
            ),
            "clearance_mm": Param(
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
        },
    )

    def on_start(self) -> Status | None:
        missing = _need_reference(self)
        if missing is not None:
            return missing
        if self.has("side") and self.read("side") != "digits":
            return self.fail(
                "the back of the card faces the sensor: the reader needs the digits this side; flip it first"
            )
        self.sense = _CardSense(self.robot.tactile, self.read("reference"), self.config)
        self.above = resolve_pose(self.params["pose"], self.config)
        self.robot.arm.move_linear(
            self.above, float(self.params["approach_speed_mm_s"]), arm_accel_mm_s2(self.config)
        )
        self.phase = "approach"
        self.before: np.ndarray | None = None
        self.offset_mm: float | None = None
        return None

    def on_running(self) -> Status:
        p = self.params
        arm = self.robot.arm
        if self.phase == "approach":
            if arm.is_moving():
                self.feedback_message = "moving over the slot"
                return Status.RUNNING
            if distance_mm(arm.tcp_pose(), self.above) > ARRIVED_MM:
                return self.fail("the arm stopped short of the pose over the slot")
            image = self.sense.fresh()
            if image is None:
                return Status.RUNNING
            self.before, self.slid_px = image, 0.0
            if p["aligned_px"] is not None:
                edge = self.sense.edge_px(image, p["edge"])
                if edge is not None:
                    self.offset_mm = (edge - float(p["aligned_px"])) * float(self.robot.tactile.mm_per_px)
            shift = 0.0
            if self.offset_mm is not None:
                # The card sits offset_mm along the tool's x from where it should: the arm makes
                # up what is left of it, at most max_shift_mm (the exploration's half step).
                limit = float(p["max_shift_mm"])
                shift = max(-limit, min(limit, -self.offset_mm * float(p["image_sign"])))
            # Sideways first, then straight down: a card moving sideways into the slot would catch.
            self.above = tool_offset(self.above, shift, 0.0, 0.0)
            arm.move_linear(self.above, float(p["speed_mm_s"]), arm_accel_mm_s2(self.config))
            self.phase = "align"
            return Status.RUNNING
        if self.phase == "align":
            if arm.is_moving():
                self.feedback_message = "centring the card over the slot"
                return Status.RUNNING
            self.target = self.above._replace(z_mm=self.above.z_mm - float(p["depth_mm"]))
            arm.move_linear(self.target, float(p["speed_mm_s"]), arm_accel_mm_s2(self.config))
            self.phase = "insert"
            return Status.RUNNING
        assert self.before is not None
        mm_per_px = float(self.robot.tactile.mm_per_px)
        image = self.sense.fresh()
        if image is not None:
            slide = self._slide(image)
            if slide >= float(p["slide_px"]):
                arm.stop()
                depth = self.above.z_mm - arm.tcp_pose().z_mm
                off = ""
                if self.offset_mm is not None:
                    left = abs(self.offset_mm) - float(p["max_shift_mm"])
                    off = (
                        f"; by the tactile image its centre was {abs(self.offset_mm):.1f} mm off the slot's "
                        f"centre, {max(0.0, left):.1f} mm after the arm's correction "
                        f"(clearance +-{p['clearance_mm']:.1f} mm)"
                    )
                return self.fail(
                    f"the card jammed on the slot's edge {depth:.1f} mm down: it slid "
                    f"{slide * mm_per_px:.1f} mm in the grasp{off}"
                )
        if arm.is_moving():
            self.feedback_message = f"inserting: {self.above.z_mm - arm.tcp_pose().z_mm:.1f} mm"
            return Status.RUNNING
        if distance_mm(arm.tcp_pose(), self.target) > ARRIVED_MM:
            return self.fail("the arm stopped short in the slot")
        self.feedback_message = f"card inserted {p['depth_mm']:.0f} mm into the slot"
        return Status.SUCCESS

    def on_halted(self) -> None:
        self.robot.arm.stop()
