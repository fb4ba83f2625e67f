"""The credit card in the simulated cell: scooped, turned over, explored, rotated, inserted.

A fixture of the cell (``sim.card.present``), stepped by the world like a scene object but not
one of ``world.objects``. Its pose is a rigid frame in the base frame: the centre ``P``, the
printed x axis ``ex`` (along the long edge, left to right as the digits read) and the printed y
axis ``ey`` (toward the bottom edge, below the number line). Its life:

- **flat** on the table, the face chosen by ``digits_up_probability`` up, its centre at
  ``start_center_mm`` plus a seeded offset within ``start_range_mm`` (the paper's assumption:
  within a range under the gripper), its long edge along the base x axis.
- **the scoop.** The fingers straddle the card (the gripper points down, the card lies within the
  opening and under the fingers along its long edge) and the nail's tip is on the card's edge:
  ``0 < d < thickness``, where ``d`` is the tip's height over the table (TCP height minus
  ``nail_tip_below_tcp_mm``). The closing jaws centre the card and then push it. At that
  moment the free-body model (:mod:`drivers.sim.card.physics`, eqs. 7 to 10) is evaluated at the
  nail's push (the WSG's force limit), the GelSight finger's servo angle as theta: if M_all > 0
  the card turns up as the jaws close (its extent across them follows the opening) until it
  stands between the fingers; otherwise it stays flat, clamped across its width, and the WSG
  stalls there. If the GelSight finger moves (actuator or servo) while the card is pushed, the
  card slides away from under it and the scoop is lost. After the turn the face that was up
  faces the gel; the card stands on its long edge, lifted a seeded ``settle_lift_mm``.
- **in hand** the grip level follows the WSG's opening ``w`` against the card's thickness
  ``t`` (embossed): ``w < t`` held (the card moves with the tool; the table or the reader's top
  push it up in the grasp); ``w <= t + pin_gap_mm`` pinned (it pivots about the gel's centre:
  in the air it swings under gravity until its centre of mass hangs below the grasp point, and
  landing on the table squares it onto an edge, if it is tilted by at most
  ``settle_max_tilt_deg``, else it tips over); ``w <= t + stand_gap_mm`` loose (it stands on
  the table, leaning on the fingers; in the air it falls); wider, it falls over.
- **pushes:** while the card stands loose or pinned between the fingers, the fingers slide along
  it as the arm moves and drag it by a seeded share ``push_slip`` of the motion: the grasp
  point moves along the card by the commanded step, less slip.
- **the reader:** when the card's lower edge reaches the slot's opening over the reader, it goes
  in only if both lower corners lie within the slot (56 x 1.5 mm: for a 54 mm card, 1 mm either
  side); otherwise it jams on the slot's edge (the reader's top then holds it up and it slides
  in the grasp) and the event says by how much it missed. Let go inside the slot it stays
  inserted.

**Variance** (``sim.card.variance``, on by default; the ranges in ``sim.card.spread``): per
trial, from its seed and a stream of its own (the nominal draws stay those of a world without
it), the card's thickness and relief, the nail's and the table's friction (factors of the
nominal ones), its start offset and yaw (the closing jaws square it), the gel's mounting
offset (where the gel's centre sits on the tool) and true mm per pixel (the scale the gel's
map is drawn at; the sensor reports the nominal one), the TCP's calibration error (the true TCP
is off by ``R e - R_taught e``: nothing in the taught orientation, twice ``e`` with the wrist
turned by 180 degrees), the arm's repeatability (drawn each time the arm comes to rest), the
taught table height's error, and a slip in every push and release. The squeezing jaws put a
standing card on their centre line. The reader's slot takes one face (``slot_face``) and one
leading edge (``slot_edge``); the other face or another edge jams.

The gel sees the card's face through :func:`drivers.sim.contact.embossed_card`: the raised
digits where the digit face touches, a flat contact for the back. ``step()`` does arithmetic on
a few vectors only; the map is built from a frozen capture when a frame is read.
"""

from __future__ import annotations

