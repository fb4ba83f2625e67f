"""The simulated cell's configuration (``sim:`` of the config) as typed sections, and the
world's view of it (:class:`SimConfig`: the sections with the seed, the faults, the named
poses and the scene resolved).

Every value is a fact of the simulated cell (geometry, physics, the sensor); the shipped ones,
with their sources, are in ``configs/default.yaml`` (the one place they are written), except the
camera's frame-health thresholds, shared with the real camera, whose defaults are in
:class:`drivers.frame_health.FrameHealthConfig`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Annotated, Any

from pydantic import model_validator

from bt_gripper.sections import (
    ConfigFieldError,
    Field,
    Flag,
    Integer,
    Number,
    Pair,
    Section,
)
from drivers.base import Pose
from drivers.frame_health import FrameHealthConfig
from drivers.safety import PoseList, PoseRef
from drivers.sim.card.config import CardSimConfig
from drivers.sim.faults import FaultSpec
from drivers.sim.scene_types import SceneEntry, SceneItem, object_types, resolve_object, scene_item

if TYPE_CHECKING:
    from drivers.sim.gelsight import GelSightSimConfig

Positive = Annotated[Number, Field(gt=0)]


class ArmSimConfig(Section):
    """Arm model: start pose and the stand-ins used for joint moves."""

    start_pose: PoseRef = Field(description="where the arm starts: a name under poses: or a pose "
                                "list")
    joint_lever_mm: Number = Field(gt=0, description="TCP mm per rad of joint motion in joint "
                                   "moves (sim only)")
    tool_length_mm: Number = Field(ge=0, description="flange to fingertip centre, for joint "
                                   "moves' kinematics, mm")


class GripperSimConfig(Section):
    """WSG model in script mode: sample-and-hold goals, first-order lag, speed limit."""

    command_rate_hz: Number = Field(gt=0, le=1000, description="script mode: the latest width "
                                    "goal is sampled at this rate")
    lag_s: Number = Field(ge=0, description="first-order time constant of the position loop")
    max_speed_mm_s: Number = Field(gt=0, description="mechanical speed limit")
    max_width_mm: Number = Field(gt=0, description="mechanical stroke")
    start_width_mm: Number = Field(ge=0, description="opening at start (at most max_width_mm)")
    grasp_force_n: Number = Field(gt=0, description="force limit while squeezing an object")

    @model_validator(mode="after")
    def _opening(self) -> GripperSimConfig:
        if self.start_width_mm > self.max_width_mm:
            raise ConfigFieldError("start_width_mm", f"expected a number in [0, {self.max_width_mm:g}], "
                                                  f"got {self.start_width_mm:g}")
        return self


class FingerSimConfig(Section):
    """Rate-limited finger actuators (no feedback: the state is the model's estimate)."""

    extension_speed_mm_s: Number = Field(gt=0, description="L12-R linear actuator speed (100:1 "
                                         "no-load)")
    servo_speed_deg_s: Number = Field(gt=0, description="RDS3235 servo speed under load")
    stroke_mm: Number = Field(gt=0, description="end stops of the linear actuators")
    angle_range_deg: Number = Field(gt=0, le=360, description="total servo travel: end stops at "
                                    "+- half of it")


class ContactSimConfig(Section):
    """Series springs of gel, pad and object that split a squeeze into gel indentation."""

    gel_stiffness_n_per_mm: Number = Field(gt=0, description="GelSight gel, linear approximation")
    pad_stiffness_n_per_mm: Number = Field(gt=0, description="soft dummy pad on the right finger")
    gel_max_indent_mm: Number = Field(gt=0, description="gel thickness: indentation saturates here")


class TactileSimConfig(Section):
    """Synthetic GelSight Mini stream."""

    fps: Number = Field(gt=0, le=1000, description="frame rate of the simulated GelSight Mini")
    resolution_px: tuple[Annotated[Integer, Field(ge=8)], Annotated[Integer, Field(ge=8)]] = Field(
        description="delivered frame size [width, height]")
    mm_per_px: Number = Field(gt=0, description="gel millimetres per pixel")
    dark_frames: Integer = Field(ge=0, description="black frames right after start, as the real "
                                 "sensor sends")
    stale_after_s: Number = Field(gt=0, description="frame age beyond which reading the sensor "
                                  "fails (StaleSensorError)")
    noise_sigma: Number = Field(ge=0, le=50, description="image noise, grey levels (like the real "
                                "sensor)")
    markers: Flag = Field(description="draw dark marker dots on the gel")
    frame_health: FrameHealthConfig = Field(default_factory=dict,
                                            description="camera faults (drivers/frame_health.py)")

    @property
    def render(self) -> GelSightSimConfig:
        """The image model's settings."""
        from drivers.sim.gelsight import GelSightSimConfig  # the renderer's module holds OpenCV

        width, height = self.resolution_px
        return GelSightSimConfig(width_px=width, height_px=height, mm_per_px=self.mm_per_px,
                                 noise_sigma=self.noise_sigma, markers=self.markers)


class BinConfig(Section):
    """Open bin standing on the table, partly filled with rice."""

    center_mm: Pair = Field(description="centre of the bin's floor (x, y), base frame")
    size_mm: tuple[Positive, Positive, Positive] = Field(description="inner length (x), width (y) "
                                                         "and height")
    wall_mm: Number = Field(gt=0, description="wall and floor thickness")
    rice_depth_mm: Number = Field(ge=0, description="rice height above the floor (at most the "
                                  "bin's height)")

    @model_validator(mode="after")
    def _fits(self) -> BinConfig:
        if self.rice_depth_mm > self.size_mm[2]:
            raise ConfigFieldError("rice_depth_mm", f"expected a number in [0, {self.size_mm[2]:g}], "
                                                 f"got {self.rice_depth_mm:g}")
        return self


class CardReaderConfig(Section):
    """Card reader block with a slot opening at ``pose`` (rz turns the slot about z)."""

    pose: PoseList = Field(description="centre of the reader's slot opening; rz turns the slot")
    slot_mm: tuple[Positive, Positive] = Field(description="slot length (along the reader's x) "
                                               "and width")
    body_mm: tuple[Positive, Positive, Positive] = Field(description="size of the reader block "
                                                         "below the opening (x, y, z)")

    @model_validator(mode="after")
    def _fits(self) -> CardReaderConfig:
        slot, body = self.slot_mm, self.body_mm
        if slot[0] >= body[0] or slot[1] >= body[1]:
            raise ConfigFieldError("slot_mm", f"the slot {list(slot)} must fit inside the body "
                                           f"{list(body[:2])}")
        return self


class CellConfig(Section):
    """Static geometry of the cell."""

    table_z_mm: Number = Field(description="table plane in the base frame")
    collision_margin_mm: Number = Field(ge=0, description="penetration into a solid that trips a "
                                        "protective stop")
    bin: BinConfig
    card_reader: CardReaderConfig


class SimSection(Section):
    """The simulated cell (``sim:``; used with ``backend: sim``)."""

    arm: ArmSimConfig
    gripper: GripperSimConfig
    fingers: FingerSimConfig
    contact: ContactSimConfig
    tactile: TactileSimConfig
    cell: CellConfig
    card: CardSimConfig = Field(description="the card of the card task (configs/card.yaml)")
    scene: list[SceneEntry] = Field(description="further scene objects, e.g. "
                                    "`[{type: sphere, radius_mm: 8}]`")
    object: str | None = Field(description="the object buried in the bin (`--object NAME`; "
                               "`none` leaves the bin empty): an entry of `objects:` or a scene "
                               "type")


@dataclass(frozen=True)
class SimConfig:
    """Everything the simulated world needs: the ``sim:`` sections, with the start pose, the
    scene (``sim.object`` included) and the named poses resolved, the seed and the faults."""

    seed: int
    arm: ArmSimConfig
    gripper: GripperSimConfig
    fingers: FingerSimConfig
    contact: ContactSimConfig
    tactile: TactileSimConfig
    cell: CellConfig
    card: CardSimConfig
    scene: tuple[SceneItem, ...] = ()
    faults: tuple[FaultSpec, ...] = ()
    poses: Mapping[str, Pose] = field(default_factory=dict)


def sim_config(settings: Any) -> SimConfig:
    """The world's configuration from checked settings (``seed``, ``faults``, ``poses``, ``sim``,
    ``objects``, ``media``: see ``bt_gripper.settings.RobotSettings``)."""
    sim: SimSection = settings.sim
    item = object_item(settings)
    start = sim.arm.start_pose
    arm = sim.arm.model_copy(update={"start_pose": settings.poses[start] if isinstance(start, str)
                                     else start})
    return SimConfig(seed=settings.seed, arm=arm, gripper=sim.gripper, fingers=sim.fingers,
                     contact=sim.contact, tactile=sim.tactile, cell=sim.cell, card=sim.card,
                     scene=(*sim.scene, *([item] if item is not None else [])),
                     faults=tuple(settings.faults), poses=dict(settings.poses))


def object_item(settings: Any) -> SceneItem | None:
    """``sim.object`` as a scene item (None for ``none``); ConfigFieldError if nothing knows it."""
    name = settings.sim.object
    if name is None or name == "none":
        return None
    if not name:
        raise ConfigFieldError("sim.object", f"expected a scene object type name, got {name!r}")
    resolved = resolve_object(settings, name)
    if resolved is not None:
        return resolved
    if name not in object_types():
        catalogue = ", ".join(sorted(settings.objects)) or "none"
        raise ConfigFieldError("sim.object", f"unknown object {name!r}; catalogue (objects:): "
                                          f"{catalogue}; scene types: {', '.join(object_types())}")
    return scene_item({"type": name})


def sim_problems(settings: Any) -> list[tuple[str, str]]:
    """What the simulated cell refuses across sections: an unknown start pose or object, and a
    rice surface (``media.surface_z_mm``, what the skills use) away from the simulated bin's."""
    out: list[tuple[str, str]] = []
    sim: SimSection = settings.sim
    start = sim.arm.start_pose
    if isinstance(start, str) and start not in settings.poses:
        out.append(("sim.arm.start_pose", f"unknown pose {start!r} (poses: "
                                          f"{', '.join(settings.poses) or 'none'})"))
    try:
        object_item(settings)
    except ConfigFieldError as exc:
        out.append((exc.key, exc.message))
    cell, b = sim.cell, sim.cell.bin
    surface = settings.media.surface_z_mm
    sim_surface = cell.table_z_mm + b.wall_mm + b.rice_depth_mm
    if abs(surface - sim_surface) > 1.0:
        out.append(("media.surface_z_mm", f"{surface:g} mm does not match the simulated bin's rice "
                                          f"surface at {sim_surface:g} mm (sim.cell: table_z_mm + "
                                          f"bin.wall_mm + bin.rice_depth_mm); allowed difference "
                                          f"1 mm"))
    return out
