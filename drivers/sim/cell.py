"""Static geometry of the simulated cell: table plane, rice bin, card reader.

The fingertips are treated as one point at the TCP. Driving that point more than
``collision_margin_mm`` into a solid (table, bin walls or floor, reader block outside its
slot) is a collision, which the world turns into a protective stop as the UR5e would.
"""

from __future__ import annotations

import math

from drivers.sim.config import CellConfig


class Cell:
    """Answers geometric questions about the cell's fixed parts."""

    def __init__(self, config: CellConfig) -> None:
        self.config = config
        b = config.bin
        self.table_z_mm = config.table_z_mm
        self.bin_floor_z_mm = config.table_z_mm + b.wall_mm
        self.bin_rim_z_mm = config.table_z_mm + b.size_mm[2]
        self.rice_surface_z_mm = self.bin_floor_z_mm + b.rice_depth_mm
        r = config.card_reader
        self._reader_yaw = math.radians(r.pose.rz_deg)

    def in_bin_footprint(self, x_mm: float, y_mm: float) -> bool:
        """True if (x, y) lies inside the bin's inner walls."""
        b = self.config.bin
        return (abs(x_mm - b.center_mm[0]) < b.size_mm[0] / 2
                and abs(y_mm - b.center_mm[1]) < b.size_mm[1] / 2)

    def rice_depth_mm(self, x_mm: float, y_mm: float, z_mm: float) -> float:
        """How deep a point is below the rice surface (0 if not in the rice)."""
        if not self.in_bin_footprint(x_mm, y_mm):
            return 0.0
        return max(0.0, self.rice_surface_z_mm - z_mm)

    def reader_local(self, x_mm: float, y_mm: float, z_mm: float) -> tuple[float, float, float]:
        """A point in the card reader's frame (origin at the slot opening, x along the slot)."""
        p = self.config.card_reader.pose
        dx, dy = x_mm - p.x_mm, y_mm - p.y_mm
        c, s = math.cos(self._reader_yaw), math.sin(self._reader_yaw)
        return c * dx + s * dy, -s * dx + c * dy, z_mm - p.z_mm

    def collision(self, prev_mm: tuple[float, float, float],
                  now_mm: tuple[float, float, float]) -> str | None:
        """What the fingertip point hit moving from ``prev_mm`` to ``now_mm`` (x, y, z), or None.

        Walls are thin, so crossing the bin's footprint boundary below the rim counts, wherever
        the step's end points lie.
        """
        m = self.config.collision_margin_mm
        x, y, z = now_mm
        if z < self.table_z_mm - m:
            return f"fingertips {self.table_z_mm - z:.1f} mm into the table"
        if self.in_bin_footprint(x, y) and z < self.bin_floor_z_mm - m:
            return "fingertips into the bin's floor"
        if (self.in_bin_footprint(prev_mm[0], prev_mm[1]) != self.in_bin_footprint(x, y)
                and min(prev_mm[2], z) < self.bin_rim_z_mm - m):
            return "fingertips through the bin's wall"
        r = self.config.card_reader
        u, v, w = self.reader_local(x, y, z)
        bx, by, bz = r.body_mm
        in_slot = abs(u) < r.slot_mm[0] / 2 and abs(v) < r.slot_mm[1] / 2
        if -bz < w < -m and abs(u) < bx / 2 and abs(v) < by / 2 and not in_slot:
            return "fingertips into the card reader"
        return None