import functools
import math
from typing import TYPE_CHECKING

import numpy as np

from drivers.sim import contact
from drivers.sim.card.config import CardSimConfig
from drivers.sim.card.physics import scoop_forces
from drivers.sim.scene import GelSource, SceneObject, World

if TYPE_CHECKING:
    from drivers.sim.cell import Cell
    from drivers.sim.gripper import GripLoad

POINTING_DOWN_COS = math.cos(math.radians(15.0))
FINGER_HALF_WIDTH_MM = 10.0
"""Half the fingers' width along the card's long edge: that much of the edge must be under them."""
TOUCH_MM = 0.3
"""A lower edge within this of a surface rests on it."""
PINNED_PRESS_MM = -0.2
"""A pinned card's face is this far off the gel: only the embossed digits' tops touch."""
EDGE_OUTWARD = {"left": (-1, 0), "right": (1, 0), "top": (0, -1), "bottom": (0, 1)}
"""Each printed edge's outward direction as (along ex, along ey)."""


def rotation(rotvec_deg: tuple[float, float, float] | list[float]) -> np.ndarray:
    """The rotation matrix of a rotation vector in degrees (Rodrigues)."""
    v = np.radians(np.asarray(rotvec_deg, float))
    angle = float(np.linalg.norm(v))
    if angle < 1e-12:
        return np.eye(3)
    k = v / angle
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * kx + (1.0 - math.cos(angle)) * (kx @ kx)


TAUGHT_ROT = rotation((180.0, 0.0, 0.0))
"""The tool's orientation when the table and the reader were taught: pointing down, unturned."""


@functools.lru_cache(maxsize=16)
def _card_map(
    face: str,
    centre: tuple[float, float],
    angle_deg: float,
    press_mm: float,
    size_mm: tuple[float, float],
    shape: tuple[int, int],
    mm_per_px: float,
) -> np.ndarray:
    """The card's indentation map (read-only; shared by the frames of a card held still)."""
    out = contact.embossed_card(
        face,
        centre,
        angle_deg,
        press_mm,
        recess_mm=0.0,
        card_size_mm=size_mm,
        shape=shape,
        mm_per_px=mm_per_px,
    )
    out.setflags(write=False)
    return out


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    # np.cross costs ten times this on 3-vectors (axis handling), and it runs every step.
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _wrap_deg(a: float) -> float:
    return (a + 180.0) % 360.0 - 180.0


