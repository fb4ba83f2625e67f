"""The ``detect_card_side`` skill: which face of the held card touches the gel."""

from __future__ import annotations

from py_trees import common

from bt_gripper.engine.registry import register
from bt_gripper.engine.skill import Skill
from bt_gripper.engine.spec import Field, Manifest, Port

from ._common import CARD_WARM_UP, REFERENCE, CardSense, holding, need_reference

Status = common.Status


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
        params={"frames": Field("integer", "new frames to judge", default=3, minimum=1, maximum=25)},
        inputs={"reference": REFERENCE},
        outputs={"side": Port("card.side", "digits or back")},
    )

    def on_start(self) -> Status | None:
        missing = need_reference(self)
        if missing is not None:
            return missing
        grip = self.robot.gripper.state()
        if not holding(grip):
            return self.fail(f"no card in the grasp: the gripper holds nothing at {grip.width_mm:.1f} mm")
        self.sense = CardSense(self.robot.tactile, self.read("reference"), self.settings.tactile)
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
