"""Geometry of a (slightly irregular) ellipsoid held between two flat parallel fingers.

Wrist frame of the fingers, right-handed ``(g, y, x)``: ``g`` the grip axis (the normal of
the gel, pointing from the object to the gel), ``y`` along the fingers toward their tips
(the linear actuators' direction, the sensor image's rows), ``x`` across the fingers (the
image's columns). The body's orientation ``R`` maps body coordinates to wrist coordinates;
the body's principal semi-axes are ``a`` (longest first).

The opening the object needs is its width along ``g``: for an ellipsoid twice the support
function ``h = sqrt(g' M g)`` with ``M = R diag(a^2) R'``. An irregular surface (the
artificial strawberry) scales it by ``1 + irregularity * q(n)`` with ``n = R' g`` the grip
direction in the body and ``q`` a fixed even quartic (centrally symmetric, because the width
adds the support in ``+g`` and ``-g``), so its width varies with any rotation.

Rolling between the fingers turns the body about ``x`` (finger strokes) or ``y``; squeezing
an object whose width changes with a turn drives that turn with a couple ``F dw/dphi``,
which the friction couple ``mu F w`` of the two contacts resists (see ``unstable``).

Pure Python floats on purpose: these run every world step and a 3x3 numpy call costs more
than the arithmetic.
"""

from __future__ import annotations

import math
import zlib

Mat3 = tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]
Vec3 = tuple[float, float, float]

G, Y, X = 0, 1, 2