class Card(SceneObject):
    """The credit card (see the module docstring)."""

    name = "card"

    def __init__(self, config: CardSimConfig) -> None:
        self.config = config
        self.mode = "flat"  # flat | turning | clamped | hand | dropped | inserted
        self.outcome: str | None = None
        self.log: list[tuple[float, str]] = []
        self.digits_up = True
        self.P = np.zeros(3)
        self.ex = np.array([1.0, 0.0, 0.0])
        self.ey = np.array([0.0, -1.0, 0.0])
        self.attached = False
        self.level = "open"
        self.moment_n_mm: float | None = None
        self.slid = False
        self.in_slot = False
        self.jammed = False
        self.miss_mm: float | None = None
        self._t_P = np.zeros(3)
        self._t_ex = np.zeros(3)
        self._t_ey = np.zeros(3)
        self._fingers0 = (0.0, 0.0)
        self._slip = 0.0
        self._last_tcp: np.ndarray | None = None
        self._rng: np.random.Generator | None = None
        self._tool_cache: tuple[tuple[float, ...], np.ndarray, np.ndarray] | None = None
        # What the variance draws (the nominal values with it off; see draw_variance()).
        self.h_mm = config.thickness_mm
        self.t_mm = config.emboss_thickness_mm
        self.mu_nail = config.mu_nail
        self.mu_table = config.mu_table
        self.yaw_deg = 0.0
        self.gel_offset_mm = (0.0, 0.0)
        self.scale = 1.0
        self.tcp_error_mm = np.zeros(3)
        self.nail_error_mm = 0.0
        self._gel = np.array([0.0, 0.0, -config.gel_center_above_tcp_mm])
        self._jitter = np.zeros(3)
        self._arm_was_moving = False
        self._vrng: np.random.Generator | None = None

    # ------------------------------------------------------------------ set-up

    def attach(self, world: World) -> None:
        """Places the card at a seeded pose and side within the configured range."""
        c = self.config
        self._rng = rng = world.rng("card")
        dx = float(rng.uniform(-c.start_range_mm[0], c.start_range_mm[0]))
        dy = float(rng.uniform(-c.start_range_mm[1], c.start_range_mm[1]))
        self.digits_up = bool(rng.random() < c.digits_up_probability)
        if c.variance:
            # Its own stream: the nominal draws above stay those of a world without variance.
            self._vrng = world.rng("card.variance")
            dx, dy = self.draw_variance(self._vrng)
        table = world.cell.table_z_mm
        self.P = np.array([c.start_center_mm[0] + dx, c.start_center_mm[1] + dy, table + self.h_mm / 2])
        # Turned over about its short axis when the back is up, so the printed x reverses.
        yaw = math.radians(self.yaw_deg)
        along = np.array([math.cos(yaw), math.sin(yaw), 0.0])
        self.ex = along if self.digits_up else -along
        self.ey = np.array([math.sin(yaw), -math.cos(yaw), 0.0])
        self._note(
            world,
            f"on the table at [{self.P[0]:.1f}, {self.P[1]:.1f}] mm, yaw {self.yaw_deg:+.1f} deg, "
            f"{'digits' if self.digits_up else 'back'} up",
        )

    def draw_variance(self, rng: np.random.Generator) -> tuple[float, float]:
        """Draws this trial's cell (``sim.card.spread``); returns the start offset (x, y), mm."""
        v = self.config.spread
        self.h_mm = float(rng.uniform(*v.thickness_mm))
        self.t_mm = self.h_mm + float(rng.uniform(*v.emboss_relief_mm))
        self.mu_nail = self.config.mu_nail * float(rng.uniform(*v.mu_nail_factor))
        self.mu_table = self.config.mu_table * float(rng.uniform(*v.mu_table_factor))
        self.yaw_deg = float(rng.uniform(-v.yaw_deg, v.yaw_deg))
        ox, oz = (float(rng.uniform(-r, r)) for r in v.gel_offset_mm)
        self.gel_offset_mm = (ox, oz)
        self._gel = np.array([ox, 0.0, -self.config.gel_center_above_tcp_mm + oz])
        self.scale = 1.0 + float(rng.uniform(-v.mm_per_px_error, v.mm_per_px_error))
        e = v.tcp_error_mm
        self.tcp_error_mm = np.array([rng.uniform(-e, e), rng.uniform(-e, e), 0.0])
        self.nail_error_mm = float(rng.uniform(-v.nail_height_error_mm, v.nail_height_error_mm))
        dx = float(rng.uniform(-v.start_range_mm[0], v.start_range_mm[0]))
        dy = float(rng.uniform(-v.start_range_mm[1], v.start_range_mm[1]))
        return dx, dy

    def variance_summary(self) -> dict[str, float]:
        """What this trial's cell drew (for the event log and the tests)."""
        return {
            "thickness_mm": round(self.h_mm, 3), "emboss_mm": round(self.t_mm, 3),
            "mu_nail": round(self.mu_nail, 3), "mu_table": round(self.mu_table, 3),
            "yaw_deg": round(self.yaw_deg, 2), "gel_offset_x_mm": round(self.gel_offset_mm[0], 3),
            "gel_offset_z_mm": round(self.gel_offset_mm[1], 3), "scale": round(self.scale, 4),
            "tcp_error_x_mm": round(float(self.tcp_error_mm[0]), 3),
            "tcp_error_y_mm": round(float(self.tcp_error_mm[1]), 3),
        }

    def _note(self, world: World, what: str) -> None:
        self.log.append((world.time_s, what))
        world.emit({"kind": "card", "detail": what})

    # ------------------------------------------------------------------ geometry

    def _tool(self, world: World) -> tuple[np.ndarray, np.ndarray]:
        """The true TCP's position and rotation now (cached while the pose stays the same).

        The TCP's calibration error ``e`` (tool frame) cancels for poses taught with the tool
        pointing down unturned (the table, the reader): the true TCP is off the commanded one by
        ``R e - R_taught e``, which only a wrist turn makes non-zero. The repeatability error is
        drawn anew each time the arm comes to rest."""
        arm = world.arm
        if self._vrng is not None and self._arm_was_moving and not arm.moving:
            r = self.config.spread.repeatability_mm
            self._jitter = self._vrng.uniform(-r, r, 3)
            self._tool_cache = None
        self._arm_was_moving = bool(arm.moving)
        pose = tuple(arm.pose)
        if self._tool_cache is None or self._tool_cache[0] != pose:
            rot = rotation(pose[3:])
            pos = np.array(pose[:3], float)
            if self._vrng is not None:
                pos = pos + rot @ self.tcp_error_mm - TAUGHT_ROT @ self.tcp_error_mm + self._jitter
            self._tool_cache = (pose, pos, rot)
        return self._tool_cache[1], self._tool_cache[2]

    @property
    def _t(self) -> float:
        return self.t_mm

    def corners(self) -> np.ndarray:
        """The card's four corners in the base frame (4 x 3)."""
        hl, hw = self.config.size_mm[0] / 2, self.config.size_mm[1] / 2
        return np.array([self.P + sx * hl * self.ex + sy * hw * self.ey for sx in (-1, 1) for sy in (-1, 1)])

    def tool(self, world: World) -> tuple[np.ndarray, np.ndarray]:
        """The true TCP's position and rotation (what the gel and the fingers follow)."""
        return self._tool(world)

    def in_image(self, world: World, point: np.ndarray) -> tuple[float, float]:
        """Where a point of the cell lies in the gel's image, mm from its centre (x, y)."""
        tcp, rot = self._tool(world)
        p = rot.T @ (point - tcp) - self._gel
        return float(p[0]), float(p[2])

    def image_pose(self, world: World) -> tuple[tuple[float, float], float, int]:
        """``(centre_mm, phi_deg, m)``: the card as the gel sees it. Image x is the tool's x,
        image y the tool's z (down), origin at the gel's centre; the printed x axis appears
        along ``m * (cos phi, sin phi)``; ``m`` is +1 when the digit face looks at the gel."""
        tcp, rot = self._tool(world)
        p = rot.T @ (self.P - tcp) - self._gel
        ex, ey = rot.T @ self.ex, rot.T @ self.ey
        m = 1 if ex[0] * ey[2] - ex[2] * ey[0] > 0 else -1
        phi = math.degrees(math.atan2(m * ex[2], m * ex[0]))
        return (float(p[0]), float(p[2])), phi, m

    def grasp_point_mm(self, world: World) -> tuple[float, float]:
        """Where the gel's centre lies on the card, in printed coordinates from its centre."""
        tcp, rot = self._tool(world)
        gel = tcp + rot @ self._gel
        d = gel - self.P
        return float(d @ self.ex), float(d @ self.ey)

    def _between_fingers(self, world: World, *, aligned: bool = True) -> bool:
        """The gel's centre lies over the card and the card between the jaws; ``aligned`` also
        asks that the card's plane faces the jaws (to be gripped). A card standing loose
        between opened fingers stays there while the wrist turns about it (the flip)."""
        tcp, rot = self._tool(world)
        normal = _cross(self.ex, self.ey)
        if aligned and abs(float(normal @ rot[:, 1])) < 0.95:
            return False
        # The jaws' centre line, not the gel's centre: where the gel sits on its finger does
        # not move the finger.
        if abs(float((tcp - self.P) @ normal)) > max(world.gripper.width_mm, self._t) / 2 + 2.0:
            return False
        a, b = self.grasp_point_mm(world)
        hl, hw = self.config.size_mm[0] / 2, self.config.size_mm[1] / 2
        return abs(a) <= hl - 1.0 and abs(b) <= hw - 1.0

    def _floor_z(self, world: World, corners: np.ndarray) -> float:
        """The surface under the card's lower edge: the table, or the reader's top unless the
        card has gone into the slot (decided when its edge first reaches the opening)."""
        cell = world.cell
        r = cell.config.card_reader
        low = corners[np.argsort(corners[:, 2])[:2]]
        local = [cell.reader_local(*c) for c in low]
        over = all(abs(u) < r.body_mm[0] / 2 and abs(v) < r.body_mm[1] / 2 for u, v, _ in local)
        if not over:
            self.in_slot = self.jammed = False
            return cell.table_z_mm
        if self.in_slot:
            return r.pose.z_mm - r.body_mm[2]
        if self.jammed:
            return r.pose.z_mm
        if min(w for _, _, w in local) > TOUCH_MM:
            return r.pose.z_mm  # still above the opening
        half_len, half_w = r.slot_mm[0] / 2, (r.slot_mm[1] - self._t) / 2
        lateral = max(abs(u) for u, _, _ in local) - half_len
        across = max(abs(v) for _, v, _ in local) - half_w
        centre = sum(u for u, _, _ in local) / 2
        wrong = self._wrong_way(cell)
        if wrong is not None:
            self.jammed = True
            self.miss_mm = 0.0
            self._note(world, f"jammed on the slot's edge: {wrong}")
            return r.pose.z_mm
        if lateral <= 0 and across <= 0:
            self.in_slot = True
            self._note(world, f"entering the slot {centre:+.2f} mm off its centre")
            return r.pose.z_mm - r.body_mm[2]
        self.jammed = True
        self.miss_mm = max(lateral, across)
        if lateral > 0:
            where = (f"its edge is {centre:+.2f} mm off the slot's centre, {lateral:.2f} mm beyond the "
                     f"slot's end (clearance +-{half_len - self.config.size_mm[1] / 2:.2f} mm)")
        else:
            where = f"{across:.2f} mm off across the slot (clearance +-{half_w:.2f} mm)"
        self._note(world, f"jammed on the slot's edge: {where}")
        return r.pose.z_mm

    def _wrong_way(self, cell: Cell) -> str | None:
        """Why the slot refuses the card's face or leading edge (None: the right way round)."""
        c = self.config
        edges = {name: a * self.ex + b * self.ey for name, (a, b) in EDGE_OUTWARD.items()}
        leading = min(edges, key=lambda name: float(edges[name][2]))
        if leading != c.slot_edge:
            return f"the {leading} edge leads, the slot takes the {c.slot_edge} edge first"
        digits_normal = -_cross(self.ex, self.ey)  # the digit face's outward normal
        yaw = math.radians(cell.config.card_reader.pose.rz_deg)
        toward = float(digits_normal @ np.array([-math.sin(yaw), math.cos(yaw), 0.0]))
        if (toward > 0) != (c.slot_face == "+y"):
            return f"the digit face looks {'+' if toward > 0 else '-'}y, the slot takes it {c.slot_face}"
        return None

    # ------------------------------------------------------------------ SceneObject

    def grip_load(self, world: World) -> GripLoad | None:
        """The card across the jaws while clamped flat, across its thickness once in hand."""
        c = self.config
        if self.mode == "turning":
            return None  # it yields: its extent across the jaws follows their opening
        if self.mode == "clamped":
            return world.series_load(c.size_mm[1], c.card_stiffness_n_per_mm)
        if self.mode == "hand" and self._between_fingers(world):
            return world.series_load(self._t, c.card_stiffness_n_per_mm)
        return None

    def gel_source(self, world: World) -> GelSource | None:
        """The face at the gel: pressed when held, only the digits' tops when pinned."""
        if self.mode != "hand" or self.level not in ("held", "pinned"):
            return None
        if not self._between_fingers(world):
            return None
        centre, phi, m = self.image_pose(world)
        face = "digits" if m > 0 else "back"
        if self.level == "held":
            press = self.config.gel_press_mm
        elif face == "digits":
            press = PINNED_PRESS_MM
        else:
            return None  # the flat back, held off the gel
        # Rounded to 1 um and 0.001 deg: a card that stays put in the grasp reuses its map.
        return functools.partial(
            _card_map,
            face,
            (round(centre[0], 3), round(centre[1], 3)),
            round(-phi, 3),
            press,
            self.config.size_mm,
            world.sensor_shape,
            world.mm_per_px * self.scale,
        )

    def step(self, world: World, dt_s: float) -> None:
        """Advances the card (see the module docstring)."""
        if self.mode == "flat":
            self._flat(world)
        elif self.mode in ("turning", "clamped"):
            self._scoop(world)
        elif self.mode == "hand":
            self._hand(world, dt_s)

    # ------------------------------------------------------------------ the scoop

    def _extent(self) -> float:
        """Extent across the jaws of the card turned up by ``self._phi``."""
        w, h = self.config.size_mm[1], self.h_mm
        return w * math.cos(self._phi) + h * math.sin(self._phi)

    def _flat(self, world: World) -> None:
        if self.slid:
            return
        c = self.config
        tcp, rot = self._tool(world)
        if float(rot[:, 2] @ np.array([0.0, 0.0, -1.0])) < POINTING_DOWN_COS:
            return
        rel = self.P - tcp
        along, across = float(rel @ rot[:, 0]), float(rel @ rot[:, 1])
        if abs(float(self.ex @ rot[:, 0])) < 0.95:
            return
        d = tcp[2] - c.nail_tip_below_tcp_mm - world.cell.table_z_mm + self.nail_error_mm
        width = world.gripper.width_mm
        if not (0.0 < d < self.h_mm) or abs(along) > c.size_mm[0] / 2 - FINGER_HALF_WIDTH_MM:
            self._outside = True
            return
        # A card turned on the table by yaw spans more across the jaws.
        sin_yaw = min(1.0, abs(float(self.ex @ rot[:, 1])))
        half = (c.size_mm[1] * math.sqrt(1.0 - sin_yaw**2) + c.size_mm[0] * sin_yaw) / 2
        if width / 2 > abs(across) + half:
            self._outside = False  # both jaws clear of the card: a scoop can start
            return
        if getattr(self, "_outside", True) or width > half * 2:
            return  # a jaw came down on the card, or the jaws have not met both edges yet
        if width > c.size_mm[1]:
            # The closing jaws square a turned card against their faces first.
            sign = 1.0 if float(self.ex @ rot[:, 0]) > 0 else -1.0
            self.ex = sign * rot[:, 0].copy()
            self.ey = _cross(np.array([0.0, 0.0, 1.0]), self.ex) * (-1.0 if self.digits_up else 1.0)
            return
        # The jaws meet both edges: the card is centred between them and pushed by the nail.
        self.P = self.P - across * rot[:, 1]
        p = world.fingers.position
        self._fingers0 = (p["left_mm"], p["left_deg"])
        forces = scoop_forces(
            world.gripper.config.grasp_force_n,
            theta_deg=abs(p["left_deg"]),
            d_mm=d,
            length_mm=c.size_mm[1],
            thickness_mm=self.h_mm,
            mu_nail=self.mu_nail,
            mu_table=self.mu_table,
            mass_g=c.mass_g,
        )
        self.moment_n_mm = forces.moment_n_mm
        self._phi = 0.0
        if forces.turns:
            self.mode = "turning"
            self._note(
                world,
                f"the nail pushes at d = {d:.2f} mm: M_all = {forces.moment_n_mm:+.2f} N mm"
                " > 0, the card turns up",
            )
        else:
            self.mode = "clamped"
            self._note(
                world,
                f"the nail pushes at d = {d:.2f} mm: M_all = {forces.moment_n_mm:+.2f} N mm"
                " <= 0, the card stays flat between the jaws",
            )

    def _scoop(self, world: World) -> None:
        c = self.config
        p = world.fingers.position
        if (
            abs(p["left_mm"] - self._fingers0[0]) > c.finger_move_tolerance_mm
            or abs(p["left_deg"] - self._fingers0[1]) > c.finger_move_tolerance_deg
        ):
            _, rot = self._tool(world)
            self.P = self.P + (c.size_mm[1] / 2 + 20.0) * rot[:, 1]
            self.P[2] = world.cell.table_z_mm + self.h_mm / 2
            self.mode, self.slid = "flat", True
            self._note(
                world,
                "the GelSight finger moved during the scoop: the card slid out from between the fingers",
            )
            return
        if self.mode == "clamped":
            return
        w = world.gripper.width_mm
        wide, h = c.size_mm[1], self.h_mm
        radius = math.hypot(wide, h)
        alpha = math.atan2(h, wide)
        if w >= radius:
            return
        self._phi = max(self._phi, min(math.pi / 2, alpha + math.acos(max(-1.0, min(1.0, w / radius)))))
        if self._extent() <= self._t + 1e-6 or self._phi >= math.pi / 2 - 1e-6:
            self._stand_up(world)

    def _stand_up(self, world: World) -> None:
        """The turn is complete: the card stands on its long edge between the fingers."""
        c = self.config
        assert self._rng is not None
        tcp, rot = self._tool(world)
        lift = float(self._rng.uniform(*c.settle_lift_mm))
        along = float((self.P - tcp) @ rot[:, 0])
        centre = tcp + along * rot[:, 0]
        centre[2] = world.cell.table_z_mm + lift + c.size_mm[1] / 2
        self.P = centre
        self.ex = rot[:, 0].copy() if self.digits_up else -rot[:, 0]
        self.ey = np.array([0.0, 0.0, -1.0])
        self.mode = "hand"
        self.level = "held"
        self._grab(world)
        a, b = self.grasp_point_mm(world)
        self._note(
            world,
            f"scooped: standing between the fingers, "
            f"{'digits' if self.digits_up else 'back'} toward the gel, grasped at "
            f"[{a:.1f}, {b:.1f}] mm from its centre",
        )

    # ------------------------------------------------------------------ in hand

    def _grab(self, world: World, *, centre: bool = False) -> None:
        tcp, rot = self._tool(world)
        self._t_P = rot.T @ (self.P - tcp)
        if centre:
            # The WSG's jaws close symmetrically: the card they squeeze ends up on their centre
            # line, wherever it stood between them.
            self._t_P[1] = 0.0
            self.P = tcp + rot @ self._t_P
        self._t_ex, self._t_ey = rot.T @ self.ex, rot.T @ self.ey
        self.attached = True

    def _follow(self, world: World) -> None:
        tcp, rot = self._tool(world)
        self.P = tcp + rot @ self._t_P
        self.ex, self.ey = rot @ self._t_ex, rot @ self._t_ey

    def _grip_level(self, world: World) -> str:
        c = self.config
        w = world.gripper.width_mm
        if not self._between_fingers(world, aligned=self.attached):
            return "open"
        if world.gripper.force_n > 0.0 or w < self._t:
            return "held" if self.attached or self._between_fingers(world) else "loose"
        if w <= self._t + c.pin_gap_mm:
            return "pinned"
        if w <= self._t + c.stand_gap_mm:
            return "loose"
        return "open"

    def _hand(self, world: World, dt_s: float) -> None:
        c = self.config
        tcp, rot = self._tool(world)
        if self.attached:
            self._follow(world)
        level = self._grip_level(world)
        corners = self.corners()
        floor = self._floor_z(world, corners)
        low = float(corners[:, 2].min())
        supported = low <= floor + TOUCH_MM
        if level == "held" or (level == "pinned" and not supported):
            if not self.attached:
                self._grab(world, centre=level == "held")
            if level == "pinned":
                self._swing(world, dt_s)
                self._follow(world)
        elif level in ("pinned", "loose") and supported:
            if self.attached:
                if level == "pinned" and not self._square(world, floor):
                    return  # landed on a corner too steeply: it tipped over
                self.attached = False
                assert self._rng is not None
                if self._vrng is None:
                    self._slip = float(self._rng.uniform(*c.push_slip))
                else:
                    # Let go, the card settles a little off where it was held (no exact offset).
                    v = c.spread
                    self._slip = float(self._vrng.uniform(*v.push_slip))
                    shift = float(self._vrng.uniform(-v.release_slip_mm, v.release_slip_mm))
                    self.P = self.P + shift * rot[:, 0]
            elif self._last_tcp is not None:
                # The fingers slide along the standing card; friction drags it a little.
                step = float((tcp - self._last_tcp) @ rot[:, 0])
                self.P = self.P + self._slip * step * rot[:, 0]
        else:
            self._let_go(world, supported)
            self.level = level
            self._last_tcp = tcp
            return
        self.level = level
        corners = self.corners()
        low = float(corners[:, 2].min())
        if low < floor:
            if self.level == "pinned" and not self._square(world, floor):
                return
            # The surface holds the card up: it slides up in the grasp.
            self.P = self.P + np.array([0.0, 0.0, floor - float(self.corners()[:, 2].min())])
            if self.attached:
                self._grab(world)
        self._last_tcp = tcp

    def _swing(self, world: World, dt_s: float) -> None:
        """Pinned in the air: the card turns about the gel's centre toward hanging straight."""
        pivot = self._gel
        rel = self._t_P - pivot
        beta = _wrap_deg(90.0 - math.degrees(math.atan2(rel[2], rel[0])))
        limit = self.config.swing_speed_deg_s * dt_s
        beta = max(-limit, min(limit, beta))
        if abs(beta) < 1e-9:
            return
        self._rotate_in_plane(math.radians(beta), pivot)

    def _rotate_in_plane(self, beta_rad: float, pivot: np.ndarray) -> None:
        """Turns the card (tool frame) in the gel's plane by ``beta`` (image x toward image y)."""
        cb, sb = math.cos(beta_rad), math.sin(beta_rad)

        def turn(v: np.ndarray) -> np.ndarray:
            return np.array([cb * v[0] - sb * v[2], v[1], sb * v[0] + cb * v[2]])

        self._t_P = pivot + turn(self._t_P - pivot)
        self._t_ex, self._t_ey = turn(self._t_ex), turn(self._t_ey)

    def _square(self, world: World, floor: float) -> bool:
        """A pinned card lands on the table: squared onto an edge if the tilt allows (its lower
        edge then rests on the surface: it slides in the pinned grip), else it tips over
        (False)."""
        if not self.attached:
            return True
        tilt = math.degrees(math.atan2(self._t_ex[2], self._t_ex[0]))
        residual = _wrap_deg(tilt - 90.0 * round(tilt / 90.0))
        if abs(residual) < 1e-6:
            return True
        if abs(residual) > self.config.settle_max_tilt_deg:
            self._drop(world, f"landed on its corner tilted {abs(residual):.0f} deg and fell over")
            return False
        # Squared about the grasp point: the pinned fingers hold the card's place on the gel while
        # it settles onto its edge (then it slides down onto the surface in the grip).
        self._rotate_in_plane(math.radians(-residual), self._gel)
        self._follow(world)
        self.P = self.P + np.array([0.0, 0.0, floor - float(self.corners()[:, 2].min())])
        self._grab(world)
        return True

    def _let_go(self, world: World, supported: bool) -> None:
        if self.in_slot:
            self.mode, self.outcome, self.attached = "inserted", "inserted", False
            self._note(world, "let go in the reader's slot: inserted")
            return
        if supported:
            self._drop(world, "let go while standing: it fell over onto the table")
        else:
            self._drop(world, "let go in the air: it fell")

    def _drop(self, world: World, why: str) -> None:
        self.mode, self.outcome, self.attached, self.level = "dropped", "dropped", False, "open"
        self.P = np.array([self.P[0], self.P[1], world.cell.table_z_mm + self.h_mm / 2])
        self._note(world, f"dropped: {why}")
