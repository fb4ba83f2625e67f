"""Configuration of the GelSight Mini driver (``real.tactile`` in configs/hardware.yaml)."""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import AfterValidator, WithJsonSchema

from bt_gripper.sections import Field, Flag, Integer, Number, Section, Words, shown
from drivers.frame_health import FrameHealthConfig


def _source(value: Any) -> str | int:
    if isinstance(value, bool) or not isinstance(value, (int, str)) or value == "" or (
            isinstance(value, int) and value < 0):
        raise ValueError(f"expected a device index >= 0, a /dev/v4l/by-id name, a video file or a "
                         f"folder, got {shown(value)}")
    return value


def _fourcc(value: Any) -> str | None:
    if value is not None and (not isinstance(value, str) or len(value) != 4):
        raise ValueError(f"expected 4 characters, got {shown(value)}")
    return value


class GelSightConfig(Section):
    """Everything the camera driver needs (``real.tactile``; configs/hardware.yaml has the cell's)."""

    source: Annotated[Any, AfterValidator(_source), Words("a device index, a name or a path"),
                      WithJsonSchema({"anyOf": [{"type": "string", "minLength": 1},
                                                {"type": "integer", "minimum": 0}]})] = Field(
        description="the camera: a /dev/v4l/by-id name fragment (the -video-index0 node is picked), "
        "a /dev path, a device index, or a video file or image folder to replay")
    width_px: Integer = Field(320, ge=16, le=4096, description="delivered frame width")
    height_px: Integer = Field(240, ge=16, le=4096, description="delivered frame height")
    crop_fraction: Number = Field(0.15, ge=0, lt=0.5, description="cut from each border before "
                                  "resizing (legacy SDK: 1/7)")
    crop_extra_top_px: Integer = Field(0, ge=0, description="extra rows cut at the top (legacy "
                                       "SDK: 2)")
    discard_frames: Integer = Field(10, ge=0, description="dark frames after opening, dropped")
    fps: Number = Field(25.0, gt=0, le=240, description="nominal frame rate (Linux V4L2 delivers "
                        "about 18-25)")
    mm_per_px: Number = Field(0.0634, gt=0, description="gel millimetres per pixel of a delivered "
                              "frame")
    stale_after_s: Number = Field(0.25, gt=0, description="frame age beyond which latest() fails "
                                  "(StaleSensorError)")
    open_timeout_s: Number = Field(5.0, gt=0, description="the first frame must arrive by then")
    max_read_failures: Integer = Field(25, ge=1, description="consecutive failed reads that count "
                                       "as unplugged")
    loop: Flag = Field(False, description="recordings: start again at the end (false: stall there)")
    pace: Flag = Field(True, description="recordings: deliver at fps (false: as fast as decoded)")
    fourcc: Annotated[Any, AfterValidator(_fourcc), Words("4 characters or null"),
                      WithJsonSchema({"type": ["string", "null"], "minLength": 4,
                                      "maxLength": 4})] = Field(
        "MJPG", description="capture format asked of the camera (`null`: its own)")
    capture_width_px: Integer | None = Field(None, ge=1, description="capture size asked of the "
                                             "camera (`null`: its own; the Mini ignores it)")
    capture_height_px: Integer | None = Field(None, ge=1, description="likewise for the height")
    frame_health: FrameHealthConfig = Field(default_factory=dict,
                                            description="camera faults (drivers/frame_health.py)")