def rotation(axis: int, angle_rad: float) -> Mat3:
    """Rotation by ``angle_rad`` about wrist axis ``axis`` (right-handed)."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    if axis == X:   # g toward y
        return ((c, -s, 0.0), (s, c, 0.0), (0.0, 0.0, 1.0))
    if axis == Y:   # x toward g
        return ((c, 0.0, s), (0.0, 1.0, 0.0), (-s, 0.0, c))
    return ((1.0, 0.0, 0.0), (0.0, c, -s), (0.0, s, c))  # about g: y toward x


def matmul(a: Mat3, b: Mat3) -> Mat3:
    """``a @ b``."""
    return tuple(tuple(a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j]
                       for j in range(3)) for i in range(3))  # type: ignore[return-value]


def orthonormalise(r: Mat3) -> Mat3:
    """Removes the drift of many small rotations (Gram-Schmidt on the columns)."""
    c0 = (r[0][0], r[1][0], r[2][0])
    n = math.sqrt(sum(v * v for v in c0))
    c0 = (c0[0] / n, c0[1] / n, c0[2] / n)
    c1 = (r[0][1], r[1][1], r[2][1])
    d = sum(a * b for a, b in zip(c0, c1, strict=True))
    c1 = (c1[0] - d * c0[0], c1[1] - d * c0[1], c1[2] - d * c0[2])
    n = math.sqrt(sum(v * v for v in c1))
    c1 = (c1[0] / n, c1[1] / n, c1[2] / n)
    c2 = (c0[1] * c1[2] - c0[2] * c1[1], c0[2] * c1[0] - c0[0] * c1[2],
          c0[0] * c1[1] - c0[1] * c1[0])
    return tuple(tuple((c0[i], c1[i], c2[i])) for i in range(3))  # type: ignore[return-value]


class Shape:
    """An ellipsoid with semi-axes ``a_mm`` and an optional fixed irregularity."""

    def __init__(self, semi_axes_mm: tuple[float, float, float], *, irregularity: float = 0.0,
                 name: str = "") -> None:
        self.a = tuple(float(v) for v in semi_axes_mm)
        self.a2 = tuple(v * v for v in self.a)
        self.irregularity = float(irregularity)
        self._lobes: tuple[tuple[Vec3, float], ...] = ()
        if self.irregularity > 0:
            self._lobes = _lobes(name)

    @property
    def is_sphere(self) -> bool:
        return self.irregularity == 0 and self.a[0] == self.a[2]

    def moment(self, r: Mat3) -> Mat3:
        """``M = R diag(a^2) R'``: its ``g`` row gives the support point."""
        a2 = self.a2
        return tuple(tuple(r[i][0] * r[j][0] * a2[0] + r[i][1] * r[j][1] * a2[1]
                           + r[i][2] * r[j][2] * a2[2] for j in range(3))
                     for i in range(3))  # type: ignore[return-value]

    def support_mm(self, r: Mat3) -> float:
        """Half the ellipsoid's width along ``g`` (without the irregularity)."""
        a2, r0 = self.a2, r[0]
        return math.sqrt(r0[0] * r0[0] * a2[0] + r0[1] * r0[1] * a2[1] + r0[2] * r0[2] * a2[2])

    def width_mm(self, r: Mat3) -> float:
        """The opening at which both fingers touch the object in orientation ``r``."""
        w = 2.0 * self.support_mm(r)
        if self._lobes:
            w *= 1.0 + self.irregularity * self._q(r[0])
        return w

    def _q(self, n: tuple[float, ...]) -> float:
        total = 0.0
        for d, weight in self._lobes:
            p = n[0] * d[0] + n[1] * d[1] + n[2] * d[2]
            p2 = p * p
            total += weight * (p2 * p2 - 0.2)  # mean of p^4 over the sphere is 1/5
        return total

    def width_slope(self, r: Mat3, axis: int) -> float:
        """``dw/dphi`` (mm/rad) for a turn of the body about wrist axis ``axis``."""
        if axis == G:
            return 0.0
        # A turn about x moves the grip direction's body coordinates n = R' g by -R' y,
        # about y by +R' x: dn/dphi is minus row 1 or plus row 2 of R.
        n = r[0]
        dn = tuple(-v for v in r[1]) if axis == X else r[2]
        a2 = self.a2
        h = math.sqrt(n[0] * n[0] * a2[0] + n[1] * n[1] * a2[1] + n[2] * n[2] * a2[2])
        dh = (n[0] * dn[0] * a2[0] + n[1] * dn[1] * a2[1] + n[2] * dn[2] * a2[2]) / h
        if not self._lobes:
            return 2.0 * dh
        q = dq = 0.0
        for d, weight in self._lobes:
            p = n[0] * d[0] + n[1] * d[1] + n[2] * d[2]
            dp = dn[0] * d[0] + dn[1] * d[1] + dn[2] * d[2]
            p2 = p * p
            q += weight * (p2 * p2 - 0.2)
            dq += weight * 4.0 * p2 * p * dp
        eps = self.irregularity
        return 2.0 * (dh * (1.0 + eps * q) + h * eps * dq)

    def contact_offset_mm(self, r: Mat3) -> tuple[float, float]:
        """(y, x) of the gel-side contact point relative to the centre, wrist frame."""
        m = self.moment(r)
        h = math.sqrt(m[0][0])
        return m[1][0] / h, m[2][0] / h

    def settle(self, r: Mat3, friction: float, *, max_steps: int = 400) -> Mat3:
        """The orientation a squeeze turns ``r`` into: it turns (about ``x`` and ``y``) toward
        a smaller width until the friction couple holds it (``|grad w| <= friction * w``, the
        gradient over turns about ``x`` and ``y``)."""
        step = 0.02
        for _ in range(max_steps):
            w = self.width_mm(r)
            sx, sy = self.width_slope(r, X), self.width_slope(r, Y)
            norm = math.hypot(sx, sy)
            if norm <= friction * w:
                break
            r = matmul(rotation(Y, -step * sy / norm), matmul(rotation(X, -step * sx / norm), r))
            r = orthonormalise(r)
        return r


def _lobes(name: str) -> tuple[tuple[Vec3, float], ...]:
    """Fixed lobe directions and weights of an irregular object (the same in every trial)."""
    seed = zlib.crc32(f"lobes:{name}".encode())
    out = []
    state = seed or 1
    for _ in range(4):
        v = []
        for _ in range(3):
            # A small LCG keeps this free of numpy and identical on every platform.
            state = (1103515245 * state + 12345) % (1 << 31)
            v.append(state / (1 << 30) - 1.0)
        n = math.sqrt(sum(c * c for c in v)) or 1.0
        state = (1103515245 * state + 12345) % (1 << 31)
        weight = 0.75 + 0.5 * state / (1 << 31)
        out.append(((v[0] / n, v[1] / n, v[2] / n), weight))
    return tuple(out)  # type: ignore[return-value]
