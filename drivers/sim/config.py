"""The simulated cell's configuration (``sim:`` of the config), parsed into frozen dataclasses.

Every bad value raises :class:`drivers.base.ConfigFieldError` with its dotted key path.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from drivers.base import ConfigFieldError, FieldReader, Pose, named_poses, read_pose
from drivers.frame_health import FrameHealthConfig
from drivers.sim.card.config import CardSimConfig, parse_card
from drivers.sim.faults import FaultSpec, parse_faults
from drivers.sim.gelsight import GelSightSimConfig


@dataclass(frozen=True)
class ArmSimConfig:
    """Arm model: start pose and the stand-ins used for joint moves."""

    start_pose: Pose
    joint_lever_mm: float = 500.0
    tool_length_mm: float = 210.0


@dataclass(frozen=True)
class GripperSimConfig:
    """WSG model in script mode: sample-and-hold goals, first-order lag, speed limit."""

    command_rate_hz: float = 25.0
    lag_s: float = 0.04
    max_speed_mm_s: float = 400.0
    max_width_mm: float = 68.0
    start_width_mm: float = 60.0
    grasp_force_n: float = 20.0


@dataclass(frozen=True)
class FingerSimConfig:
    """Rate-limited finger actuators (no feedback: the state is the model's estimate)."""

    extension_speed_mm_s: float = 12.0
    servo_speed_deg_s: float = 260.0
    stroke_mm: float = 30.0
    angle_range_deg: float = 180.0
    """Total servo travel; the end stops are at +-half of it."""


@dataclass(frozen=True)
class ContactSimConfig:
    """Series springs of gel, pad and object that split a squeeze into gel indentation."""

    gel_stiffness_n_per_mm: float = 15.0
    pad_stiffness_n_per_mm: float = 25.0
    gel_max_indent_mm: float = 1.5


@dataclass(frozen=True)
class TactileSimConfig:
    """Synthetic GelSight Mini stream."""

    fps: float = 25.0
    dark_frames: int = 10
    stale_after_s: float = 0.2
    render: GelSightSimConfig = field(default_factory=GelSightSimConfig)
    frame_health: FrameHealthConfig = field(default_factory=FrameHealthConfig)


@dataclass(frozen=True)
class BinConfig:
    """Open bin standing on the table, partly filled with rice."""

    center_mm: tuple[float, float] = (-400.0, -500.0)
    size_mm: tuple[float, float, float] = (135.0, 112.0, 55.0)
    wall_mm: float = 2.0
    rice_depth_mm: float = 30.0


_READER_POSE = Pose(-150.0, -300.0, 60.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class CardReaderConfig:
    """Card reader block with a slot opening at ``pose`` (rz turns the slot about z)."""

    pose: Pose = _READER_POSE
    slot_mm: tuple[float, float] = (56.0, 1.5)
    body_mm: tuple[float, float, float] = (90.0, 30.0, 60.0)


@dataclass(frozen=True)
class CellConfig:
    """Static geometry of the cell."""

    table_z_mm: float = 0.0
    collision_margin_mm: float = 2.0
    bin: BinConfig = field(default_factory=BinConfig)
    card_reader: CardReaderConfig = field(default_factory=CardReaderConfig)


@dataclass(frozen=True)
class SimConfig:
    """Everything the simulated world needs."""

    seed: int
    arm: ArmSimConfig
    gripper: GripperSimConfig
    fingers: FingerSimConfig
    contact: ContactSimConfig
    tactile: TactileSimConfig
    cell: CellConfig
    scene: tuple[Mapping[str, Any], ...] = ()
    object_name: str | None = None
    """``sim.object``, until :func:`drivers.sim.scene.resolve_scene` adds it to ``scene``."""
    faults: tuple[FaultSpec, ...] = ()
    poses: Mapping[str, Pose] = field(default_factory=dict)
    # --- card task hook (drivers/sim/card): the card fixture's parameters, sim.card
    card: CardSimConfig = field(default_factory=CardSimConfig)


def parse_sim_config(config: Mapping[str, Any]) -> SimConfig:
    """Parses ``seed``, ``poses``, ``faults`` and ``sim`` of the whole config."""
    root = FieldReader(config, "")
    seed = root.integer("seed", 0, ge=0)
    poses = named_poses(config)
    faults = tuple(parse_faults(root.raw("faults", []) or [], "faults"))
    sim = root.child("sim", optional=True)
    cfg = SimConfig(
        seed=seed,
        arm=_arm(sim.child("arm", optional=True), poses),
        gripper=_gripper(sim.child("gripper", optional=True)),
        fingers=_fingers(sim.child("fingers", optional=True)),
        contact=_contact(sim.child("contact", optional=True)),
        tactile=_tactile(sim.child("tactile", optional=True)),
        cell=_cell(sim.child("cell", optional=True)),
        scene=_scene(sim),
        object_name=_object_name(sim),
        faults=faults,
        poses=poses,
        card=parse_card(sim.child("card", optional=True)),  # card task hook
    )
    sim.finish()
    _check_media(root, cfg.cell)
    return cfg


def _check_media(root: FieldReader, cell: CellConfig) -> None:
    """``media.surface_z_mm`` (what the skills take as the rice surface) must match the bin."""
    if not root.has("media"):
        return
    media = FieldReader(root.raw("media") or {}, "media")
    if not media.has("surface_z_mm"):
        return
    surface = media.number("surface_z_mm")
    b = cell.bin
    sim_surface = cell.table_z_mm + b.wall_mm + b.rice_depth_mm
    if abs(surface - sim_surface) > 1.0:
        raise ConfigFieldError(media.key("surface_z_mm"),
                                f"{surface:g} mm does not match the simulated bin's rice "
                                f"surface at {sim_surface:g} mm (sim.cell: table_z_mm + "
                                f"bin.wall_mm + bin.rice_depth_mm); allowed difference 1 mm")


def _arm(r: FieldReader, poses: Mapping[str, Pose]) -> ArmSimConfig:
    start = r.raw("start_pose", "home")
    if isinstance(start, str):
        if start not in poses:
            raise ConfigFieldError(r.key("start_pose"),
                                    f"unknown pose {start!r} (poses: {', '.join(poses) or 'none'})")
        pose = poses[start]
    else:
        pose = read_pose(r, "start_pose")
    d = ArmSimConfig(pose)
    out = ArmSimConfig(pose, r.number("joint_lever_mm", d.joint_lever_mm, gt=0),
                       r.number("tool_length_mm", d.tool_length_mm, ge=0))
    r.finish()
    return out


def _gripper(r: FieldReader) -> GripperSimConfig:
    d = GripperSimConfig()
    max_width = r.number("max_width_mm", d.max_width_mm, gt=0)
    out = GripperSimConfig(
        command_rate_hz=r.number("command_rate_hz", d.command_rate_hz, gt=0, le=1000),
        lag_s=r.number("lag_s", d.lag_s, ge=0),
        max_speed_mm_s=r.number("max_speed_mm_s", d.max_speed_mm_s, gt=0),
        max_width_mm=max_width,
        start_width_mm=r.number("start_width_mm", d.start_width_mm, ge=0, le=max_width),
        grasp_force_n=r.number("grasp_force_n", d.grasp_force_n, gt=0),
    )
    r.finish()
    return out


def _fingers(r: FieldReader) -> FingerSimConfig:
    d = FingerSimConfig()
    out = FingerSimConfig(
        extension_speed_mm_s=r.number("extension_speed_mm_s", d.extension_speed_mm_s, gt=0),
        servo_speed_deg_s=r.number("servo_speed_deg_s", d.servo_speed_deg_s, gt=0),
        stroke_mm=r.number("stroke_mm", d.stroke_mm, gt=0),
        angle_range_deg=r.number("angle_range_deg", d.angle_range_deg, gt=0, le=360),
    )
    r.finish()
    return out


def _contact(r: FieldReader) -> ContactSimConfig:
    d = ContactSimConfig()
    out = ContactSimConfig(
        gel_stiffness_n_per_mm=r.number("gel_stiffness_n_per_mm", d.gel_stiffness_n_per_mm,
                                        gt=0),
        pad_stiffness_n_per_mm=r.number("pad_stiffness_n_per_mm", d.pad_stiffness_n_per_mm,
                                        gt=0),
        gel_max_indent_mm=r.number("gel_max_indent_mm", d.gel_max_indent_mm, gt=0),
    )
    r.finish()
    return out


def _tactile(r: FieldReader) -> TactileSimConfig:
    d, g = TactileSimConfig(), GelSightSimConfig()
    width, height = r.numbers("resolution_px", 2, [g.width_px, g.height_px], gt=7)
    if not (float(width).is_integer() and float(height).is_integer()):
        raise ConfigFieldError(r.key("resolution_px"),
                                f"expected whole pixel counts, got [{width}, {height}]")
    render = GelSightSimConfig(
        width_px=int(width), height_px=int(height),
        mm_per_px=r.number("mm_per_px", g.mm_per_px, gt=0),
        noise_sigma=r.number("noise_sigma", g.noise_sigma, ge=0, le=50),
        markers=r.boolean("markers", g.markers),
    )
    out = TactileSimConfig(
        fps=r.number("fps", d.fps, gt=0, le=1000),
        dark_frames=r.integer("dark_frames", d.dark_frames, ge=0),
        stale_after_s=r.number("stale_after_s", d.stale_after_s, gt=0),
        render=render,
        frame_health=FrameHealthConfig.from_reader(r.child("frame_health", optional=True)),
    )
    r.finish()
    return out


def _cell(r: FieldReader) -> CellConfig:
    d = CellConfig()
    b = r.child("bin", optional=True)
    bd = BinConfig()
    size = b.numbers("size_mm", 3, list(bd.size_mm), gt=0)
    bin_cfg = BinConfig(
        center_mm=b.numbers("center_mm", 2, list(bd.center_mm)),  # type: ignore[arg-type]
        size_mm=size,  # type: ignore[arg-type]
        wall_mm=b.number("wall_mm", bd.wall_mm, gt=0),
        rice_depth_mm=b.number("rice_depth_mm", bd.rice_depth_mm, ge=0, le=size[2]),
    )
    b.finish()
    c = r.child("card_reader", optional=True)
    cd = CardReaderConfig()
    slot = c.numbers("slot_mm", 2, list(cd.slot_mm), gt=0)
    body = c.numbers("body_mm", 3, list(cd.body_mm), gt=0)
    if slot[0] >= body[0] or slot[1] >= body[1]:
        raise ConfigFieldError(c.key("slot_mm"), f"the slot {list(slot)} must fit inside the "
                                                  f"body {list(body[:2])}")
    reader = CardReaderConfig(pose=read_pose(c, "pose", cd.pose.as_list()),
                              slot_mm=slot, body_mm=body)  # type: ignore[arg-type]
    c.finish()
    out = CellConfig(
        table_z_mm=r.number("table_z_mm", d.table_z_mm),
        collision_margin_mm=r.number("collision_margin_mm", d.collision_margin_mm, ge=0),
        bin=bin_cfg, card_reader=reader,
    )
    r.finish()
    return out


def _scene(sim: FieldReader) -> tuple[Mapping[str, Any], ...]:
    """``sim.scene``: a list of mappings, each with a ``type``."""
    items = sim.raw("scene", []) or []
    if not isinstance(items, list):
        raise ConfigFieldError(sim.key("scene"), f"expected a list of objects, got {items!r}")
    for i, item in enumerate(items):
        if not isinstance(item, Mapping) or "type" not in item:
            raise ConfigFieldError(f"{sim.key('scene')}[{i}]",
                                    f"expected a mapping with a 'type', got {item!r}")
    return tuple(items)


def _object_name(sim: FieldReader) -> str | None:
    """``sim.object`` (``--object NAME``): one more object, by name (``none`` or null: none).
    What the name means is the scene's to resolve (:func:`drivers.sim.scene.resolve_scene`)."""
    name = sim.raw("object", None)
    if name is None or name == "none":
        return None
    if not isinstance(name, str) or not name:
        raise ConfigFieldError(sim.key("object"), f"expected a scene object type name, "
                                                   f"got {name!r}")
    return name
