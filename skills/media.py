"""Granular-media skills: ``insert_into_media``."""

from __future__ import annotations

from py_trees import common

from bt_gripper.engine.registry import register
from bt_gripper.engine.spec import Field, Manifest
from drivers.base import Pose

from ._motion import ARRIVED_MM, ArmMoveSkill
from .arm import ARM_SETTINGS

Status = common.Status


@register
class InsertIntoMedia(ArmMoveSkill):
    """Descends the open gripper straight down until the fingertips are ``depth_mm`` below the
    media surface (``media.surface_z_mm`` of the config): fast through the air to
    ``clearance_mm`` above the surface, then at ``speed_mm_s`` into the media.

    Returns RUNNING while descending, SUCCESS at depth, FAILURE if the arm stops short.
    """

    MANIFEST = Manifest(
        "insert_into_media",
        "descends the open gripper into the granular media",
        params={
            "depth_mm": Field(
                "number",
                "fingertip depth below the media surface",
                unit="mm",
                default=12.0,
                minimum=0,
                maximum=60,
            ),
            "speed_mm_s": Field(
                "number",
                "descent speed in the media",
                unit="mm/s",
                default=10.0,
                exclusive_minimum=0,
                maximum=100,
                limit="arm.max_speed_mm_s",
            ),
            "clearance_mm": Field(
                "number",
                "height above the surface where the slow descent starts",
                unit="mm",
                default=10.0,
                minimum=0,
                maximum=200,
            ),
            "approach_speed_mm_s": Field(
                "number",
                "descent speed through the air",
                unit="mm/s",
                default=100.0,
                exclusive_minimum=0,
                maximum=500,
                limit="arm.max_speed_mm_s",
            ),
        },
        shared_settings=ARM_SETTINGS,
    )

    def on_start(self) -> Status | None:
        self.entry_z_mm = self.settings.media.surface_z_mm + float(self.params["clearance_mm"])
        self.in_air = self.robot.arm.tcp_pose().z_mm > self.entry_z_mm + ARRIVED_MM
        return super().on_start()

    def target_pose(self) -> Pose:
        pose = self.robot.arm.tcp_pose()
        if self.in_air:
            return pose._replace(z_mm=self.entry_z_mm)
        return pose._replace(z_mm=self.settings.media.surface_z_mm - float(self.params["depth_mm"]))

    def speed_mm_s(self) -> float:
        return float(self.params["approach_speed_mm_s" if self.in_air else "speed_mm_s"])

    def on_running(self) -> Status:
        status = super().on_running()
        if status is Status.SUCCESS and self.in_air:
            self.in_air = False
            super().on_start()  # the slow part, into the media
            return Status.RUNNING
        return status
