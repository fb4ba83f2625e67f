"""Singulation physics: a catalogue object buried in rice, grasped, lifted, rubbed, dropped.

One :class:`BuriedObject` per trial (``sim.object: NAME`` names an entry of the config's
``objects:`` catalogue; ``none`` leaves the bin empty). Its life:

- **buried**: at the bin centre plus a seeded jitter of ``media.placement_jitter_mm``, its
  centre ``burial_depth_mm`` (+- ``media.depth_jitter_mm``) below ``media.surface_z_mm``,
  lying flat (shortest axis vertical) at a seeded yaw. It lies *between the fingers* when the
  gripper points down, the object is inside the opening and the gel-side contact point falls
  on the finger face (:data:`FACE_HALF_MM`); the WSG then meets it at its width.
- **grasped** at the first squeeze: the squeeze turns it to the nearest orientation the
  friction couple holds (:meth:`Shape.settle`), and, if the contact lies in the rice, grains
  get trapped between gel and object: a Poisson number with mean ``grain_adhesion *
  grain_packing * trap area / grain footprint``, the trap area being where the object's
  surface is within one grain thickness of the gel. Stuck grains stand ``grain_relief_mm``
  proud of the object's surface: they press into the gel (and show in the tactile image),
  hold the object off the gel (the width it needs grows by the relief, fully once three
  grains bear) and lower the friction toward ``grain_friction``.
- **held**: it follows the TCP. Finger strokes roll it without slipping: for extensions
  ``dL``, ``dR`` its centre moves ``(dL + dR) / 2`` along the fingers and it turns by
  ``(dL - dR) / (2 h)`` about the axis across the fingers (``h`` half its width), so its
  contact moves ``(dR - dL) / 2`` on the gel and an ellipsoid's width changes as it rolls.
  The servos twist it about the grip axis by the mean of their turns. Each stroke (a
  monotonic run of ``left - right``; its length ``L`` is half the run) removes each grain with
  probability ``(1 - grain_adhesion) * (1 - exp(-rub_removal_rate * L / w))``.
- **holding and losing it**: the contact force ``F`` follows from the squeeze (the object's
  width now minus the WSG's opening, through gel, pad and object in series, at most the
  WSG's force limit). Friction of the object on the gel and pad falls with load like an
  elastomer's, ``mu(F) = friction * (F / 1 N)^(-1/3)`` (:data:`FRICTION_EXPONENT`), mixed
  with ``grain_friction`` by the share of bearing grains. Two things can beat it:

  * the squeeze couple ``F |grad w|`` of a width that changes with a turn, against the
    friction couple ``mu F w``: then the object turns in the grip (a pure rotation, slipping
    at both contacts) to the nearest orientation friction holds, so its width drops at once;
    if that loses the contact it is **squeezed out**. A tight grip (large ``F``, small
    ``mu``) does this where a moderate one holds, and a grip that does not follow the
    width (a fixed opening while the object rolls wider) tightens itself;
  * the load along the fingers ``T`` (the weight once out of the rice; the rice's drag
    ``drag_coefficient * bulk_density * g * depth * area`` while pulled up through it)
    against what friction the couple leaves, ``2 F mu - 2 F |grad w| / w`` (plus the packed
    rice's hold while it is not pulled): the object slides toward the fingertips, and once
    its contact leaves the finger face it is **dropped** (grip too loose, or a width that
    shrank away from the fingers as it rolled).
- **falling** under gravity to the rice surface (in the bin) or the table, then at rest.

The gel sees the object's surface near the contact with its texture and the stuck grains
(:mod:`drivers.sim.objects.gel_map`). ``step()`` does arithmetic on a few floats only; the
map is built from a frozen capture when a frame is read.

:func:`~drivers.sim.objects.grasp_dataset.grasp_images` (in its own module) renders labelled
(frame, reference) pairs of a held object for the classifier's data set through the same
capture and renderer.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from bt_gripper.sections import Field, Text
from drivers.sim.objects import geometry as geo
from drivers.sim.objects.catalogue import MediaSpec, ObjectSpec
from drivers.sim.objects.gel_map import (
    Capture,
    Grain,
    Surface,
    inverse_moment,
    radii_mm,
    surface_g,
    to_wrist,
)
from drivers.sim.scene import GelSource, SceneObject, World
from drivers.sim.scene_types import SceneItem, register_object_resolver, register_object_type

if TYPE_CHECKING:
    from drivers.sim.gripper import GripLoad

G_MM_S2 = 9810.0
FACE_HALF_MM = (10.0, 9.0)
"""Half extents (across x, along y) of the finger face that can hold an object: the GelSight
Mini's gel (18.6 x 14.3 mm, datasheet) plus about 1 mm of its frame."""
RELEASE_GAP_MM = 0.5
"""An opening this much wider than the object, while the gripper opens, lets go of it."""
FRICTION_REF_N = 1.0
"""Normal force at which the catalogue's friction coefficients hold."""
FRICTION_EXPONENT = 1.0 / 3.0
"""Elastomer friction: a constant interfacial shear strength over a Hertzian contact area
(which grows as F^(2/3)) gives a friction force ~ F^(2/3), i.e. a coefficient falling as
F^(-1/3): the classic result for rubber friction (Schallamach), which soft silicone gels
follow too; rigid grains between the surfaces follow Coulomb's law instead."""
FRICTION_MAX_GAIN = 2.0
"""Cap of the coefficient's rise at light loads (adhesion takes over there)."""
BEARING_GRAINS = 3
"""Grains that bear the full standoff (three points carry a plane)."""
POINTING_DOWN_COS = math.cos(math.radians(15.0))


