"""Perspective-aware check and refinement of a symmetry line: the harmonic homology.

The outline of a surface of revolution seen by a pinhole camera (and that of a mirror-symmetric
object seen from a point of its mirror plane) is not mirror-symmetric about the image ``l`` of
the axis, but invariant under the *harmonic homology* (Wong, Mendonca & Cipolla, 2003)

    W = I - 2 v l^T / (v^T l),     v = K K^T l,

with ``l`` the line in homogeneous pixel coordinates and ``v`` the vanishing point of the normal
of the plane through the camera centre and the axis (``K^T l`` is that normal). ``W`` fixes every
point of ``l``, is an involution (``W W = I``), and becomes the plain reflection about ``l`` when
``v`` is at infinity in the direction normal to ``l`` (axis through the principal point's
vertical plane, or an orthographic camera).

Measure: ``cost(l) = mean_i min(D(W x_i), cap)``, with ``x_i`` the (undistorted) edge pixels and
``D`` the distance transform (5x5 mask) of the same pixels rasterised in the undistorted image (sampled
bilinearly); the cap bounds the effect of occluded or unmatched parts. :func:`rank_lines`
picks the best of several candidate lines, :func:`refine_line` minimises the cost over
``(theta, r)`` by a few rounds of a 3x3 pattern search with a parabolic finish, and
:func:`search_line` first looks for a lower cost on a grid of lines around the start (the
vote's line can sit in a wrong local minimum several degrees away when part of the outline is
hidden: on synthetic occluded views the true line had the lower cost in every such case we
looked at, but the pattern search from the vote's line does not reach it). ``analyse_image``
ends with :func:`polish_line` at a tighter cap (``symmetry.polish_cap``, 0.75 px
against 2 px): with sub-pixel edges the matched part of an outline lies well within it, and the
parts that have no mirror partner (a visible side face of a thick plate, an occluder's edge)
stop pulling the line. On 480 synthetic frames: 3D axis median 0.50 -> 0.46 deg, p95 6.0 -> 5.3,
frames above 3 deg 40 -> 35; 0.5 ms per image (a 5x5 grid in one cost call instead of the
~6 rounds of :func:`refine_line`: 1.4 ms; 3D axis median 0.43 -> 0.46 deg, frames above 3 deg
38 -> 35).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from dataclasses import field as dataclass_field

import cv2
import numpy as np

from cgavs.vision.symmetry import subsample

#: ``cv2.remap`` needs maps of fewer than 32767 rows: larger batches of lines go in chunks.
_REMAP_ROWS = 32000

#: :func:`search_line` costs its grid of lines on at most this many of the field's pixels
#: (0: all of them); the refinement from the grid's best line uses all.
GRID_POINTS = 100
#: ... and the best this many grid lines of the subset are costed on all pixels
GRID_TOP = 3


@dataclass(frozen=True)
class EdgeField:
    """Edge pixels ``(x, y)`` (absolute undistorted pixels, the mapped subset) and the distance
    transform of the rasterisation of all of them over the box ``(x0, y0)`` + ``dt.shape``."""

    x: np.ndarray
    y: np.ndarray
    dt: np.ndarray
    x0: int
    y0: int
    homogeneous: np.ndarray  # (3, n): the mapped pixels as columns (x, y, 1)
    #: raster cells per pixel of ``dt`` (its values are in cells: distances are ``dt / scale``)
    scale: int = 1
    #: per ``(K, image size)``: what :func:`line_costs` needs besides the lines (see :func:`_frame`)
    frames: dict = dataclass_field(default_factory=dict, compare=False, repr=False)


def edge_field(x: np.ndarray, y: np.ndarray, margin: int = 8, max_points: int = 400, scale: int = 1,
               free: tuple[np.ndarray, np.ndarray, list[int]] | None = None) -> EdgeField:
    """Rasterise the points (rounded) and take the L2 distance transform of the box around them;
    the cost maps at most ``max_points`` of them (a position-hash subsample, order-independent),
    the distance transform uses all. (The homogeneous columns are filled into one array, and
    ``x``, ``y`` of the field are its first two rows.) ``scale`` > 1: a raster of ``scale``
    cells per pixel and the exact distance transform (``DIST_MASK_PRECISE``), for sub-pixel
    outlines (:mod:`cgavs.vision.plate`); 1: whole pixels and the 5x5 mask, as the detector
    always used. ``free`` (``(fx, fy, sizes)``, scale 1 only): closed polygons, the points
    ``(fx, fy)`` split into runs of ``sizes``; the field box also covers them, and the distance is
    0 on and inside them (rounded, ``cv2.fillPoly``): mapped pixels landing there cost nothing
    (an occluder, :mod:`cgavs.vision.occlusion`); the mapped pixels are ``x, y`` only."""
    x = np.asarray(x, np.float64)
    y = np.asarray(y, np.float64)
    lo, hi = np.minimum.reduce, np.maximum.reduce
    bx, by = x, y
    if free is not None:
        if scale != 1:
            raise ValueError("edge_field: free cells need scale 1")
        bx = np.concatenate([x, np.asarray(free[0], np.float64)])
        by = np.concatenate([y, np.asarray(free[1], np.float64)])
    x0 = int(math.floor(float(lo(bx)))) - margin
    y0 = int(math.floor(float(lo(by)))) - margin
    w = int(math.ceil(float(hi(bx)))) + margin - x0 + 1
    h = int(math.ceil(float(hi(by)))) + margin - y0 + 1
    img = np.empty((h * scale, w * scale), np.uint8)
    img.fill(255)
    if scale == 1:
        img[np.rint(y - y0).astype(np.intp), np.rint(x - x0).astype(np.intp)] = 0
        dt = cv2.distanceTransform(img, cv2.DIST_L2, cv2.DIST_MASK_5)
        if free is not None:
            cells = np.zeros((h, w), np.uint8)
            poly = np.empty((bx.size - x.size, 2), np.int32)
            poly[:, 0] = np.rint(bx[x.size:] - x0)
            poly[:, 1] = np.rint(by[x.size:] - y0)
            cv2.fillPoly(cells, np.split(poly, np.cumsum(free[2])[:-1]), 255)
            dt[cells > 0] = 0.0
    else:
        img[np.rint((y - y0) * scale).astype(np.intp), np.rint((x - x0) * scale).astype(np.intp)] = 0
        dt = cv2.distanceTransform(img, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    xs, ys, _, _ = subsample(x, y, np.zeros(x.size, np.float32), max_points)
    hom = np.empty((3, xs.size))
    hom[0], hom[1], hom[2] = xs, ys, 1.0
    return EdgeField(hom[0], hom[1], dt, x0, y0, hom, scale)


def homology(theta: float, r: float, K: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """``W`` (3x3) for the line ``(theta, r)`` (ARCHITECTURE.md convention, image ``size`` = (w, h))."""
    u0, v0 = (size[0] - 1) / 2, (size[1] - 1) / 2
    c, s = math.cos(theta), math.sin(theta)
    line = np.array([c, s, -(u0 * c + v0 * s) - r])
    v = K @ (K.T @ line)
    return np.eye(3) - 2.0 * np.outer(v, line) / float(v @ line)


def reflection(theta: float, r: float, size: tuple[int, int]) -> np.ndarray:
    """The plain mirror about the line, as a 3x3 matrix (the orthographic limit of :func:`homology`)."""
    u0, v0 = (size[0] - 1) / 2, (size[1] - 1) / 2
    c, s = math.cos(theta), math.sin(theta)
    line = np.array([c, s, -(u0 * c + v0 * s) - r])
    v = np.array([c, s, 0.0])
    return np.eye(3) - 2.0 * np.outer(v, line)


def costs(field: EdgeField, Ws: np.ndarray, cap: float) -> np.ndarray:
    """Mean capped distance (pixels) of the edge pixels mapped by each of ``Ws`` (m, 3, 3) from
    the edge set, one ``cv2.remap`` for all of them.

    The mean is a sum divided by ``n`` (the same numbers as ``np.mean``, without its Python
    overhead; per-call overhead matters: ``analyse_image`` calls this ~12 times per image with
    1-25 lines). Tried and slower for the same numbers: one ``(3m, 3) @ (3, n)`` product
    instead of the stacked one (3x for that step at m = 9), one two-channel map, dividing and
    shifting both coordinates as one ``(m, 2, n)`` array."""
    m = Ws.shape[0]
    if m > _REMAP_ROWS:  # cv2.remap maps have fewer than 2^15 rows
        return np.concatenate([costs(field, Ws[i:i + _REMAP_ROWS], cap)
                               for i in range(0, m, _REMAP_ROWS)])
    M = Ws @ field.homogeneous  # (m, 3, n)
    iz = 1.0 / M[:, 2]
    mx = M[:, 0] * iz
    mx -= field.x0
    my = M[:, 1] * iz
    my -= field.y0
    s = field.scale
    if s != 1:
        mx *= s
        my *= s
    d = cv2.remap(field.dt, mx.astype(np.float32), my.astype(np.float32), cv2.INTER_LINEAR,
                  borderMode=cv2.BORDER_CONSTANT, borderValue=cap * s)
    np.minimum(d, cap * s, out=d)
    return np.add.reduce(d, axis=1) / (field.homogeneous.shape[1] * s)


def _maps(lines: list[tuple[float, float]], K: np.ndarray | None, size: tuple[int, int]) -> np.ndarray:
    """:func:`homology` (or :func:`reflection` with ``K=None``) of many lines at once, (m, 3, 3):
    ``I - 2 v l^T / (v^T l)`` built in place (the 3x3 pattern search calls it ~8 times per image,
    where numpy's per-call overhead is most of the cost)."""
    ln = np.asarray(lines, dtype=np.float64).reshape(-1, 2)
    th, r = ln[:, 0], ln[:, 1]
    u0, v0 = (size[0] - 1) / 2, (size[1] - 1) / 2
    c, s = np.cos(th), np.sin(th)
    L = np.empty((th.size, 3))
    L[:, 0], L[:, 1] = c, s
    t = u0 * c
    t += v0 * s
    t += r
    np.negative(t, out=L[:, 2])  # -(u0 c + v0 s) - r
    if K is None:
        V = L.copy()
        V[:, 2] = 0.0
        f = -2.0
    else:
        V = L @ (K @ K.T).T
        f = (-2.0 / (V * L).sum(axis=1))[:, None, None]
    out = V[:, :, None] * L[:, None, :]
    out *= f
    out.reshape(-1, 9)[:, ::4] += 1.0  # + I
    return out


def rank_lines(field: EdgeField, lines: list[tuple[float, float]] | np.ndarray, K: np.ndarray | None,
               size: tuple[int, int], cap: float) -> np.ndarray:
    """The cost of each candidate line ``(theta, r)`` (``K=None``: plain reflections), as
    :func:`line_costs`."""
    ln = np.asarray(lines, dtype=np.float64).reshape(-1, 2)
    return line_costs(field, ln[:, 0], ln[:, 1], K, size, cap)


def _frame(field: EdgeField, K: np.ndarray | None, size: tuple[int, int]) -> tuple:
    """``(hom, T, H)`` of :func:`line_costs` for this field, camera and image size (cached in
    ``field.frames``): the mapped pixels in centred coordinates ``p_c = (x - u0, y - v0, 1)``
    as columns; ``T`` the translation from centred to distance-field coordinates,
    ``(u0 - x0, v0 - y0)``; ``H = [G | G T^T]`` (3 x 6), ``G = K_c K_c^T``, ``K_c`` = ``K`` with
    the principal point moved by ``-(u0, v0)`` (None for reflections)."""
    key = (None if K is None else np.asarray(K, np.float64).tobytes(), size)
    got = field.frames.get(key)
    if got is None:
        u0, v0 = (size[0] - 1) / 2, (size[1] - 1) / 2
        hom = np.empty((3, field.x.size), np.float32)
        hom[0] = field.x - u0
        hom[1] = field.y - v0
        hom[2] = 1.0
        sc = float(field.scale)  # distance-field cells per pixel
        T = np.array([[sc, 0.0, sc * (u0 - field.x0)], [0.0, sc, sc * (v0 - field.y0)], [0.0, 0.0, 1.0]])
        H = None
        if K is not None:
            Kc = np.array([[1.0, 0.0, -u0], [0.0, 1.0, -v0], [0.0, 0.0, 1.0]]) @ np.asarray(K, np.float64)
            G = Kc @ Kc.T
            H = np.concatenate([G, G @ T.T], axis=1)
        got = field.frames[key] = (hom, T, H)
    return got


def line_costs(field: EdgeField, theta: np.ndarray, r: np.ndarray, K: np.ndarray | None,
               size: tuple[int, int], cap: float, vertex: np.ndarray | None = None) -> np.ndarray:
    """:func:`costs` of the homologies (``K=None``: reflections) of the lines ``(theta[k], r[k])``
    (float64 arrays), in centred coordinates and with fewer numpy calls than
    ``costs(field, _maps(lines, K, size), cap)``.

    In centred coordinates ``p_c`` (:func:`_frame`) the line is ``l = (cos, sin, -r)`` and its
    homology ``W_c = I + a l^T`` with ``a = -2 G l / (l^T G l)`` (the reflection:
    ``a = -2 (cos, sin, 0)``), so the distance-field position of a mapped pixel is the
    perspective division of ``P p_c`` with ``P = T W_c = T + (T a) l^T``, and ``T a`` is the row
    ``-2 (l^T G T^T) / (l^T G l)``: one ``(m, 3) @ (3, 6)`` product for the lines (float64),
    one ``(m, 3, 3) @ (3, n)`` product for the pixels, one division for both coordinates.

    The pixel products and the division are float32 (the maps are float32 anyway): the costs
    differ from :func:`costs` of :func:`_maps` (float64) by at most ~5e-6 px (a map coordinate
    of ~300 px moves by ~3e-5 px and now and then crosses ``cv2.remap``'s 1/32-pixel grid;
    tests/test_vision_refine.py); on the 480 synthetic frames every row differs in its last
    digits (line angles by at most 8e-7 rad, offsets by 4e-5 px) and every accuracy figure is
    unchanged. Per call ~25 instead of ~40 numpy calls, no ``(m, 3, n)`` BLAS products (numpy's
    einsum is 3-4x faster than OpenBLAS for ``(3m, 3) @ (3, n)`` once m >= 9), and float32:
    1.66 -> 1.38 (float64) -> 1.29 CPU ms of cost calls per image (replayed calls of 240 views).

    ``vertex`` (pixel homogeneous 3-vector, ``K`` then unused): the homologies
    ``I - 2 v l^T / (v^T l)`` share this fixed vertex ``v`` instead of ``v = K K^T l`` (the
    mirror plane of a planar face, :mod:`cgavs.vision.plate`); in centred coordinates
    ``T a = -2 T v_c / (l^T v_c)`` with ``v_c`` the centred vertex."""
    m = theta.shape[0]
    if m > _REMAP_ROWS:  # cv2.remap maps have fewer than 2^15 rows
        return np.concatenate([line_costs(field, theta[i:i + _REMAP_ROWS], r[i:i + _REMAP_ROWS], K, size, cap,
                                          vertex) for i in range(0, m, _REMAP_ROWS)])
    hom, T, H = _frame(field, None if vertex is not None else K, size)
    L = np.empty((m, 3))
    np.cos(theta, out=L[:, 0])
    np.sin(theta, out=L[:, 1])
    np.negative(r, out=L[:, 2])
    if vertex is not None:
        v = np.asarray(vertex, dtype=np.float64)
        vc = np.array([v[0] - (size[0] - 1) / 2 * v[2], v[1] - (size[1] - 1) / 2 * v[2], v[2]])
        Ta = (T @ vc)[None, :] * (-2.0 / (L @ vc))[:, None]
    elif H is None:  # a = -2 (cos, sin, 0), and T a = scale * a
        Ta = L * (-2.0 * field.scale)  # -2.0 * 1 is exactly -2.0: unscaled fields as before
        Ta[:, 2] = 0.0
    else:
        Q = L @ H
        Ta = Q[:, 3:] * (-2.0 / np.vecdot(Q[:, :3], L))[:, None]
    P = Ta[:, :, None] * L[:, None, :]
    P += T
    n = hom.shape[1]
    # einsum for every batch size: a line's cost does not depend on the other lines of its
    # call (refine_line reuses look-ahead costs as the next round's), which a BLAS product for
    # small batches would not guarantee in float32
    M = np.einsum("kij,jn->kin", P.astype(np.float32), hom)
    mxy = M[:, :2] / M[:, 2:3]
    if field.scale != 1:  # distances in cells of the finer raster
        cap = cap * field.scale
        n = n * field.scale
    d = cv2.remap(field.dt, mxy[:, 0], mxy[:, 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                  borderValue=cap)
    np.minimum(d, cap, out=d)
    return np.add.reduce(d, axis=1) / n


def _vertex(fm: float, f0: float, fp: float) -> float:
    """Offset of the vertex of the parabola through ``(-1, fm), (0, f0), (1, fp)``, clipped to
    ``[-1, 1]``; 0 unless it is a minimum (``min``/``max`` on the scalars: the value of
    ``np.clip``, without its call overhead)."""
    den = fm - 2 * f0 + fp
    return 0.0 if den <= 0 else float(min(max(0.5 * (fm - fp) / den, -1), 1))


#: the offsets of :func:`refine_line`'s lines in units of the steps: its 3x3 grid (row-major:
#: theta index, then r index), then the 8 lines of the half-step grid around the centre (the
#: products with the step are exact, so the lines are ``theta + a * step`` to the last bit)
_PAT_T = np.array([-1.0, -1, -1, 0, 0, 0, 1, 1, 1, -0.5, -0.5, -0.5, 0, 0, 0.5, 0.5, 0.5])
_PAT_R = np.array([-1.0, 0, 1, -1, 0, 1, -1, 0, 1, -0.5, 0, 0.5, -0.5, 0.5, -0.5, 0, 0.5])
_PAT_T.setflags(write=False)
_PAT_R.setflags(write=False)

#: the 5x5 offsets of :func:`polish_line` (row-major: theta index, then r index)
_GRID5_I = np.repeat(np.arange(-2.0, 3.0), 5)
_GRID5_J = np.tile(np.arange(-2.0, 3.0), 5)
_GRID5_I.setflags(write=False)
_GRID5_J.setflags(write=False)


def refine_line(field: EdgeField, theta: float, r: float, K: np.ndarray | None,
                size: tuple[int, int], cap: float, step_theta: float = math.radians(0.3),
                step_r: float = 0.75, rounds: int = 6, vertex: np.ndarray | None = None
                ) -> tuple[float, float, float]:
    """Minimise the cost near ``(theta, r)``: 3x3 pattern search (move to the best neighbour, or
    halve the steps when the centre is best), then a separable parabola through the last 3x3
    whose centre was best. Returns ``(theta, r, cost)``. ``vertex``: a fixed homology vertex
    (:func:`line_costs`).

    Fewer cost calls, same result: a round that follows a move (or the first round) also costs
    the 8 lines of the half-step grid around its centre, which is the next round's grid if the
    centre wins (the same floats ``theta + a (step / 2)``; the centre's cost is reused): after a
    move the centre won 80 % of the rounds on 120 synthetic frames (after a centre win 35 %).
    Per-line costs do not depend on the other lines of a call (numpy's stacked products,
    row-wise ``cv2.remap`` and sums; :func:`_maps` builds each row alike for 2 or more lines),
    so the pattern search visits the same lines with the same costs as one call per round
    (tests/test_vision_refine.py). Measured on 120 synthetic frames: ~4.1 instead of 6 calls
    (of 9 or 17 lines) before the final one; search_line 2.05 -> 1.89 CPU ms per call (with
    the cheaper :func:`costs`; 17 lines cost ~1.3x 9 lines, so the look-ahead pays only where
    the centre often wins, as it does after a move)."""
    f32 = np.float32
    last = None
    ahead = None  # the next round's 3x3 costs, when evaluated ahead
    moved = True  # the previous round moved (or there was none)
    for rnd in range(rounds):
        if ahead is not None:
            g, ahead = ahead, None
            half = None
        else:
            n = 17 if moved and rnd < rounds - 1 else 9  # with the half-step grid ahead
            cost = line_costs(field, theta + _PAT_T[:n] * step_theta, r + _PAT_R[:n] * step_r, K, size,
                              cap, vertex).tolist()
            g = cost[:9]
            half = cost[9:] if n > 9 else None
        i = g.index(min(g))  # np.argmin: the first minimum
        if g[4] <= g[i]:  # a tie with the centre keeps the centre (no drift on a plateau)
            i = 4
        moved = i != 4
        if not moved:
            last = (g, step_theta, step_r, theta, r)
            step_theta *= 0.5
            step_r *= 0.5
            if half is not None:  # the half-step grid was evaluated: it is the next round's
                ahead = half[:4] + [g[4]] + half[4:]
        else:
            theta += (i // 3 - 1) * step_theta
            r += (i % 3 - 1) * step_r
    if last is not None and last[3:] == (theta, r):  # the centre has not moved since
        g, st, sr = last[:3]
        g = [f32(v) for v in g]  # the vertex in float32, as from the cost array

        theta += _vertex(g[1], g[4], g[7]) * st
        r += _vertex(g[3], g[4], g[5]) * sr
    best = float(line_costs(field, np.array([theta]), np.array([r]), K, size, cap, vertex)[0])
    return theta, r, best


def line_cost(field: EdgeField, theta: float, r: float, K: np.ndarray | None,
              size: tuple[int, int], cap: float) -> float:
    """The cost of one line (``K=None``: the plain reflection)."""
    return float(line_costs(field, np.array([theta]), np.array([r]), K, size, cap)[0])


def search_line(field: EdgeField, theta: float, r: float, K: np.ndarray | None, size: tuple[int, int],
                cap: float, span_deg: float = 9.0, span_px: float = 12.0, step_deg: float = 1.5,
                step_px: float = 2.0, min_cost: float = 0.0, grid_points: int = GRID_POINTS
                ) -> tuple[float, float, float]:
    """:func:`refine_line` from ``(theta, r)``, and from the best line of a grid around it if that
    grid line already costs less than the refined start; the lower-cost result wins (a grid of
    2.25 deg x 3 px steps, or the grid on every third pixel, lost 3-4 of the occluded views it
    recovers on 480 synthetic frames).

    The grid: angles ``theta + k step_deg`` (``|k step_deg| <= span_deg``), each line turned
    about the edge pixels' centroid ``c`` (its signed distance from ``c`` kept:
    ``r_k = r + c . (n_k - n_0)``, ``n`` the unit normal, ``c`` relative to the image centre),
    then shifted by ``j step_px`` (``|j step_px| <= span_px``); one :func:`rank_lines` call.
    ``span_deg <= 0``, or a refined start that costs at most ``min_cost`` (a well matched outline:
    on 1000 synthetic views the grid only ever moved lines whose refined start cost >= 0.88 px at
    a 2 px cap; the median view costs 0.36), is plain :func:`refine_line`. Returns
    ``(theta, r, cost)``.

    ``grid_points`` (default :data:`GRID_POINTS` = 100; 0: all): the grid is costed on that many
    of the field's pixels (:func:`_subfield`), and its best :data:`GRID_TOP` lines again on all
    of them; the best of those is the grid's line (29 % of the synthetic views run the grid;
    on the 480 frames the rows are byte-identical to the all-pixel grid; the 169-line call on
    100 instead of 400 pixels: ~0.1 ms less per image on average)."""
    t0, r0, c0 = refine_line(field, theta, r, K, size, cap)
    if span_deg <= 0 or c0 <= min_cost:
        return t0, r0, c0
    u0, v0 = (size[0] - 1) / 2, (size[1] - 1) / 2
    n = field.x.size  # (np.mean: the sum divided by the count)
    cx, cy = float(np.add.reduce(field.x)) / n - u0, float(np.add.reduce(field.y)) / n - v0
    ks = np.arange(-math.floor(span_deg / step_deg), math.floor(span_deg / step_deg) + 1)
    js = np.arange(-math.floor(span_px / step_px), math.floor(span_px / step_px) + 1) * step_px
    th = theta + np.radians(ks * step_deg)
    rk = r + cx * (np.cos(th) - math.cos(theta)) + cy * (np.sin(th) - math.sin(theta))
    grid = np.empty((th.size, js.size, 2))  # rows (th[k], rk[k] + js[j])
    grid[:, :, 0] = th[:, None]
    grid[:, :, 1] = rk[:, None] + js
    grid = grid.reshape(-1, 2)
    coarse = _subfield(field, grid_points) if grid_points else field
    cost = rank_lines(coarse, grid, K, size, cap)
    if coarse is not field:  # the best GRID_TOP lines of the subset, costed on all pixels
        top = cost.argsort(kind="stable")[:GRID_TOP]
        grid = grid[top]
        cost = rank_lines(field, grid, K, size, cap)
    q = int(cost.argmin())
    if not cost[q] < c0:
        return t0, r0, c0
    t1, r1, c1 = refine_line(field, float(grid[q, 0]), float(grid[q, 1]), K, size, cap)
    return (t1, r1, c1) if c1 < c0 else (t0, r0, c0)


def _subfield(field: EdgeField, n: int) -> EdgeField:
    """The field with at most ``n`` of its mapped pixels (those of smallest position hash, as
    :func:`edge_field` chose its own), the same distance transform; cached in ``field.frames``."""
    if field.x.size <= n:
        return field
    key = ("subfield", n)
    got = field.frames.get(key)
    if got is None:
        xs, ys, _, _ = subsample(field.x, field.y, np.zeros(field.x.size, np.float32), n)
        hom = np.empty((3, xs.size))
        hom[0], hom[1], hom[2] = xs, ys, 1.0
        got = field.frames[key] = EdgeField(hom[0], hom[1], field.dt, field.x0, field.y0, hom, field.scale)
    return got


def polish_line(field: EdgeField, theta: float, r: float, K: np.ndarray | None, size: tuple[int, int],
                cap: float, step_theta: float = math.radians(0.1), step_r: float = 0.25,
                moves: int = 3, vertex: np.ndarray | None = None) -> tuple[float, float, float]:
    """A last local refinement near an already good line, in one or a few cost calls: the
    5x5 grid ``theta + i step_theta``, ``r + j step_r`` (``|i|, |j| <= 2``) is evaluated at once;
    while its minimum lies on the border the grid is re-centred there (at most ``moves``
    times); then a separable parabola through the 3x3 around the minimum (as in
    :func:`refine_line`). Returns ``(theta, r, cost)`` (the cost of the grid minimum).
    ``vertex``: a fixed homology vertex (:func:`line_costs`)."""
    for _ in range(moves + 1):
        g = line_costs(field, theta + _GRID5_I * step_theta, r + _GRID5_J * step_r, K, size, cap,
                       vertex).tolist()
        i = g.index(min(g))  # np.argmin: the first minimum
        if g[12] <= g[i]:  # a tie with the centre keeps the centre
            i = 12
        a, b = divmod(i, 5)
        theta += (a - 2) * step_theta
        r += (b - 2) * step_r
        if 1 <= a <= 3 and 1 <= b <= 3:
            break
    else:
        return theta, r, g[i]
    best = g[i]
    f32 = np.float32  # the vertex in float32, as from the cost array

    theta += _vertex(f32(g[i - 5]), f32(g[i]), f32(g[i + 5])) * step_theta
    r += _vertex(f32(g[i - 1]), f32(g[i]), f32(g[i + 1])) * step_r
    return theta, r, best
