"""Analytic solids for ray casting, in their own object frame.

Every shape answers ``intersect(o, d) -> (t, n)``: for one ray origin ``o (3,)`` and many
directions ``d (N, 3)`` (not necessarily unit), the smallest ``t > 0`` with ``o + t d`` on
the surface (``inf`` for a miss) and the outward unit normal there ``(N, 3)``.

* :class:`Revolution` -- a solid of revolution about the object ``z`` axis, radius
  ``rho(z)`` piecewise linear through ``(z_k, rho_k)``: each piece is a cone frustum, the
  quadric ``x^2 + y^2 = (a + b z)^2`` with ``b = drho/dz``, closed by discs at both ends.
  Bottles, cups (solid), cones, vases. Symmetry: every plane containing the ``z`` axis.
* :class:`Prism` -- a convex polygon in the ``x-y`` plane extruded along ``z`` from 0 to
  ``height``; intersected as a convex polyhedron (slab method over its face planes
  ``n_k . x <= h_k``). Mirror symmetric about the plane ``x = 0`` when the polygon is;
  that plane contains the polygon's mirror line (``y``) and the extrusion (``z``).
* :class:`Sphere` -- for distractors.

Volume centroids are closed form: a frustum of height ``H`` and end radii ``r0, r1`` has
volume ``pi H (r0^2 + r0 r1 + r1^2) / 3`` and centroid ``H (r0^2 + 2 r0 r1 + 3 r1^2) /
(4 (r0^2 + r0 r1 + r1^2))`` above its base; a prism's is its polygon's area centroid
(shoelace formula) at mid height.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

_EPS = 1e-9


@dataclass(frozen=True)
class Revolution:
    """Solid of revolution about ``z``; ``z`` increasing, ``rho >= 0``."""

    z: tuple[float, ...]
    rho: tuple[float, ...]

    def centroid(self) -> np.ndarray:
        z, r = np.asarray(self.z), np.asarray(self.rho)
        H = np.diff(z)
        r0, r1 = r[:-1], r[1:]
        q = r0**2 + r0 * r1 + r1**2
        vol = np.pi * H * q / 3
        zc = z[:-1] + H * (r0**2 + 2 * r0 * r1 + 3 * r1**2) / (4 * np.maximum(q, 1e-300))
        return np.array([0.0, 0.0, float((vol * zc).sum() / vol.sum())])

    def volume(self) -> float:
        z, r = np.asarray(self.z), np.asarray(self.rho)
        r0, r1 = r[:-1], r[1:]
        return float((np.pi * np.diff(z) * (r0**2 + r0 * r1 + r1**2) / 3).sum())

    def axis_ends(self) -> np.ndarray:
        """Ends ``(2, 3)`` of the axis: centres of the base and top discs."""
        return np.array([[0.0, 0.0, self.z[0]], [0.0, 0.0, self.z[-1]]])

    def bounding_sphere(self) -> tuple[np.ndarray, float]:
        zc = (self.z[0] + self.z[-1]) / 2
        rad = float(np.hypot(max(self.rho), (self.z[-1] - self.z[0]) / 2))
        return np.array([0.0, 0.0, zc]), rad

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned box ``(lo, hi)`` in the object frame."""
        rm = max(self.rho)
        return np.array([-rm, -rm, self.z[0]]), np.array([rm, rm, self.z[-1]])

    def intersect(self, o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Nearest hit: bounding-cylinder cull, then per frustum ``A t^2 + B t + C = 0``.

        With ``k = a + b o_z``: ``A = dx^2 + dy^2 - b^2 dz^2``,
        ``B = 2 (o_x dx + o_y dy - b dz k)``, ``C = o_x^2 + o_y^2 - k^2``.
        """
        dt = d.dtype
        N = len(d)
        t_out = np.full(N, np.inf, dt)
        n_out = np.zeros((N, 3), dt)
        z = np.asarray(self.z, float)
        r = np.asarray(self.rho, float)
        ox, oy, oz = (float(v) for v in o)
        dx, dy, dz = d[:, 0], d[:, 1], d[:, 2]
        dxy2 = dx * dx + dy * dy
        pd = ox * dx + oy * dy
        oxy2 = ox * ox + oy * oy
        # cull: bounding cylinder rho <= max(rho), z0 <= z <= z1
        rm = float(r.max())
        disc = pd * pd - dxy2 * (oxy2 - rm * rm)
        cand = disc >= 0
        axial = dxy2 < 1e-12                              # parallel to the axis
        with np.errstate(divide="ignore", invalid="ignore"):
            sq = np.sqrt(np.where(cand, disc, 0))
            ta = np.where(axial, -np.inf, (-pd - sq) / dxy2)
            tb = np.where(axial, np.inf, (-pd + sq) / dxy2)
            za, zb = (z[0] - oz) / dz, (z[-1] - oz) / dz
        cand = np.where(axial, oxy2 <= rm * rm, cand)
        lo = np.maximum(ta, np.minimum(za, zb))
        hi = np.minimum(tb, np.maximum(za, zb))
        cand &= (lo <= hi) & (hi > _EPS)
        idx = np.flatnonzero(cand)
        if idx.size == 0:
            return t_out, n_out
        dx, dy, dz, dxy2, pd = dx[idx], dy[idx], dz[idx], dxy2[idx], pd[idx]
        best = np.full(idx.size, np.inf, dt)
        kind = np.full(idx.size, -1, np.int8)          # -1 none, s >= 0 segment, -2 bottom, -3 top
        for s, (z0, z1, r0, r1) in enumerate(zip(z[:-1], z[1:], r[:-1], r[1:], strict=True)):
            b = (r1 - r0) / (z1 - z0)
            k = r0 - b * z0 + b * oz
            A = dxy2 - (b * b) * dz * dz
            A = np.where(np.abs(A) < 1e-12, 1e-12, A)
            B = 2 * (pd - (b * k) * dz)
            C = oxy2 - k * k
            disc = B * B - 4 * A * C
            ok = disc >= 0
            sq = np.sqrt(np.where(ok, disc, 0))
            q1, q2 = (-B - sq) / (2 * A), (-B + sq) / (2 * A)
            for root in (np.minimum(q1, q2), np.maximum(q1, q2)):
                hz = oz + root * dz
                good = ok & (root > _EPS) & (hz >= z0) & (hz <= z1) & (k + b * root * dz >= 0) & (root < best)
                best = np.where(good, root, best)
                kind[good] = s
        for code, zc, rc in ((-2, z[0], r[0]), (-3, z[-1], r[-1])):
            if rc <= 0:
                continue
            with np.errstate(divide="ignore", invalid="ignore"):
                tc = (zc - oz) / dz
                hx, hy = ox + tc * dx, oy + tc * dy
                good = (tc > _EPS) & (hx * hx + hy * hy <= rc * rc) & (tc < best)
            best = np.where(good, tc, best)
            kind[good] = code
        hit = kind != -1
        hi_idx, tb_ = idx[hit], best[hit]
        kh = kind[hit]
        px, py, pz = ox + tb_ * dx[hit], oy + tb_ * dy[hit], oz + tb_ * dz[hit]
        seg = np.clip(kh, 0, None)
        bs = ((r[1:] - r[:-1]) / (z[1:] - z[:-1])).astype(dt)[seg]
        as_ = (r[:-1] - ((r[1:] - r[:-1]) / (z[1:] - z[:-1])) * z[:-1]).astype(dt)[seg]
        n = np.stack([px, py, -bs * (as_ + bs * pz)], axis=1)
        n[kh == -2] = (0, 0, -1)
        n[kh == -3] = (0, 0, 1)
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
        t_out[hi_idx] = tb_
        n_out[hi_idx] = n
        return t_out, n_out


@dataclass(frozen=True)
class Prism:
    """Convex polygon ``(x_k, y_k)`` (counter-clockwise) extruded along ``z`` in ``[0, height]``.

    The scenes use a polygon symmetric under ``x -> -x`` as a thick plate: its mirror line
    (the object ``y`` axis, at mid thickness) is the symmetry axis.
    """

    polygon: tuple[tuple[float, float], ...]
    height: float

    def axis_ends(self) -> np.ndarray:
        """Ends ``(2, 3)`` of the mirror line ``x = 0`` across the polygon, at mid thickness.

        For a convex polygon symmetric about ``x = 0`` the extreme vertices in ``y`` include
        points on ``x = 0``, so the ends are at the polygon's ``y`` extent.
        """
        P = np.asarray(self.polygon, float)
        h = self.height / 2
        return np.array([[0.0, P[:, 1].min(), h], [0.0, P[:, 1].max(), h]])

    @functools.cached_property
    def _planes(self) -> tuple[np.ndarray, np.ndarray]:
        return self._compute_planes()

    def planes(self) -> tuple[np.ndarray, np.ndarray]:
        """Outward face normals ``(K, 3)`` and offsets ``(K,)``: inside is ``n . x <= h``."""
        return self._planes

    def _compute_planes(self) -> tuple[np.ndarray, np.ndarray]:
        P = np.asarray(self.polygon, float)
        E = np.roll(P, -1, axis=0) - P
        n2 = np.stack([E[:, 1], -E[:, 0]], 1)            # outward for counter-clockwise order
        n2 /= np.linalg.norm(n2, axis=1, keepdims=True)
        normals = np.concatenate([np.c_[n2, np.zeros(len(P))], [[0, 0, -1.0], [0, 0, 1.0]]])
        offsets = np.concatenate([(n2 * P).sum(1), [0.0, self.height]])
        return normals, offsets

    def centroid(self) -> np.ndarray:
        P = np.asarray(self.polygon, float)
        x, y = P[:, 0], P[:, 1]
        xn, yn = np.roll(x, -1), np.roll(y, -1)
        cr = x * yn - xn * y
        area = cr.sum() / 2
        return np.array([((x + xn) * cr).sum() / (6 * area), ((y + yn) * cr).sum() / (6 * area),
                         self.height / 2])

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned box ``(lo, hi)`` in the object frame."""
        P = np.asarray(self.polygon, float)
        return np.r_[P.min(0), 0.0], np.r_[P.max(0), self.height]

    def bounding_sphere(self) -> tuple[np.ndarray, float]:
        P = np.asarray(self.polygon, float)
        c2 = (P.max(0) + P.min(0)) / 2
        rad = float(np.hypot(np.linalg.norm(P - c2, axis=1).max(), self.height / 2))
        return np.array([c2[0], c2[1], self.height / 2]), rad

    def intersect(self, o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Slab method: ``t_enter = max`` over entering planes, ``t_exit = min`` over exiting ones.

        Plane ``k`` (``n_k . x <= h_k``) is crossed at ``t_k = (h_k - n_k . o) / (n_k . d)``,
        entering when ``n_k . d < 0``. A ray parallel to a plane it is outside of misses.
        """
        normals, offsets = self.planes()
        N = len(d)
        t_enter = np.full(N, -np.inf, d.dtype)
        t_exit = np.full(N, np.inf, d.dtype)
        k_in = np.zeros(N, np.int8)
        miss = np.zeros(N, bool)
        dx, dy, dz = d[:, 0], d[:, 1], d[:, 2]
        for k, (nk, hk) in enumerate(zip(normals, offsets, strict=True)):
            num = float(hk - nk @ o)
            den = dx * float(nk[0]) + dy * float(nk[1]) + dz * float(nk[2])
            with np.errstate(divide="ignore", invalid="ignore"):
                tk = num / den
            ent = den < 0
            better = ent & (tk > t_enter)
            t_enter = np.where(better, tk, t_enter)
            k_in[better] = k
            t_exit = np.where((den > 0) & (tk < t_exit), tk, t_exit)
            if num < 0:
                miss |= den == 0
        hit = (t_enter <= t_exit) & (t_enter > _EPS) & ~miss
        t = np.where(hit, t_enter, np.inf)
        return t, normals.astype(d.dtype)[k_in]


@dataclass(frozen=True)
class Sphere:
    """Sphere of ``radius`` about the object origin."""

    radius: float

    def centroid(self) -> np.ndarray:
        return np.zeros(3)

    def bounding_sphere(self) -> tuple[np.ndarray, float]:
        return np.zeros(3), float(self.radius)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return np.full(3, -self.radius), np.full(3, self.radius)

    def intersect(self, o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        o = o.astype(d.dtype)
        A = (d * d).sum(1)
        B = 2 * (d @ o)
        C = o @ o - self.radius**2
        disc = B * B - 4 * A * C
        sq = np.sqrt(np.maximum(disc, 0))
        t1 = (-B - sq) / (2 * A)
        t2 = (-B + sq) / (2 * A)
        t = np.where(t1 > _EPS, t1, t2)
        t = np.where((disc >= 0) & (t > _EPS), t, np.inf)
        hit = o + np.where(np.isfinite(t), t, 0.0)[:, None] * d
        return t, hit / self.radius


Shape = Revolution | Prism | Sphere
