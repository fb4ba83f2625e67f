"""Granular-media skills: ``insert_into_media``."""

from __future__ import annotations

from bt_gripper.registry import Manifest, Param, register
from drivers.base import Pose

from ._motion import ArmMoveSkill


@register
class InsertIntoMedia(ArmMoveSkill):
    """Descends the open gripper straight down until the fingertips are ``depth_mm`` below the
    media surface (``media.surface_z_mm`` of the config).

    Returns RUNNING while descending, SUCCESS at depth, FAILURE if the arm stops short.
    """

    MANIFEST = Manifest(
        "insert_into_media",
        "descends the open gripper into the granular media",
        params={
            "depth_mm": Param(
                "number",
                "fingertip depth below the media surface",
                unit="mm",
                default=20.0,
                minimum=0,
                maximum=60,
            ),
            "speed_mm_s": Param(
                "number", "descent speed", unit="mm/s", default=10.0, exclusive_minimum=0, maximum=100
            ),
        },
    )

    def target_pose(self) -> Pose:
        surface = (self.config.get("media") or {}).get("surface_z_mm")
        if not isinstance(surface, (int, float)) or isinstance(surface, bool):
            raise ValueError(
                "insert_into_media needs media.surface_z_mm in the config (height of the media surface)"
            )
        pose = self.robot.arm.tcp_pose()
        return pose._replace(z_mm=float(surface) - float(self.params["depth_mm"]))
