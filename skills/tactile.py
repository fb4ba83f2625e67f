"""Tactile skills: ``capture_reference``."""

from __future__ import annotations

import numpy as np
from py_trees import common

from bt_gripper.engine.registry import register
from bt_gripper.engine.skill import Skill
from bt_gripper.engine.spec import Field, Manifest, Port

from ._motion import FRAME_SETTINGS, FrameWait
from ._tactile import is_dark

Status = common.Status


@register
class CaptureReference(Skill):
    """Averages ``frames`` new no-contact GelSight frames into the reference image.

    Skips the camera's dark start-up frames. Returns RUNNING while collecting, SUCCESS once the
    reference (float32 HxWx3 BGR) is on the blackboard. The wait is bounded: dark start-up
    frames may last ``skills.frame_wait_s`` (tree time) at most, and so may the gap between
    two new frames; beyond it raises DeviceTimeoutError (a device fault of the camera).
    """

    MANIFEST = Manifest(
        "capture_reference",
        "averages no-contact GelSight frames",
        params={"frames": Field("integer", "frames to average", default=10, minimum=1, maximum=200)},
        outputs={"reference": Port("tactile.reference", "the no-contact image (float32 HxWx3 BGR)")},
        shared_settings=FRAME_SETTINGS,
    )

    def on_start(self) -> Status | None:
        self.sum: np.ndarray | None = None
        self.count = 0
        self.last_frame = -1
        self.wait = FrameWait(self.now, self.settings.skills.frame_wait_s, "capture_reference")
        return None

    def on_running(self) -> Status:
        frame = self.robot.tactile.latest()
        new = frame.frame_number != self.last_frame
        usable = new and not is_dark(frame.image)
        self.wait.saw(usable)
        if new:
            self.last_frame = frame.frame_number
            if not usable:
                self.feedback_message = "waiting for the camera (dark start-up frames)"
                return Status.RUNNING
            image = frame.image.astype(np.float32)
            self.sum = image if self.sum is None else self.sum + image
            self.count += 1
        if self.count < self.params["frames"]:
            self.feedback_message = f"{self.count}/{self.params['frames']} frames"
            return Status.RUNNING
        assert self.sum is not None
        self.write("reference", self.sum / np.float32(self.count))
        self.feedback_message = f"reference from {self.count} frames"
        return Status.SUCCESS
