"""Configuration of the GelSight Mini driver (``real.tactile`` in configs/hardware.yaml)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from drivers.base import ConfigFieldError, FieldReader
from drivers.frame_health import FrameHealthConfig


@dataclass(frozen=True)
class GelSightConfig:
    """Everything the camera driver needs; see configs/hardware.yaml for each field."""

    source: str | int
    width_px: int = 320
    height_px: int = 240
    crop_fraction: float = 0.15
    crop_extra_top_px: int = 0
    discard_frames: int = 10
    fps: float = 25.0
    mm_per_px: float = 0.0634
    stale_after_s: float = 0.25
    open_timeout_s: float = 5.0
    max_read_failures: int = 25
    loop: bool = False
    pace: bool = True
    fourcc: str | None = "MJPG"
    capture_width_px: int | None = None
    capture_height_px: int | None = None
    frame_health: FrameHealthConfig = field(default_factory=FrameHealthConfig)

    FIELDS = ("source", "width_px", "height_px", "crop_fraction", "crop_extra_top_px",
              "discard_frames", "fps", "mm_per_px", "stale_after_s", "open_timeout_s",
              "max_read_failures", "loop", "pace", "fourcc", "capture_width_px",
              "capture_height_px", "frame_health")

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any] | None,
                     key: str = "real.tactile") -> GelSightConfig:
        """Parses the section; raises ConfigFieldError naming the dotted key on bad values."""
        s = FieldReader(mapping, key)
        s.reject_unknown(cls.FIELDS)
        d = cls(source=0)
        raw_source = s.mapping.get("source")
        if isinstance(raw_source, bool) or not isinstance(raw_source, (int, str)) or (
                isinstance(raw_source, int) and raw_source < 0) or raw_source == "":
            raise ConfigFieldError(s.key("source"), "expected a device index >= 0, a "
                                    f"/dev/v4l/by-id name, a video file or a folder, got "
                                    f"{raw_source!r}")
        fourcc = s.mapping.get("fourcc", d.fourcc)
        if fourcc is not None and (not isinstance(fourcc, str) or len(fourcc) != 4):
            raise ConfigFieldError(s.key("fourcc"), f"expected 4 characters, got {fourcc!r}")
        return cls(
            source=raw_source,
            width_px=s.integer("width_px", d.width_px, ge=16, le=4096),
            height_px=s.integer("height_px", d.height_px, ge=16, le=4096),
            crop_fraction=s.number("crop_fraction", d.crop_fraction, ge=0, lt=0.5),
            crop_extra_top_px=s.integer("crop_extra_top_px", d.crop_extra_top_px, ge=0),
            discard_frames=s.integer("discard_frames", d.discard_frames, ge=0),
            fps=s.number("fps", d.fps, gt=0, le=240),
            mm_per_px=s.number("mm_per_px", d.mm_per_px, gt=0),
            stale_after_s=s.number("stale_after_s", d.stale_after_s, gt=0),
            open_timeout_s=s.number("open_timeout_s", d.open_timeout_s, gt=0),
            max_read_failures=s.integer("max_read_failures", d.max_read_failures, ge=1),
            loop=s.boolean("loop", d.loop),
            pace=s.boolean("pace", d.pace),
            fourcc=fourcc,
            capture_width_px=(s.integer("capture_width_px", ge=1)
                              if s.has("capture_width_px") else None),
            capture_height_px=(s.integer("capture_height_px", ge=1)
                               if s.has("capture_height_px") else None),
            frame_health=FrameHealthConfig.from_reader(s.child("frame_health", optional=True)),
        )