class BuriedObject(SceneObject):
    """A catalogue object in the rice bin (see the module docstring)."""

    def __init__(self, spec: ObjectSpec, media: MediaSpec, name: str) -> None:
        self.spec = spec
        self.media = media
        self.name = name
        self.shape = geo.Shape(spec.semi_axes_mm, irregularity=spec.irregularity, name=name)
        self.state = "buried"
        self.outcome: str | None = None
        """None, or how a hold ended: ``dropped``, ``squeezed out``, ``released``."""
        self.log: list[tuple[float, str]] = []
        self.position_mm = [0.0, 0.0, 0.0]
        self.orientation: geo.Mat3 = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
        self.grains: list[Grain] = []
        self.grains_trapped = 0
        self.strokes = 0
        self._between = False
        self._fall_speed_mm_s = 0.0
        self._rng_grains: np.random.Generator | None = None
        # Held state (wrist frame): centre offset from the TCP, slip, finger references.
        self._along_mm = 0.0
        self._across_mm = 0.0
        self._slip_speed_mm_s = 0.0
        self._fingers = (0.0, 0.0, 0.0, 0.0)
        self._gel_angle_rad = 0.0
        self._gel_shift_mm = 0.0
        self._tex_uv = (0.0, 0.0)
        self._tex_angle = 0.0
        self._stroke_start = 0.0
        self._stroke_dir = 0
        self._rel_mm = 0.0
        self._standoff_mm = 0.0
        self._share = 0.0
        self._cause = ""
        self._rolled_rad = 0.0
        self._k_obj = spec.stiffness_n_per_mm
        self._flatten = 1.0

    # ------------------------------------------------------------------ scene hooks

    def attach(self, world: World) -> None:
        """Buries the object at its seeded position below the bin centre."""
        c = world.config.contact
        self._flatten = 1.0 + c.gel_stiffness_n_per_mm / (2.0 * self._k_obj)
        cell = world.cell
        b = world.config.cell.bin
        rng = world.rng(f"singulation.placement.{self.name}")
        self._rng_grains = world.rng(f"singulation.grains.{self.name}")
        jitter = self.media.placement_jitter_mm
        radius = jitter * math.sqrt(rng.random())
        angle = rng.uniform(0.0, 2.0 * math.pi)
        depth = self.spec.burial_depth_mm + rng.uniform(-1.0, 1.0) * self.media.depth_jitter_mm
        lowest = cell.bin_floor_z_mm + self.spec.semi_axes_mm[2]
        z = max(self.media.surface_z_mm - depth, lowest)
        self.position_mm = [b.center_mm[0] + radius * math.cos(angle),
                            b.center_mm[1] + radius * math.sin(angle), z]
        # Lying flat: shortest axis vertical (wrist y when the gripper points down), seeded
        # yaw about the vertical, a few degrees of tilt where grains hold it askew.
        yaw = rng.uniform(0.0, math.pi)
        tilt_x, tilt_g = rng.normal(0.0, math.radians(5.0), 2)
        body = ((1.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.0, -1.0, 0.0))  # body short axis -> y
        r = geo.matmul(geo.rotation(geo.Y, yaw), body)
        r = geo.matmul(geo.rotation(geo.X, tilt_x), geo.matmul(geo.rotation(geo.G, tilt_g), r))
        self.orientation = geo.orthonormalise(r)
        self._tex_uv = (float(rng.uniform(0, 100)), float(rng.uniform(0, 100)))
        self._tex_angle = float(rng.uniform(0, 2 * math.pi))
        self._log(world, f"buried at ({self.position_mm[0]:.1f}, {self.position_mm[1]:.1f}, "
                         f"{self.position_mm[2]:.1f}) mm")

    @property
    def width_mm(self) -> float:
        """The opening at which both fingers touch it now (its width plus stuck grains)."""
        return self._geometry()[0] + self._standoff_mm

    def _geometry(self) -> tuple[float, float]:
        """(width without grains, |grad w| over turns) of the current orientation, cached:
        the orientation changes only while the fingers move or the object turns."""
        r = self.orientation
        if self._geom_key is not r:
            slope = math.hypot(self.shape.width_slope(r, geo.X), self.shape.width_slope(r, geo.Y))
            self._geom_key, self._geom = r, (self.shape.width_mm(r), slope)
        return self._geom

    _geom_key: geo.Mat3 | None = None
    _geom: tuple[float, float] = (0.0, 0.0)

    def _slope(self) -> float:
        return self._geometry()[1]

    @property
    def held(self) -> bool:
        return self.state == "held"

    def grip_load(self, world: World) -> GripLoad | None:
        """Its width and stiffness while it lies between the fingers."""
        if self.state == "held" or (self._between and self.state in ("buried", "resting")):
            return world.series_load(self.width_mm, self._k_obj)
        return None

    def step(self, world: World, dt_s: float) -> None:
        """Advances burial, grasp, hold (rolling, grains, slip) or fall by ``dt_s``."""
        if self.state == "held":
            self._step_held(world, dt_s)
        elif self.state == "falling":
            self._step_fall(world, dt_s)
        else:
            inside = self._lies_between(world)
            if inside and not self._between and world.gripper.width_mm < self.width_mm:
                # Fingers narrower than the object arrive around it: they push it aside in
                # the rice rather than straddle it.
                inside = False
            self._between = inside
            if inside and world.grip_object is self and world.gripper.force_n > 0:
                self._grasp(world)

    def gel_source(self, world: World) -> GelSource | None:
        """A capture of the held object's press on the gel (None while it does not press)."""
        if self.state != "held":
            return None
        indent = world.gel_indent_mm(self)
        if indent <= 0.0:
            return None
        return self._capture(world, indent).render

    # ------------------------------------------------------------------ frames

    def _tool_axes(self, world: World) -> tuple[geo.Vec3, geo.Vec3, geo.Vec3] | None:
        """Base-frame directions of the wrist's g, y, x axes; None unless pointing down."""
        p = world.arm.pose
        key = (p[3], p[4], p[5])
        if key != self._axes_key:
            self._axes_key, self._axes = key, self._compute_axes(*key)
        return self._axes

    _axes_key: tuple[float, float, float] | None = None
    _axes: tuple[geo.Vec3, geo.Vec3, geo.Vec3] | None = None

    @staticmethod
    def _compute_axes(rx_deg: float, ry_deg: float,
                      rz_deg: float) -> tuple[geo.Vec3, geo.Vec3, geo.Vec3] | None:
        rx, ry, rz = math.radians(rx_deg), math.radians(ry_deg), math.radians(rz_deg)
        angle = math.sqrt(rx * rx + ry * ry + rz * rz)
        if angle < 1e-12:
            return None
        k = (rx / angle, ry / angle, rz / angle)
        c, s = math.cos(angle), math.sin(angle)

        def rot(v: geo.Vec3) -> geo.Vec3:
            kv = k[0] * v[0] + k[1] * v[1] + k[2] * v[2]
            cross = (k[1] * v[2] - k[2] * v[1], k[2] * v[0] - k[0] * v[2],
                     k[0] * v[1] - k[1] * v[0])
            return tuple(c * v[i] + s * cross[i] + (1 - c) * kv * k[i]
                         for i in range(3))  # type: ignore[return-value]

        tz = rot((0.0, 0.0, 1.0))
        if -tz[2] < POINTING_DOWN_COS:
            return None
        tx = rot((1.0, 0.0, 0.0))
        ty = rot((0.0, 1.0, 0.0))
        return tx, tz, (-ty[0], -ty[1], -ty[2])

    def _relative(self, world: World) -> tuple[float, float, float] | None:
        axes = self._tool_axes(world)
        if axes is None:
            return None
        p = world.arm.pose
        d = (self.position_mm[0] - p[0], self.position_mm[1] - p[1], self.position_mm[2] - p[2])
        return tuple(sum(a[i] * d[i] for i in range(3)) for a in axes)  # type: ignore[return-value]

    def _lies_between(self, world: World) -> bool:
        p = world.arm.pose
        reach = 40.0 + self.spec.size_mm[0]
        if abs(p[0] - self.position_mm[0]) > reach or abs(p[1] - self.position_mm[1]) > reach \
                or abs(p[2] - self.position_mm[2]) > reach:
            return False
        rel = self._relative(world)
        if rel is None:
            return False
        g, y, x = rel
        if abs(g) > world.gripper.width_mm / 2:
            return False
        ey, ex = self.shape.contact_offset_mm(self.orientation)
        return abs(y + ey) <= FACE_HALF_MM[1] and abs(x + ex) <= FACE_HALF_MM[0]

    # ------------------------------------------------------------------ grasp

    def _grasp(self, world: World) -> None:
        rel = self._relative(world)
        assert rel is not None
        _, along, across = rel
        in_rice = self._in_rice(world)
        self.orientation = self.shape.settle(self.orientation, self.friction(FRICTION_REF_N))
        self._along_mm, self._across_mm = along, across
        f = world.fingers.position
        self._fingers = (f["left_mm"], f["right_mm"], f["left_deg"], f["right_deg"])
        self._gel_angle_rad = 0.0
        self._gel_shift_mm = 0.0
        self._rel_mm = f["left_mm"] - f["right_mm"]
        self._stroke_start, self._stroke_dir = self._rel_mm, 0
        self._slip_speed_mm_s = 0.0
        if in_rice:
            self._trap_grains()
        self._update_grain_contact()
        self.state = "held"
        self.outcome = None
        self._log(world, f"grasped at {world.gripper.width_mm:.2f} mm, {len(self.grains)} "
                         f"grains trapped")

    def _trap_grains(self) -> None:
        assert self._rng_grains is not None
        m = self.media
        r1, r2 = self._curvatureradii_mm()
        thickness = m.grain_size_mm[2]
        f = self._flatten
        ry, rx = math.sqrt(2 * r1 * f * thickness), math.sqrt(2 * r2 * f * thickness)
        area = math.pi * rx * ry
        footprint = math.pi * m.grain_size_mm[0] * m.grain_size_mm[1] / 4
        mean = self.spec.grain_adhesion * m.grain_packing * area / footprint
        rng = self._rng_grains
        count = int(rng.poisson(mean))
        cx, cy = self._contact_on_gel()
        grains = []
        for _ in range(count):
            rad = math.sqrt(rng.random())
            ang = rng.uniform(0, 2 * math.pi)
            grains.append(Grain(cx + rx * rad * math.cos(ang), cy + ry * rad * math.sin(ang),
                                float(rng.uniform(0, 180))))
        self.grains = grains
        self.grains_trapped = count

    def place_grains(self, count: int, rng: np.random.Generator) -> None:
        """Puts ``count`` grains in the bearing zone of the current contact (data sets)."""
        m = self.media
        r1, r2 = self._curvatureradii_mm()
        f = self._flatten
        relief = m.grain_relief_mm + 0.3
        ry, rx = math.sqrt(2 * r1 * f * relief), math.sqrt(2 * r2 * f * relief)
        cx, cy = self._contact_on_gel()
        self.grains = []
        for _ in range(count):
            rad = math.sqrt(rng.random())
            ang = rng.uniform(0, 2 * math.pi)
            self.grains.append(Grain(cx + rx * rad * math.cos(ang),
                                     cy + ry * rad * math.sin(ang), float(rng.uniform(0, 180))))
        self.grains_trapped = count
        self._update_grain_contact()

    def _curvatureradii_mm(self) -> tuple[float, float]:
        """Radii of curvature (along y, across x) of the surface at the gel contact."""
        r = self.orientation
        return radii_mm(Surface(inverse_moment(self.shape, r), self.shape.support_mm(r),
                                  self.shape.contact_offset_mm(r)))

    # ------------------------------------------------------------------ hold

    def _in_rice(self, world: World) -> bool:
        x, y, z = self.position_mm
        return world.cell.in_bin_footprint(x, y) and z < self.media.surface_z_mm

    def _contact_on_gel(self) -> tuple[float, float]:
        """Support point on the gel, gel frame (x across, y along), mm."""
        ey, ex = self.shape.contact_offset_mm(self.orientation)
        y = self._along_mm + ey - self._gel_shift_mm
        x = self._across_mm + ex
        if self._gel_angle_rad:
            c, s = math.cos(self._gel_angle_rad), math.sin(self._gel_angle_rad)
            x, y = c * x + s * y, -s * x + c * y
        return x, y

    def _step_held(self, world: World, dt_s: float) -> None:
        f = world.fingers.position
        left, right, left_deg, right_deg = (f["left_mm"], f["right_mm"], f["left_deg"],
                                            f["right_deg"])
        d_left, d_right = left - self._fingers[0], right - self._fingers[1]
        d_ldeg, d_rdeg = left_deg - self._fingers[2], right_deg - self._fingers[3]
        self._fingers = (left, right, left_deg, right_deg)
        if d_left or d_right:
            self._roll(d_left, d_right)
        if d_ldeg or d_rdeg:
            twist = math.radians(d_ldeg + d_rdeg) / 2
            self.orientation = geo.matmul(geo.rotation(geo.G, twist), self.orientation)
            self._gel_angle_rad += math.radians(d_ldeg)
            self._tex_angle += math.radians(d_rdeg - d_ldeg) / 2
        self._track_stroke(left - right)

        width = self.width_mm
        gripper = world.gripper
        if gripper.width_mm > width + RELEASE_GAP_MM and gripper.speed_mm_s > 0.0:
            self._let_go(world, "released", "the gripper opened")
            return
        force = self._squeeze_force_n(world, width)
        slope = self._slope()
        mu = self.friction(force)
        turns, width_before = 0, width
        while force > 0.0 and slope > mu * width and turns < 3:
            # The squeeze couple beats the friction couple: the object turns (slipping at
            # both contacts, a pure rotation) to the nearest orientation friction holds at
            # the force that remains.
            self.orientation = self.shape.settle(self.orientation, mu)
            width = self.width_mm
            force = self._squeeze_force_n(world, width)
            slope = self._slope()
            mu = self.friction(force)
            turns += 1
        if turns:
            if force <= 0.0:
                self._cause = "squeezed out"
            if abs(width - width_before) > 0.05 or force <= 0.0:
                self._log(world, f"turned in the grip from width {width_before:.2f} to "
                                 f"{width:.2f} mm{' and lost contact' if force <= 0.0 else ''}")
        elif force > 0.0:
            self._cause = ""
        # Along the fingers the contacts carry the load with what friction the squeeze
        # couple leaves them (T/2 + F dw/dphi / w <= mu F at each contact); packed rice
        # around the object holds it too.
        load, confinement = self._vertical_load_n(world)
        couple = 2.0 * force * slope / width
        resistance = max(0.0, 2.0 * force * mu - couple) + confinement
        if load > resistance:
            accel = (load - resistance) / self.spec.mass_kg * 1e3  # N/kg = m/s^2 -> mm/s^2
            self._slip_speed_mm_s += min(accel, G_MM_S2) * dt_s
            self._along_mm += self._slip_speed_mm_s * dt_s
            if not self._cause:
                self._cause = "squeezed out" if couple > load else "dropped"
        else:
            self._slip_speed_mm_s = 0.0
        x, y = self._contact_on_gel()
        if abs(y) > FACE_HALF_MM[1] or abs(x) > FACE_HALF_MM[0]:
            self._let_go(world, self._cause or "dropped", f"contact left the finger face at "
                                                          f"({x:.1f}, {y:.1f}) mm")
            return
        self._follow_tcp(world)

    def _roll(self, d_left: float, d_right: float) -> None:
        h = self.shape.width_mm(self.orientation) / 2
        angle = (d_left - d_right) / (2.0 * h)
        self.orientation = geo.matmul(geo.rotation(geo.X, angle), self.orientation)
        self._along_mm += (d_left + d_right) / 2.0
        self._gel_shift_mm += d_left
        u, v = self._tex_uv
        self._tex_uv = (u, v + h * angle)
        self._rolled_rad += abs(angle)
        if self._rolled_rad > 1.0:
            self.orientation = geo.orthonormalise(self.orientation)
            self._rolled_rad = 0.0

    def _track_stroke(self, rel: float) -> None:
        step = rel - self._rel_mm
        self._rel_mm = rel
        direction = (step > 1e-9) - (step < -1e-9)
        if direction == 0:
            if self._stroke_dir != 0 and abs(rel - self._stroke_start) > 0.2:
                self._end_stroke(rel)
            self._stroke_dir = 0
            self._stroke_start = rel
            return
        if self._stroke_dir not in (0, direction):
            self._end_stroke(rel - step)
            self._stroke_start = rel - step
        elif self._stroke_dir == 0:
            self._stroke_start = rel - step
        self._stroke_dir = direction

    def _end_stroke(self, rel_end: float) -> None:
        stroke_mm = abs(rel_end - self._stroke_start) / 2.0
        self._stroke_start = rel_end
        self.strokes += 1
        if not self.grains or self._rng_grains is None:
            return
        width = self.shape.width_mm(self.orientation)
        p = (1.0 - self.spec.grain_adhesion) * (
            1.0 - math.exp(-self.media.rub_removal_rate * stroke_mm / width))
        keep = self._rng_grains.random(len(self.grains)) >= p
        self.grains = [g for g, k in zip(self.grains, keep, strict=True) if k]
        self._update_grain_contact()

    def _update_grain_contact(self) -> None:
        """Grains that bear (the object's surface at them is within their relief of the
        gel plane) set the standoff and the friction."""
        relief = self.media.grain_relief_mm
        if not self.grains or relief <= 0:
            bearing = 0
        else:
            n = inverse_moment(self.shape, self.orientation)
            h = self.shape.support_mm(self.orientation)
            ey, ex = self.shape.contact_offset_mm(self.orientation)
            cx, cy = self._contact_on_gel()
            bearing = 0
            for g in self.grains:
                dx, dy = to_wrist(g.x_mm - cx, g.y_mm - cy, self._gel_angle_rad)
                pg = surface_g(n, ey + dy / math.sqrt(self._flatten),
                                ex + dx / math.sqrt(self._flatten))
                if pg is not None and h - pg < relief:
                    bearing += 1
        self._share = min(1.0, bearing / BEARING_GRAINS)
        self._standoff_mm = relief * self._share

    def friction(self, force_n: float) -> float:
        """Friction coefficient of the contacts at normal force ``force_n``: the surface's
        own (falling with load, :data:`FRICTION_EXPONENT`) mixed with the grains' by the
        share of the load they bear."""
        own = self.spec.friction * min(FRICTION_MAX_GAIN, (max(force_n, 1e-9) / FRICTION_REF_N)
                                       ** -FRICTION_EXPONENT)
        return own * (1.0 - self._share) + self.media.grain_friction * self._share

    def _squeeze_force_n(self, world: World, width_mm: float) -> float:
        """The contact force for the object's width now and the WSG's opening (the WSG's own
        figure lags by a step when the object turns or grains leave)."""
        if world.grip_object is not self:
            return 0.0
        squeeze = width_mm - world.gripper.width_mm
        if squeeze <= 0.0:
            return 0.0
        stiffness = world.series_load(width_mm, self._k_obj).stiffness_n_per_mm
        return min(squeeze * stiffness, world.gripper.config.grasp_force_n)

    def _vertical_load_n(self, world: World) -> tuple[float, float]:
        """(load, confinement): what friction must carry along the fingers (the weight out of
        the rice; the rice's drag while pulled up through it) and what the packed rice adds
        to hold it in place while it is not pulled up."""
        x, y, z = self.position_mm
        depth = self.media.surface_z_mm - z
        if world.cell.in_bin_footprint(x, y) and depth > 0:
            a = self.spec.semi_axes_mm
            area_m2 = math.pi * a[0] * a[1] * 1e-6
            drag = (self.media.drag_coefficient * self.media.bulk_density_kg_m3 * 9.81
                    * depth * 1e-3 * area_m2)
            return (drag, 0.0) if world.arm.velocity[2] > 0 else (0.0, drag)
        return self.spec.mass_kg * 9.81, 0.0

    def _follow_tcp(self, world: World) -> None:
        axes = self._tool_axes(world)
        p = world.arm.pose
        if axes is None:
            return
        _, ay, ax = axes
        a, c = self._along_mm, self._across_mm
        self.position_mm = [p[0] + ay[0] * a + ax[0] * c, p[1] + ay[1] * a + ax[1] * c,
                            p[2] + ay[2] * a + ax[2] * c]

    def _let_go(self, world: World, outcome: str, detail: str) -> None:
        self.outcome = outcome
        self._slip_speed_mm_s = 0.0
        if self._in_rice(world):
            self.state = "buried"
        else:
            self.state = "falling"
            self._fall_speed_mm_s = 0.0
        self._between = False
        self._log(world, f"{outcome}: {detail}")

    def _step_fall(self, world: World, dt_s: float) -> None:
        self._fall_speed_mm_s += G_MM_S2 * dt_s
        x, y, z = self.position_mm
        z -= self._fall_speed_mm_s * dt_s
        if world.cell.in_bin_footprint(x, y):
            floor = self.media.surface_z_mm
        else:
            floor = world.cell.table_z_mm + self.spec.semi_axes_mm[2]
        if z <= floor:
            z = floor
            self.state = "resting"
            self._log(world, f"came to rest at z = {z:.1f} mm")
        self.position_mm[2] = z

    def _log(self, world: World, text: str) -> None:
        self.log.append((world.time_s, text))

    # ------------------------------------------------------------------ capture

    def _capture(self, world: World, indent_mm: float, *, textured: bool = True) -> Capture:
        c = world.config.contact
        return Capture(
            spec=self.spec, name=self.name, media=self.media, body=self.shape, orientation=self.orientation,
            contact_mm=self._contact_on_gel(),
            gel_angle_rad=self._gel_angle_rad,
            indent_mm=float(indent_mm),
            standoff_mm=self._standoff_mm,
            flatten=self._flatten,
            texture_uv_mm=self._tex_uv,
            texture_angle_rad=self._tex_angle,
            grains=tuple(self.grains),
            shape=world.sensor_shape, mm_per_px=world.mm_per_px,
            max_indent_mm=c.gel_max_indent_mm,
            textured=textured,
        )


# ---------------------------------------------------------------------------- config hooks


class BuriedItem(SceneItem):
    """``sim.object: NAME`` for a catalogue entry, as the resolver makes it (never written)."""

    name: Text = Field(description="the catalogue entry's name")
    spec: ObjectSpec = Field(description="the catalogue entry")
    media: MediaSpec = Field(description="the rice it is buried in")


@register_object_type("buried_object", BuriedItem, listed=False)
def _make(item: BuriedItem) -> SceneObject:
    return BuriedObject(item.spec, item.media, item.name)


@register_object_resolver
def _resolve(settings: Any, name: str) -> SceneItem | None:
    """``sim.object: NAME`` for a name in the ``objects:`` catalogue."""
    spec = settings.objects.get(name)
    if spec is None:
        return None
    # Made of checked sections: nothing to check again (and no validator to build for it).
    return BuriedItem.model_construct(type="buried_object", name=name, spec=spec, media=settings.media)


__all__ = ["BuriedObject"]
