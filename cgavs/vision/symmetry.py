"""Fast reflectional symmetry detection after Li, Zhang & Kleeman (ACRA 2005), vectorised.

Line convention (ARCHITECTURE.md)
---------------------------------
A line is ``(x - u0) cos(theta) + (y - v0) sin(theta) = r`` with ``(u0, v0) = ((w-1)/2, (h-1)/2)``
the image centre, ``theta`` the angle of the line's *normal* ``n = (cos, sin)`` folded into
``[0, pi)`` (``theta = 0``: a vertical line) and ``r`` signed. ``(theta + pi, -r)`` is the same
line, which is how the accumulator wraps.

The vote
--------
With ``p = (x - u0, y - v0)`` and, for an angle bin ``theta_k``, the rotated coordinates

    a = p . n_k = X cos + Y sin      (across the candidate line)
    b = p . t_k = -X sin + Y cos     (along it),

two edge pixels are mirror images about the line ``(theta_k, r)`` iff ``b_i = b_j`` and
``(a_i + a_j) / 2 = r``. So for every ``theta_k`` the pixels are put into rows
``floor(b / row_width)``, every two pixels in one row with ``min_dist <= |a_i - a_j| <= max_dist``
are paired, and the pair votes at ``(theta_k, (a_i + a_j)/2)``. A vote is decoded with the same
``theta_k`` and the centre of the ``r`` bin it went into (bins centred on ``r = j * r_step``), so
there is no constant offset between the voted and the decoded angle.

The optional mirror weight uses the gradient angles ``psi``: reflecting a direction ``psi``
about a line with normal angle ``theta`` gives ``2 theta + pi - psi``, so a mirror pair has
``psi_i + psi_j = 2 theta + pi`` and gets the weight ``((1 - cos(psi_i + psi_j - 2 theta))/2)**p``
(1 for a perfect mirror pair, 0 for an anti-symmetric one; ``p = 0`` switches it off).

Pruning: a pixel takes part in angle bin ``theta_k`` only if its edge crosses the rows at
``>= min_edge_angle`` (``|cos(psi - theta_k)| >= sin(min_edge_angle)``): otherwise the pixels of
a straight edge lying along a row pair with each other (a rectangle's long sides would vote for
the perpendicular axis, and cost quadratic time).

Mirror gate (``mirror_tol_deg``, what :func:`detect_symmetry` uses): with
``phi = psi - theta_k`` the gradient in the rotated frame is ``(g_a, g_b) = (cos phi, sin phi)``;
the reflection about a line of normal ``n_k`` maps it to ``(-g_a, g_b)``. So a mirror pair has
opposite signs of ``g_a`` and equal ``u = arccos(g_b)`` (in ``[0, pi]``, the mirror-invariant
part of the gradient angle). ``u`` is quantised into levels of ``delta = tol / 4``, grouped
into classes of 8 levels; a pair is formed only from a ``+`` pixel (``g_a >= 0``) and a ``-``
pixel of the same row whose levels differ by at most 4 (``<= tol`` apart to within a level),
and it gets the mirror weight ``((1 + cos((q_i - q_j) delta)) / 2) ** p`` (the same formula as
above, on the quantised angles). Each pixel is keyed by its class; a ``-`` pixel also by the
neighbouring class nearer to its level, so every pair within the gate shares a class (``+``
class = ``-`` class or its copy's, never both: each pair is listed once). ``phi`` is taken in
cells of ``2 pi / 4096`` (``round(psi / eps) - round(theta / eps)``) and a table per cell gives
sign, use (the pruning below), level and classes. Chance pairs of clutter and the pairs of
gradients that cannot be mirror images (most pairs at wrong angles) are never listed: at 3000
edge pixels the coarse pass lists ~4x fewer pairs than the ungated vote.

Vectorisation (ungated vote): for a chunk of angles the pixels' ``(angle, row, a, psi)`` are
packed into one integer key per (angle, pixel) and sorted once (``np.sort``), so every row is a
run of keys ordered by ``a``; all pairs of all runs are listed at once from per-element partner
counts (``np.repeat``), or, with a band (below), from two ``searchsorted`` per pixel. Gated
vote: one int32 key ``row | class | sign | a | level`` per (angle, pixel) and per copy, each
angle's keys sorted on their own (``np.sort(axis=1)`` of a ``(K, 2n + 1)`` array with ``-1``
for unused slots, so no angle bits and no chunks), and every run of ``+`` keys directly followed
by the ``-`` run of its row and class gives its ``+ x -`` pairs (``np.repeat`` over run
lengths); the tests of a pair (distance, gate, band) are read off one difference of its two keys.
Without pairs to return (the coarse pass) the keys need no copies: a ``+`` pixel is keyed
between the two ``-`` classes it can pair with, so a ``+`` run pairs with the ``-`` run just
before and the one just after it (:func:`_split_table`): the same pairs from 2/3 of the keys,
listed in another order (a bin's float sum may differ in the last bits; the coarse accumulator
is only read as float32, by :func:`peaks`). Pairing depends only on the pixels' positions and
gradients, never on their input order (equal keys are interchangeable), and no pixel or pair is
dropped; when there are more
than ``max_points`` pixels a uniform subsample (the smallest position hashes, so
order-independent too) is used and reported.

Search
------
1. Coarse: all of ``[0, pi)`` at ``coarse_theta_step`` with ``coarse_row_width`` rows on a
   subsample (``1/coarse_row_width`` of the pixels, at least ``coarse_min_points``, at most
   ``coarse_max_points``); with ``coarse_band`` only pairs whose midpoint lies within
   ``coarse_band`` rms radii of the line through the pixels' centroid (a mirror axis passes
   through the centroid of a symmetric set). Its ``coarse_candidates`` best peaks
   (non-maximum suppressed, blurred with the theta wrap, at least ``coarse_keep_ratio`` of the
   best) are the candidates.
2. With ``verify`` (``analyse_image`` passes the perspective mirror cost of
   :mod:`cgavs.vision.refine`), the candidates are compared by the best cost in a 3x3
   neighbourhood each, and the best line found seeds one fine pass; without it every candidate
   gets a fine pass and the strongest vote wins.
3. Fine: ``+- fine_window`` at ``theta_step`` with ``row_width`` rows and all pixels; with one
   seed line only the pairs whose midpoint is within ``fine_band`` of it. Both passes use the
   mirror gate (``MIRROR_TOL_DEG`` = 20 degrees) when gradients are given. Peak with a parabola
   sub-bin offset, then (``refine`` = ``midpoints`` or ``homology``) a weighted
   total-least-squares line through the midpoints of the pairs that voted for it (three
   reweighted passes with a shrinking band).
With a prior angle and a window, only the fine pass over ``prior +- window`` is run (the
authors' tracker).

``score`` is the peak's vote mass (``+- 2`` r bins around it, best of the three angle bins
around it) divided by half the number of pixels used: about the fraction of edge pixels that
have a mirror partner (1 for a perfectly symmetric edge map, clipped to 1).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from itertools import pairwise

import cv2
import numpy as np

from cgavs.vision.image_lines import fold_line  # one fold_line (floats in -> floats out)

_TWO_PI = 2.0 * math.pi
#: Rows with fewer than about this many (ordered) pairs per pixel are listed in full and then
#: band-filtered; denser ones use the searchsorted band path (see :func:`_pairs_in_band`).
_SPARSE_PAIRS = 8


@dataclass(frozen=True)
class SymmetryParams:
    """Detector settings (lengths in pixels, angles in degrees); see the module docstring."""

    theta_step_deg: float = 0.5
    r_step: float = 1.0
    row_width: float = 1.0
    min_pair_dist: float = 5.0
    max_pair_dist: float = 1000.0
    gradient_power: float = 1.0
    min_edge_angle_deg: float = 20.0
    blur_sigma: float = 1.0
    max_points: int = 5000
    coarse_theta_step_deg: float = 3.0
    coarse_row_width: float = 2.0
    coarse_r_step: float = 2.0
    coarse_max_points: int = 600
    coarse_min_points: int = 600
    coarse_band: float = 0.3
    coarse_candidates: int = 4
    coarse_keep_ratio: float = 0.3
    fine_window_deg: float = 2.0
    fine_band: float = 8.0
    refine: str = "homology"
    rerank: str = "homology"
    rerank_cap: float = 2.0
    min_score: float = 0.05
    search_span_deg: float = 9.0
    search_span_px: float = 12.0
    search_min_cost: float = 0.6
    polish_cap: float = 0.75


@dataclass(frozen=True)
class Pairs:
    """Pairs that voted in a :func:`vote` call: angle bin index ``k``, midpoint ``a`` (across,
    the pair's ``r``) and ``b`` (along, the row centre), and weight ``w``."""

    k: np.ndarray
    a: np.ndarray
    b: np.ndarray
    w: np.ndarray


@dataclass(frozen=True)
class SymmetryResult:
    """The detected line ``(theta, r)`` (ARCHITECTURE.md convention), its ``score``, the pixel
    counts (``n_points`` given, ``n_used`` after subsampling, ``subsampled``), ``n_pairs`` that
    supported the final line, the accumulator peak before refinement ``(theta0, r0)``, and
    ``candidates``: ``(theta, r, score)`` of the best line of every fine window, strongest vote
    first (the first is ``(theta, r, score)``); ``coarse``: ``(theta, r, cost)`` of every
    coarse candidate (the best of its 3x3 neighbourhood by the ``verify`` cost, lowest cost
    first; empty without ``verify`` or with a single candidate), for a caller that weighs the
    alternatives with other evidence (e.g. the other camera of a stereo pair)."""

    theta: float
    r: float
    score: float
    n_points: int
    n_used: int
    subsampled: bool
    n_pairs: int
    theta0: float
    r0: float
    candidates: tuple[tuple[float, float, float], ...] = ()
    coarse: tuple[tuple[float, float, float], ...] = ()


def r_bins(r_max: float, r_step: float) -> int:
    """Number of ``r`` bins, odd, centred on 0: bin ``j`` has centre ``(j - (n-1)/2) * r_step``."""
    return 2 * int(math.ceil(r_max / r_step)) + 1


def _hash(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """A 64-bit mix (splitmix64 finaliser) of the float32 bit patterns of ``(X, Y)``: a
    pseudo-random but position-determined number per pixel."""
    xb = np.ascontiguousarray(X, dtype=np.float32).view(np.uint32).astype(np.uint64)
    yb = np.ascontiguousarray(Y, dtype=np.float32).view(np.uint32).astype(np.uint64)
    z = (xb << np.uint64(32)) | yb
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


def subsample(X: np.ndarray, Y: np.ndarray, psi: np.ndarray, max_points: int
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """At most ``max_points`` pixels: those with the smallest position hashes (:func:`_hash`).

    A uniform random-like subset (every pixel equally likely, no preference for a side or a
    direction, unlike a stride over raster order) that depends only on the pixels' positions,
    not on their order. Returns ``(X, Y, psi, subsampled)``."""
    n = X.size
    if n <= max_points:
        return X, Y, psi, False
    h = _hash(X, Y)
    pick = h.argpartition(max_points - 1)[:max_points]
    pick.sort()
    return X[pick], Y[pick], psi[pick], True


def _pairs_in_rows(srt: np.ndarray, shift_g: int, b_psi: int, mask_a: int, dmin_q: int, dmax_q: int,
                   runs: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs ``i < j`` of the sorted keys in the same row (key bits above ``shift_g``) with
    ``dmin_q <= a_j - a_i <= dmax_q`` (``a``: the bits between ``b_psi`` and ``shift_g``).

    Without loops: a row of ``L`` keys starting at ``s`` gives its element of rank ``q`` the
    ``L - 1 - q`` partners after it; ``np.repeat`` over those counts lists every pair of every
    row once (``i``), and ``j = i + 1 + (position within i's run)``. The distance test is applied
    to the listed pairs, so nothing depends on the order of the pixels within a row. ``runs``:
    ``(a values, run starts, run lengths)`` when the caller has them already."""
    m = srt.size
    if m < 2:
        e = np.empty(0, np.int64)
        return e, e
    if runs is None:
        g = srt >> shift_g
        av = (srt >> b_psi) & mask_a
        starts = np.concatenate([[0], np.flatnonzero(g[1:] != g[:-1]) + 1])
        lengths = np.diff(np.concatenate([starts, [m]]))
    else:
        av, starts, lengths = runs
    idx = np.arange(m)
    cnt = np.repeat(lengths + starts - 1, lengths) - idx  # partners after each element
    tot = int(cnt.sum())
    i = np.repeat(idx, cnt)
    j = np.arange(1, tot + 1) - np.repeat(np.cumsum(cnt) - cnt - idx, cnt)
    d = av[j] - av[i]
    ok = (d >= dmin_q) & (d <= dmax_q)
    return i[ok], j[ok]


def _pairs_in_band(srt: np.ndarray, shift_g: int, b_psi: int, mask_a: int, dmin_q: int, dmax_q: int,
                   n_rows: int, centre_q: np.ndarray, band_q: int) -> tuple[np.ndarray, np.ndarray]:
    """Like :func:`_pairs_in_rows`, but only pairs with ``|a_i + a_j - centre_q[k]| <= band_q``
    (midpoint within the band around the line of angle bin ``k``).

    The partners of ``i`` lie in its row with ``a_j`` in ``[c - a_i - band, c - a_i + band]``:
    one contiguous range of the sorted keys (two ``searchsorted``), of which those after ``i``
    are listed (each pair once) and kept if ``dmin <= a_j - a_i <= dmax``; the cost is then about
    one partner per pixel instead of every pair of a row (dense edge maps; for sparse rows, fewer
    than about 4 pairs per pixel, the pairs of :func:`_pairs_in_rows` are filtered instead, with
    the same result). The bounds
    ``c - a_i +- band`` decrease along a row, so they are searched in reversed-row order, where
    they are sorted (sorted needles make ``searchsorted`` several times faster)."""
    m = srt.size
    if m < 2:
        e = np.empty(0, np.int64)
        return e, e
    g = (srt >> shift_g).astype(np.int64)
    av = ((srt >> b_psi) & mask_a).astype(np.int64)
    starts = np.concatenate([[0], np.flatnonzero(g[1:] != g[:-1]) + 1])
    lengths = np.diff(np.concatenate([starts, [m]]))
    if int((lengths * (lengths - 1)).sum()) <= _SPARSE_PAIRS * m:
        # sparse rows (an outline): listing every pair of a row and testing the band is cheaper
        i, j = _pairs_in_rows(srt, shift_g, b_psi, mask_a, dmin_q, dmax_q, (av, starts, lengths))
        inside = np.abs(av[i] + av[j] - centre_q[g[i] // n_rows]) <= band_q
        return i[inside], j[inside]
    c = centre_q[g // n_rows]
    idx = np.arange(m)
    perm = np.repeat(2 * starts + lengths - 1, lengths) - idx  # each row reversed
    top = (1 << b_psi) - 1
    base = g << shift_g
    dt = srt.dtype

    def keys(a_field: np.ndarray, fill: int = 0) -> np.ndarray:
        return (base | (np.clip(a_field, 0, mask_a) << b_psi) | fill).astype(dt)

    lo1 = np.empty(m, np.int64)
    hi1 = np.empty(m, np.int64)
    lo1[perm] = np.searchsorted(srt, keys(c - av - band_q)[perm], side="left")
    hi1[perm] = np.searchsorted(srt, keys(c - av + band_q, top)[perm], side="right")
    ok = (c - av + band_q >= 0) & (c - av - band_q <= mask_a)
    lo = np.maximum(lo1, idx + 1)  # partners after i (so each pair once) ...
    cnt = np.maximum(np.where(ok, hi1 - lo, 0), 0)
    tot = int(cnt.sum())
    nz = np.flatnonzero(cnt)
    cn = cnt[nz]
    i = np.repeat(nz, cn)
    j = np.arange(tot) - np.repeat(np.cumsum(cn) - cn - lo[nz], cn)
    d = av[j] - av[i]  # ... at a pair distance within [dmin, dmax]
    keep = (d >= dmin_q) & (d <= dmax_q)
    i, j = i[keep], j[keep]
    return i, j


#: Mirror gate (see the module docstring): the mirror-invariant gradient angle
#: ``u = arccos(sin(psi - theta_k))`` is quantised into levels of ``tol / _GATE``; a pair votes
#: only if its two levels differ by at most ``_GATE`` and the pixels' ``cos(psi - theta_k)``
#: have opposite signs. Classes are ``2 * _GATE`` levels wide.
_GATE = 4
#: ``psi - theta_k`` is taken in cells of ``2 pi / _PHI_CELLS`` (``round(psi / eps) - round(theta / eps)``)
_PHI_CELLS = 4096
#: mirror gate used by :func:`detect_symmetry` (degrees; ``None`` would switch it off)
MIRROR_TOL_DEG = 20.0
#: a vote's (angle bins) x (pixels) at most this (~100 MB of keys): a theta window that needs
#: more (the stereo re-detection's, wide with a fine ``theta_step_deg``) votes on a uniform
#: subsample of the pixels (:func:`subsample`, reported as ``subsampled``); the config check
#: (cgavs/io/estimate_config.py) keeps the configured passes within it
MAX_VOTE_CELLS = 2_000_000
_STATS: list | None = None  # debugging: (K, n, + keys with partners, listed pairs, kept pairs) per vote


@lru_cache(maxsize=32)
def mirror_table(tol_deg: float, min_edge_angle: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """Per cell ``m`` of the relative gradient angle ``phi = psi - theta = m * 2 pi / _PHI_CELLS``:
    ``minus`` (``cos(phi) < 0``), whether the pixel is used (``|cos(phi)| >= sin(min_edge_angle)``),
    its level ``q = floor(arccos(sin(phi)) / delta)`` (a mirror pair has equal levels and opposite
    ``minus``), its class ``q // (2 _GATE) + 1`` and the neighbouring class nearer to ``q`` (where
    a ``-`` pixel gets its copy). Returns ``(minus, used, q, cls, nb, delta)``, ``delta = tol /
    _GATE`` (radians); read-only (cached)."""
    delta = math.radians(tol_deg) / _GATE
    phi = np.arange(_PHI_CELLS) * (_TWO_PI / _PHI_CELLS)
    ga, gb = np.cos(phi), np.sin(phi)
    minus = ga < 0
    used = np.abs(ga) >= math.sin(math.radians(min_edge_angle))
    q = np.floor(np.arccos(np.clip(gb, -1.0, 1.0)) / delta).astype(np.int64)
    cls = q // (2 * _GATE) + 1
    nb = np.where(q % (2 * _GATE) < _GATE, cls - 1, cls + 1)
    for arr in (minus, used, q, cls, nb):
        arr.setflags(write=False)
    return minus, used, q, cls, nb, delta


@lru_cache(maxsize=32)
def _or_tables(tol_deg: float, min_edge_angle: float, s_s: int, dtype: str) -> tuple[np.ndarray, np.ndarray]:
    """OR-tables over the phi cells for the keys of :func:`_vote_mirror` (sign bits at ``s_s``,
    class bits at ``s_s + 2``): class, sign and level-in-class bits of a pixel's key and of its
    copy (``-`` pixels only), ``-1`` where there is none."""
    minus, used, q, cls, nb, _ = mirror_table(tol_deg, min_edge_angle)
    s_c = s_s + 2
    level = q - 2 * _GATE * (cls - 1) + _GATE  # 0..15: the gate compares these within a class
    t1 = np.where(used, (cls << s_c) | (minus.astype(np.int64) << s_s) | level, -1)
    t2 = np.where(used & minus, (nb << s_c) | (1 << s_s) | (q - 2 * _GATE * (nb - 1) + _GATE), -1)
    t1, t2 = t1.astype(dtype), t2.astype(dtype)
    t1.setflags(write=False)
    t2.setflags(write=False)
    return t1, t2


@lru_cache(maxsize=32)
def _gate_weights(tol_deg: float, power: float) -> np.ndarray:
    """Mirror weights ``((1 + cos(d delta)) / 2) ** power`` (``delta`` of :func:`mirror_table`) of
    a ``+ -`` pair by its level difference, indexed by ``l_j - l_i + _GATE`` (``d = l_i - l_j``:
    the table of ``d = -_GATE..._GATE`` reversed, so the same floats as indexing it by
    ``d + _GATE``; it is symmetric anyway, cos being even, so a pair's weight does not depend on
    which of its two keys comes first); read-only (cached)."""
    delta = math.radians(tol_deg) / _GATE
    w = ((0.5 * (1.0 + np.cos(np.arange(-_GATE, _GATE + 1) * delta))) ** power)[::-1].copy()
    w.setflags(write=False)
    return w


def rotate_quantise(X: np.ndarray, Y: np.ndarray, thetas: np.ndarray, rho: int, a_quant: int,
                    row_width: float, dtype: type = np.int32) -> np.ndarray:
    """``(2 K, n)`` integers: rows ``0..K-1`` the quantised across-coordinate
    ``floor((a + rho) a_quant + 1/2)``, rows ``K..2K-1`` the row ``floor((b + rho) / row_width)``
    (float32, both >= 0 so truncation is the floor). ``np.einsum``, not ``@``: OpenBLAS would wake
    its threads for these thin products, which costs more than the product."""
    K = thetas.size
    c, s = np.cos(thetas), np.sin(thetas)
    R = np.empty((2 * K, 3))
    R[:K, 0], R[:K, 1], R[:K, 2] = c * a_quant, s * a_quant, rho * a_quant + 0.5
    R[K:, 0], R[K:, 1], R[K:, 2] = -s / row_width, c / row_width, rho / row_width
    P = np.stack([np.asarray(X, np.float32), np.asarray(Y, np.float32), np.ones(np.size(X), np.float32)])
    return np.einsum("ij,jk->ik", R.astype(np.float32), P).astype(dtype)


def phi_cells(psi: np.ndarray, thetas: np.ndarray, dtype: type = np.int32) -> np.ndarray:
    """``(len(thetas), len(psi))`` cells (``dtype``, int32 by default) of ``psi - theta`` for
    :func:`mirror_table`."""
    eps = _TWO_PI / _PHI_CELLS
    pq = np.floor(np.asarray(psi, np.float64) * (1.0 / eps) + 0.5).astype(dtype)
    tq = np.floor(np.asarray(thetas, np.float64) * (1.0 / eps) + 0.5).astype(dtype)
    cells = pq[None, :] - tq[:, None]
    cells &= _PHI_CELLS - 1
    return cells


def _max_radius(X: np.ndarray, Y: np.ndarray) -> float:
    """``max sqrt(X^2 + Y^2)`` in float64 (the square root of the largest square: the same number,
    one pass fewer)."""
    x = X.astype(np.float64)
    q = x * x
    y = Y.astype(np.float64)
    y *= y
    q += y
    return math.sqrt(float(np.maximum.reduce(q)))


@lru_cache(maxsize=32)
def _split_table(tol_deg: float, min_edge_angle: float, s_c: int, dtype: str) -> tuple[np.ndarray, int, int]:
    """OR-table over the phi cells for the keys of :func:`_vote_mirror` without copies
    (``split``): slot bits at ``s_c`` and the level ``q`` in the lowest ``L`` bits, ``-1`` for unused
    cells. A ``-`` pixel of class ``c = q // (2 _GATE)`` has slot ``2 c + 3``, a ``+`` pixel
    with ``m = (q + _GATE) // (2 _GATE)`` slot ``2 m + 2``: the - classes a ``+`` pixel can pair
    with (levels within ``_GATE``) are ``m - 1`` and ``m``, the slots just below and above its
    own. Returns ``(table, L, slot bits)``; read-only (cached)."""
    minus, used, q, _, _, _ = mirror_table(tol_deg, min_edge_angle)
    slot = np.where(minus, 2 * (q // (2 * _GATE)) + 3, 2 * ((q + _GATE) // (2 * _GATE)) + 2)
    n_lev = (int(q.max()) + 2 * _GATE + 1).bit_length()  # 2^L > q_max + 2 _GATE + 1
    n_slot = int(slot.max() + 1).bit_length()  # the largest slot <= 2^n_slot - 2: rows differ by > 1
    t = np.where(used, (slot << s_c) | q, -1).astype(dtype)
    t.setflags(write=False)
    return t, n_lev, n_slot


_ROWS3 = np.arange(3)[:, None]
_ROWS3.setflags(write=False)
_ENDS = np.array([[0, 1], [1, 2]])  # rows of T (below): the first keys of both runs, their ends
_ENDS.setflags(write=False)


def _rotate(X: np.ndarray, Y: np.ndarray, Rcs: np.ndarray, rho: int, a_quant: int,
            row_width: float, dtype: type) -> np.ndarray:
    """:func:`rotate_quantise` from the angle part ``Rcs`` of the coefficients
    (:func:`_angle_terms`; the same numbers)."""
    K = Rcs.shape[0] // 2
    R = np.empty((2 * K, 3), np.float32)  # the float64 coefficients rounded to float32
    R[:, :2] = Rcs
    R[:K, 2] = rho * a_quant + 0.5
    R[K:, 2] = rho / row_width
    P = np.empty((3, np.size(X)), np.float32)
    P[0] = X
    P[1] = Y
    P[2] = 1.0
    return np.einsum("ij,jk->ik", R, P).astype(dtype)


@lru_cache(maxsize=128)
def _angle_terms(theta_bytes: bytes, a_quant: int, row_width: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """What :func:`_vote_mirror` needs of its angle bins ``np.frombuffer(theta_bytes)`` (float64):
    ``c, s = cos, sin``, their cells ``tq`` (:func:`_cells`) and ``Rcs``, the angle part of
    :func:`_rotate`'s coefficients as float32, rows ``k`` ``(c a_quant, s a_quant)`` and rows
    ``K + k`` ``(-s / row_width, c / row_width)``. Cached (the coarse pass has the same bins in
    every image: ~25 us per image; a fine window recurs whenever an axis falls in the same bin
    again, and 128 entries of a few hundred bytes each keep many: ~30 us per miss); read-only."""
    thetas = np.frombuffer(theta_bytes, np.float64)
    K = thetas.size
    c, s = np.cos(thetas), np.sin(thetas)
    cs = np.empty((K, 2))  # (np.stack costs more than its copies here)
    cs[:, 0] = c
    cs[:, 1] = s
    Rcs = np.empty((2 * K, 2), np.float32)
    np.multiply(cs, a_quant, out=Rcs[:K])
    np.divide(cs[:, ::-1], row_width, out=Rcs[K:])
    Rcs[K:, 0] *= -1  # -(s / w) = (-s) / w, and rounding is symmetric
    tq = _cells(thetas)
    for a in (c, s, tq, Rcs):
        a.setflags(write=False)
    return c, s, tq, Rcs


def _cells(v: np.ndarray) -> np.ndarray:
    """``floor(v / eps + 1/2) mod _PHI_CELLS`` (``intp``), ``eps = 2 pi / _PHI_CELLS``: the cell of
    an angle, as :func:`phi_cells` rounds it."""
    q = np.multiply(v, 1.0 / (_TWO_PI / _PHI_CELLS), dtype=np.float64)
    q += 0.5
    np.floor(q, out=q)
    q = q.astype(np.intp)
    q &= _PHI_CELLS - 1
    return q


@lru_cache(maxsize=64)
def _key_layout(tol_deg: float, min_edge_angle: float, split: bool, b_a: int, b_row: int) -> tuple:
    """The key layout of :func:`_vote_mirror` for ``b_a`` bits of ``a`` and ``b_row`` bits of the
    row: ``(L, s_s, s_r, dtype, udt, t1, t2)`` (level bits, shift of the run code, shift of the
    row, key type, its unsigned type, OR-tables of the key and, with copies, of the copy: see
    :func:`_or_tables` and :func:`_split_table`); cached."""
    if split:
        L, n_slot = _split_table(tol_deg, min_edge_angle, 0, "int64")[1:]
        s_s = L + b_a  # bits 0..L-1: the level q, then a, then the slot
        s_r = s_s + n_slot
    else:
        cls = mirror_table(tol_deg, min_edge_angle)[3]
        L = 4  # bits 0-3: level within the class (+ _GATE), then a, then 2 sign bits
        s_s = L + b_a
        # sign bits 00 (+) or 01 (-): a + run and the - run of its row and class differ by 1 in
        # the run code, any other neighbours by more
        s_r = s_s + 2 + int(cls.max() + 1).bit_length()
    top = s_r + b_row
    dtype = np.int32 if top <= 31 else np.int64
    udt = np.uint32 if top <= 31 else np.uint64  # x.view(udt) <= b: 0 <= x <= b in one test
    if split:
        t1, t2 = _split_table(tol_deg, min_edge_angle, s_s, np.dtype(dtype).str)[0], None
    else:
        t1, t2 = _or_tables(tol_deg, min_edge_angle, s_s, np.dtype(dtype).str)
    return L, s_s, s_r, dtype, udt, t1, t2


def _empty_pairs() -> Pairs:
    return Pairs(np.empty(0, np.int64), np.empty(0), np.empty(0), np.empty(0))


def _vote_mirror(X: np.ndarray, Y: np.ndarray, psi: np.ndarray, thetas: np.ndarray, *, r_step: float,
                 r_max: float, row_width: float, min_dist: float, max_dist: float, gradient_power: float,
                 min_edge_angle: float, a_quant: int, return_pairs: bool,
                 band_point: tuple[float, float] | None, band: float, tol_deg: float, copies: bool = True,
                 split: bool = False) -> tuple[np.ndarray, Pairs | None]:
    """:func:`vote` with the mirror gate (``tol_deg``), see the module docstring ("Mirror gate").

    Per angle bin and pixel one key ``row | class | sign | a | level-in-class`` (int32 when it
    fits), plus a copy in the nearer neighbouring class for pixels with ``cos(psi - theta) < 0``
    (``-``); unused pixels and slots are ``-1``. Each angle's keys are sorted on their own
    (``np.sort(axis=1)``, no angle bits needed). A run of ``+`` keys followed by the run of ``-``
    keys of the same row and class gives all its ``+ x -`` pairs (``np.repeat`` over run
    lengths); a pair is kept if ``min <= |a_i - a_j| <= max``, its levels differ by at most
    ``_GATE`` and (with a band) its midpoint is in the band. Every pair of opposite signs and
    levels within the gate is listed exactly once: the ``+`` pixel's class is that of the ``-``
    pixel or of its copy, never both. Every index array is in range by construction, so the
    takes use ``mode="wrap"`` (the same elements, ~1/3 faster than the default bounds check).

    ``split`` (no copies, the same pairs): one key ``row | slot | a | level`` per used pixel
    (:func:`_split_table`); the ``+`` run of a row and slot pairs with the ``-`` run just before
    it and with the one just after it (both: run codes one apart); ``copies`` is then ignored.
    The pairs come out in another order, so the float sums of a bin may differ in the last bits
    from the copies'."""
    K, n = thetas.size, X.size
    nr = r_bins(r_max, r_step)
    r_pix = _max_radius(X, Y)
    rho = int(math.ceil(r_pix)) + 1
    m_bin = 2 * a_quant * r_step
    m_int = abs(m_bin - round(m_bin)) < 1e-9 and round(m_bin) % 2 == 0
    m_bin = int(round(m_bin))
    half = (nr - 1) // 2
    n_rows = int(2 * rho / row_width) + 2
    n_a = int(math.ceil(2 * rho * a_quant)) + 2
    dmin_q = max(int(math.ceil(min_dist * a_quant - 1e-9)), 1)
    dmax_q = min(int(math.floor(max_dist * a_quant + 1e-9)), n_a)
    b_a = int(n_a).bit_length()
    L, s_s, s_r, dtype, udt, t1, t2 = _key_layout(float(tol_deg), float(min_edge_angle), bool(split), b_a,
                                                  int(n_rows - 1).bit_length())
    lmask = (1 << L) - 1
    amask = (1 << b_a) - 1
    c, s, tq, Rcs = _angle_terms(thetas.tobytes(), a_quant, float(row_width))
    # intp cells of psi - theta (take() would convert int32 indices first), not reduced to
    # [0, _PHI_CELLS): take's mode="wrap" does that (both terms are in [0, _PHI_CELLS) here)
    pq = _cells(psi)
    ab = _rotate(X, Y, Rcs, rho, a_quant, row_width, dtype)
    base = ab[K:]
    base <<= s_r
    a_bits = ab[:K]
    a_bits <<= L
    base |= a_bits
    cells = np.subtract(pq[None, :], tq[:, None])
    nc = n if t2 is not None and copies else 0  # copies
    W = n + nc + 1  # the extra -1: every angle's sorted keys start with a -1 run
    keys = np.empty((K, W), dtype)
    # take() into a contiguous array (a strided out= would be buffered), then OR into place
    np.bitwise_or(t1.take(cells, mode="wrap"), base, out=keys[:, :n])
    if nc:
        np.bitwise_or(t2.take(cells, mode="wrap"), base, out=keys[:, n:2 * n])
    keys[:, W - 1] = -1
    keys.sort(axis=1)
    srt = keys.ravel()
    N = srt.size
    g = srt >> s_s  # run code (-1 for unused)
    bnd = np.empty(N + 1, bool)  # a run starts at q (and q = N, the end)
    np.not_equal(g[1:], g[:-1], out=bnd[1:N])
    bnd[0] = bnd[N] = True
    starts = bnd.nonzero()[0]
    gs = g.take(starts, mode="wrap")  # (N wraps to the -1 at 0: a -1 run is never in a block)
    blk = ((gs[1:] - gs[:-1]) == 1).nonzero()[0]  # two runs whose codes are one apart: a + and a - run
    # per block: first key of the first run, first key of the second, end of the second
    T = starts.take(blk + _ROWS3, mode="wrap")
    kb = T[0] // W  # and its angle bin
    centre_q = None
    if band_point is not None and blk.size:
        rk = band_point[0] * c + band_point[1] * s
        bq = int(math.ceil(2.0 * band * a_quant))
        centre_q = np.rint(2.0 * (rk + rho) * a_quant).astype(dtype)
        centre_q -= bq  # (the band's lower end: centre - bq, what the tests below subtract)
    if centre_q is not None:
        # blocks whose a_i + a_j range (runs are sorted by a) misses the band list nothing
        ends = T.take(_ENDS, axis=0, mode="wrap")  # (2, 2, nb): the first keys of both runs,
        ends[1] -= 1  # then their last ones
        av = srt.take(ends, mode="wrap")
        av >>= L
        av &= amask
        sums = av[:, 0] + av[:, 1]  # a_i + a_j ranges from sums[0] to sums[1]
        sums -= centre_q.take(kb, mode="wrap")  # (both minus centre - bq)
        ok_b = sums[0] <= 2 * bq
        ok_b &= sums[1] >= 0
        hit = ok_b.nonzero()[0]
        T = T.take(hit, axis=1, mode="wrap")
        kb = kb.take(hit, mode="wrap")
    nb = kb.size
    if nb == 0:
        return np.zeros((K, nr)), (_empty_pairs() if return_pairs else None)
    pl = T[1] - T[0]
    cpl = pl.cumsum()
    E = int(cpl[-1])
    # per key of a first run (its block's record repeated): elem - arange(E), jb + its first
    # pair's index (the first partner T[1] plus the second run's length T[2] - T[1]), the length
    # of the second run, the angle bin
    M = np.empty((nb, 4), np.intp)
    np.subtract(T[1], cpl, out=M[:, 0])
    M[:, 1] = T[2]
    np.subtract(T[2], T[1], out=M[:, 2])
    M[:, 3] = kb
    M = M.repeat(pl, axis=0)
    elem = np.arange(E)
    elem += M[:, 0]
    ecnt = M[:, 2]
    cec = ecnt.cumsum()
    tot = int(cec[-1])
    jb = M[:, 1] - cec  # its first partner minus its first pair's index
    ve = srt.take(elem, mode="wrap")
    ke = M[:, 3]  # angle bin of each key
    # A block is two adjacent runs whose codes are one apart, a + run and a - run (with copies
    # always the + run first; without, either way round): i is a key of the first run, j one of
    # the second (every test and every voted number is symmetric in the two). The tests on one
    # difference of the two keys: with dl = l_j - l_i and da = a_j - a_i (in the key's units)
    #   Z = key_j - key_i - (1 << s_s) + _GATE = 2^L da + (dl + _GATE).
    # The gate holds iff dl + _GATE is in [0, 2 _GATE], and the level bits can tell: with copies
    # + levels are 4..11 and - levels 0..15, so dl + _GATE is in [-7, 15] (L = 4); without, the
    # levels are q itself and 2^L > q_max + 2 _GATE. So Z & (2^L - 1) <= 2 _GATE exactly then,
    # and then Z >> L = da. X = Z - 2^L (1 - dmin) turns |da| >= dmin into one unsigned test.
    ae = ve >> L
    ae &= amask  # a of each key
    ae <<= 1
    ae += 1 - dmin_q  # 2 a_i + 1 - dmin
    PD = np.empty((E, 2 if centre_q is not None else 1), dtype)
    np.add(ve, (1 << s_s) - _GATE + (1 << L) * (1 - dmin_q), out=PD[:, 0])
    if centre_q is not None:
        # a_i + a_j - centre + bq = (2 a_i - centre + bq) + da in [0, 2 bq]; with the level
        # part (in [0, 2 _GATE] for a pair within the gate):
        # X + 2^L (2 a_i - centre + bq + 1 - dmin) in [0, 2^L (2 bq + 1) - 1]
        de = ae - centre_q.take(ke, mode="wrap")  # (centre_q holds centre - bq)
        np.left_shift(de, L, out=PD[:, 1])
    r = np.arange(E).repeat(ecnt)  # pair -> its key of the first run
    j = jb.take(r, mode="wrap")
    j += np.arange(tot)  # pair -> its key of the second run
    PDr = PD.take(r, axis=0, mode="wrap")
    X = srt.take(j, mode="wrap")
    X -= PDr[:, 0]
    ok = (X & lmask) <= 2 * _GATE
    ok &= X.view(udt) >= (1 << L) * (2 * dmin_q - 1)  # |da| >= dmin
    if dmax_q < n_a - 1:  # else |da| <= n_a - 1 <= dmax always
        ok &= (X + (1 << L) * (1 - dmin_q + dmax_q)).view(udt) <= (2 << L) * dmax_q + 2 * _GATE
    if centre_q is not None:
        V = PDr[:, 1] + X
        ok &= V.view(udt) <= (1 << L) * (2 * bq + 1) - 1
    sel = ok.nonzero()[0]
    if _STATS is not None:
        _STATS.append((K, n, E, tot, sel.size))
    rs = r.take(sel, mode="wrap")
    Xs = X.take(sel, mode="wrap")
    wi = Xs & lmask  # l_j - l_i + _GATE (the weight table below is indexed by l_i - l_j + _GATE)
    Xs >>= L  # da + dmin - 1
    asum = ae.take(rs, mode="wrap")
    asum += Xs  # a_i + a_j
    if m_int and m_bin & (m_bin - 1) == 0:
        # floor division by a power of two is an arithmetic shift (same bins); + half folded in
        rb = asum + (m_bin // 2 - 2 * a_quant * rho + half * m_bin)
        rb >>= m_bin.bit_length() - 1
    elif m_int:
        rb = (asum + (m_bin // 2 - 2 * a_quant * rho)) // m_bin + half
    else:
        rb = np.floor((asum * (0.5 / a_quant) - rho) / r_step + 0.5).astype(np.int64) + half
    if r_max < r_pix + 0.5:  # else every midpoint (|a| <= r_pix + 1/(2 a_quant)) has its bin
        okr = (rb >= 0) & (rb < nr)
        rs, asum, rb, wi = rs[okr], asum[okr], rb[okr], wi[okr]
    kr = ke.take(rs, mode="wrap")
    flat = kr * nr
    flat += rb
    w = _gate_weights(float(tol_deg), float(gradient_power)).take(wi, mode="wrap")
    acc = np.bincount(flat, weights=w, minlength=K * nr)
    pairs = None
    if return_pairs:
        amid = asum * (0.5 / a_quant) - rho
        if row_width == 1.0:  # (x + 0.5) * 1 - rho = x + (0.5 - rho): half-integers, exact
            bmid = (ve.take(rs, mode="wrap") >> s_r) + (0.5 - rho)
        else:
            bmid = ((ve.take(rs, mode="wrap") >> s_r) + 0.5) * row_width - rho
        pairs = Pairs(kr, amid, bmid, w)
    return acc.reshape(K, nr), pairs


def vote(X: np.ndarray, Y: np.ndarray, psi: np.ndarray | None, thetas: np.ndarray, *,
         r_step: float, r_max: float, row_width: float, min_dist: float, max_dist: float,
         gradient_power: float = 0.0, min_edge_angle: float = 0.0, a_quant: int = 4,
         return_pairs: bool = False, band_point: tuple[float, float] | None = None,
         band: float = 0.0, mirror_tol_deg: float | None = None, mirror_copies: bool = True
         ) -> tuple[np.ndarray, Pairs | None]:
    """Hough accumulator ``(len(thetas), r_bins(r_max, r_step))`` (float64) of mirror pairs.

    ``X, Y``: pixel positions relative to the image centre; ``psi``: gradient angles (needed
    when ``gradient_power > 0`` or ``min_edge_angle > 0``); ``thetas``: the angle bins (radians,
    any values). With ``band_point`` ``m``, only pairs whose midpoint is within ``band`` px of
    the line through ``m`` at each angle (``r = m . n_k``) are formed and voted (see
    :func:`_pairs_in_band`), which is what the fine pass around one candidate line needs.
    A pixel takes part in bin ``theta_k`` only if its edge direction makes at least
    ``min_edge_angle`` degrees with the pair direction ``n_k``, i.e.
    ``|cos(psi - theta_k)| >= sin(min_edge_angle)``: pixels of an edge that runs along a row
    would pair with each other and smear the accumulator (and cost quadratic time). Positions
    ``a`` are quantised to ``1/a_quant`` px for sorting and voting.

    ``mirror_tol_deg`` (with ``psi``): the mirror gate of the module docstring, only pairs whose
    gradients can be mirror images (within about that many degrees) are listed and voted
    (:func:`_vote_mirror`; the pruning by ``min_edge_angle`` is then taken from the same
    ``psi - theta`` table). ``mirror_copies=False`` drops the copies of ``-`` pixels in the
    neighbouring class: then a pair also has to share a class (pairs across a class boundary
    are lost; for tests and experiments). With the gate and ``return_pairs=False`` the pairs are
    listed from keys without copies (the same pairs in another order: a bin's sum may differ from
    the one with ``return_pairs=True`` in the last bits).
    """
    X = np.asarray(X, dtype=np.float32)
    Y = np.asarray(Y, dtype=np.float32)
    thetas = np.asarray(thetas, dtype=np.float64)
    K, n = thetas.size, X.size
    nr = r_bins(r_max, r_step)
    if n < 2 or K == 0:
        return np.zeros((K, nr)), (_empty_pairs() if return_pairs else None)
    if mirror_tol_deg is not None and psi is not None:
        return _vote_mirror(X, Y, psi, thetas, r_step=r_step, r_max=r_max, row_width=row_width,
                            min_dist=min_dist, max_dist=max_dist, gradient_power=gradient_power,
                            min_edge_angle=min_edge_angle, a_quant=a_quant, return_pairs=return_pairs,
                            band_point=band_point, band=band, tol_deg=mirror_tol_deg,
                            copies=mirror_copies, split=mirror_copies and not return_pairs)
    acc = np.zeros(K * nr, dtype=np.float64)
    empty = _empty_pairs()
    use_grad = gradient_power > 0 and psi is not None
    rho = int(math.ceil(float(np.sqrt(X.astype(np.float64) ** 2 + Y.astype(np.float64) ** 2).max()))) + 1
    clip = r_max < rho
    m_bin = 2 * a_quant * r_step
    m_int = abs(m_bin - round(m_bin)) < 1e-9 and round(m_bin) % 2 == 0
    m_bin = int(round(m_bin))
    n_rows = int(2 * rho / row_width) + 2
    n_a = int(math.ceil(2 * rho * a_quant)) + 2
    b_psi = 4 if use_grad else 0
    dmin_q = max(int(math.ceil(min_dist * a_quant - 1e-9)), 1)
    dmax_q = min(int(math.floor(max_dist * a_quant + 1e-9)), n_a)
    b_a = int(n_a + dmax_q).bit_length()  # headroom: a + dmax never carries into the row bits
    b_r = int(n_rows - 1).bit_length()
    b_k = 31 - b_psi - b_a - b_r
    dtype = np.int32
    if b_k < 3:
        dtype, b_k = np.int64, 62 - b_psi - b_a - b_r
    chunk = min(1 << b_k, K)
    psi_q = None
    if use_grad:
        psi_q = (np.floor(np.mod(np.asarray(psi, np.float64), _TWO_PI) * (16 / _TWO_PI)).astype(dtype)
                 & 15)
    P = np.stack([X, Y])  # (2, n)
    edge_cos = math.sin(math.radians(min_edge_angle)) if psi is not None else 0.0
    if edge_cos > 0:
        ps = np.asarray(psi, dtype=np.float64)
        G = np.stack([np.cos(ps), np.sin(ps)]).astype(np.float32)
    shift_g = b_a + b_psi
    mask_a = (1 << b_a) - 1
    half = (nr - 1) // 2
    out_pairs: list[tuple] = []
    for k0 in range(0, K, chunk):
        th = thetas[k0:k0 + chunk]
        kc = th.size
        c = np.cos(th).astype(np.float32)
        s = np.sin(th).astype(np.float32)
        ab = np.concatenate([np.stack([c, s], 1), np.stack([-s, c], 1)]) @ P  # (2kc, n)
        row = ((ab[kc:] + rho) * (1.0 / row_width)).astype(dtype)  # >= 0: truncation == floor
        aq = np.rint((ab[:kc] + rho) * a_quant).astype(dtype)
        key = ((np.arange(kc, dtype=dtype)[:, None] * n_rows + row) << shift_g) | (aq << b_psi)
        if use_grad:
            key |= psi_q[None, :]
        if edge_cos > 0:
            # |cos(psi - theta)|: pixels whose edge runs (nearly) along the row are left out
            cs = np.abs(np.stack([c, s], 1) @ G)
            key = key[cs >= edge_cos]
        srt = np.sort(key.ravel())
        if band_point is None:
            i, j = _pairs_in_rows(srt, shift_g, b_psi, mask_a, dmin_q, dmax_q)
        else:
            rk = band_point[0] * np.cos(th) + band_point[1] * np.sin(th)
            centre_q = np.rint(2.0 * (rk + rho) * a_quant).astype(np.int64)
            i, j = _pairs_in_band(srt, shift_g, b_psi, mask_a, dmin_q, dmax_q, n_rows, centre_q,
                                  int(math.ceil(2.0 * band * a_quant)))
        if i.size == 0:
            continue
        g = srt[i] >> shift_g
        av = (srt >> b_psi) & mask_a
        kk = g // n_rows
        asum = av[i] + av[j]  # = 2 a_quant (a_mid + rho)
        if m_int:
            rb = (asum + (m_bin // 2 - 2 * a_quant * rho)) // m_bin + half
        else:
            rb = np.floor((asum * (0.5 / a_quant) - rho) / r_step + 0.5).astype(np.int64) + half
        flat = (kk + k0) * nr + rb
        if clip:
            ok = (rb >= 0) & (rb < nr)
            i, j, kk, flat, g, asum = i[ok], j[ok], kk[ok], flat[ok], g[ok], asum[ok]
        if use_grad:
            # mirror weight from a table over (bin, psi_i + psi_j), see the module docstring
            psum = (srt[i] & 15) + (srt[j] & 15)
            ang = (np.arange(31)[None, :] + 1.0) * (_TWO_PI / 16) - 2.0 * th[:, None]
            table = (0.5 * (1.0 - np.cos(ang))) ** gradient_power
            w = table[kk, psum]
            acc += np.bincount(flat, weights=w, minlength=K * nr)
        else:
            w = np.ones(i.size)
            acc += np.bincount(flat, minlength=K * nr)
        if return_pairs:
            amid = asum * (0.5 / a_quant) - rho
            bmid = ((g % n_rows) + 0.5) * row_width - rho
            out_pairs.append((kk + k0, amid, bmid, w))
    pairs = None
    if return_pairs:
        if out_pairs:
            pairs = Pairs(*(np.concatenate(v) for v in zip(*out_pairs, strict=True)))
        else:
            pairs = empty
    return acc.reshape(K, nr), pairs


def _blur(acc: np.ndarray, sigma: float, wrap: bool) -> np.ndarray:
    """Gaussian blur (``sigma`` bins on both axes); with ``wrap`` the angle axis is periodic with
    ``r -> -r`` (row ``k + K`` is row ``k`` reversed)."""
    if sigma <= 0:
        return acc
    pad = int(math.ceil(3 * sigma))
    if wrap:  # (the float32 copy is made by the concatenation)
        pad = min(pad, acc.shape[0])
        a = np.concatenate([acc[-pad:, ::-1], acc, acc[:pad, ::-1]], dtype=np.float32)
        out = cv2.GaussianBlur(a, (0, 0), sigmaX=sigma, sigmaY=sigma, borderType=cv2.BORDER_CONSTANT)
        return out[pad:-pad]
    return cv2.GaussianBlur(acc.astype(np.float32), (0, 0), sigmaX=sigma, sigmaY=sigma,
                            borderType=cv2.BORDER_CONSTANT)


def _neighbour(acc: np.ndarray, k: int, j: int, wrap: bool) -> tuple[float, float]:
    """Values at (k-1, j) and (k+1, j), wrapping the angle axis with r reversed, 0 outside."""
    K, nr = acc.shape
    vals = []
    for kk in (k - 1, k + 1):
        if 0 <= kk < K:
            vals.append(float(acc[kk, j]))
        elif wrap:
            vals.append(float(acc[kk % K, nr - 1 - j]))
        else:
            vals.append(0.0)
    return vals[0], vals[1]


def _parabola(fm: float, f0: float, fp: float) -> float:
    den = fm - 2.0 * f0 + fp
    if den >= 0:
        return 0.0
    return min(max(0.5 * (fm - fp) / den, -0.5), 0.5)


def peaks(acc: np.ndarray, n_peaks: int, wrap: bool, sigma: float, nms: tuple[int, int] = (5, 7),
          min_ratio: float = 0.0) -> list[tuple[int, int, float, float, float]]:
    """Up to ``n_peaks`` non-maximum-suppressed peaks of the blurred accumulator, best first, as
    ``(k, j, value, dk, dj)`` with ``(dk, dj)`` the sub-bin parabola offsets; only those whose
    value is at least ``min_ratio`` times the best one's (the weaker ones get no parabolas).

    Only the ``r`` columns around the non-zero ones are processed (symmetric about the centre
    column, so the ``theta -> theta + pi, r -> -r`` wrap stays a reversal; a margin wider than
    the blur kernel and the suppression window keeps the result identical)."""
    K, nr = acc.shape
    cols = acc.any(axis=0).nonzero()[0]
    if cols.size == 0:
        return []
    mid = (nr - 1) // 2
    m = max(mid - int(cols[0]), int(cols[-1]) - mid) + int(math.ceil(4 * sigma)) + nms[1] + 2
    if 2 * m + 1 < nr and nr % 2 == 1:
        out = _peaks(acc[:, mid - m:mid + m + 1], n_peaks, wrap, sigma, nms, min_ratio)
        return [(k, j + mid - m, v, dk, dj) for k, j, v, dk, dj in out]
    return _peaks(acc, n_peaks, wrap, sigma, nms, min_ratio)


@lru_cache(maxsize=8)
def _ones(shape: tuple[int, int]) -> np.ndarray:
    kern = np.ones(shape, np.uint8)
    kern.setflags(write=False)
    return kern


def _peaks(acc: np.ndarray, n_peaks: int, wrap: bool, sigma: float, nms: tuple[int, int],
           min_ratio: float = 0.0) -> list[tuple[int, int, float, float, float]]:
    """:func:`peaks` on the (already cropped) accumulator.

    One peak: the first global maximum (in row-major order), without the suppression. It is the
    suppression's best peak: no value exceeds it, so it survives the dilation, and the stable
    sort by value puts the first of equal maxima first."""
    sm = _blur(acc, sigma, wrap)
    K, nr = sm.shape
    if n_peaks == 1:
        best = int(sm.argmax())
        order = [best] if sm.flat[best] > 0 else []
    else:
        kern = _ones(tuple(nms))
        if wrap:
            pad = min(nms[0], K)
            big = np.concatenate([sm[-pad:, ::-1], sm, sm[:pad, ::-1]])
            dil = cv2.dilate(big, kern)[pad:-pad]
        else:
            dil = cv2.dilate(sm, kern)
        cand = ((sm >= dil) & (sm > 0)).ravel().nonzero()[0]
        vals = sm.ravel()[cand]
        order = cand[(-vals).argsort(kind="stable")][:n_peaks].tolist()
    out = []
    for flat in order:
        k, j = divmod(flat, nr)
        v = float(sm[k, j])
        if out and v < min_ratio * out[0][2]:
            break  # best first: the rest are weaker still
        fm, fp = _neighbour(sm, k, j, wrap)
        dk = _parabola(fm, v, fp)
        jm = float(sm[k, j - 1]) if j > 0 else 0.0
        jp = float(sm[k, j + 1]) if j < nr - 1 else 0.0
        out.append((k, j, v, dk, _parabola(jm, v, jp)))
    return out


def _peak_mass(acc: np.ndarray, k: int, j: int, r_half_bins: int, wrap: bool) -> float:
    K, nr = acc.shape
    best = 0.0
    for kk in (k - 1, k, k + 1):
        jj = j
        if not 0 <= kk < K:
            if not wrap:
                continue
            kk, jj = kk % K, nr - 1 - j
        lo, hi = max(jj - r_half_bins, 0), min(jj + r_half_bins + 1, nr)
        best = max(best, float(np.add.reduce(acc[kk, lo:hi])))
    return best


def _mean(a: np.ndarray) -> np.floating:
    """``np.mean(a)`` of a 1-D float32/float64 array without its Python wrapper (the same number,
    of the array's precision: ``np.mean`` is this sum divided by the count, cast back to the
    array's type, which NumPy 1.x's casting rules would not do by themselves)."""
    if a.ndim == 1 and a.dtype in (np.float32, np.float64) and a.size:
        return a.dtype.type(np.add.reduce(a) / a.size)
    return np.mean(a)


def fit_midpoints(pairs: Pairs, thetas: np.ndarray, theta: float, r: float, *, band: float,
                  angle_band: float, iterations: int = 3) -> tuple[float, float, int]:
    """Weighted total-least-squares line through the midpoints of the pairs near ``(theta, r)``.

    A pair voted at angle ``thetas[k]`` with midpoint ``(a, b)`` in that bin's rotated frame, i.e.
    at ``a n_k + b t_k`` relative to the image centre. Pairs whose angle is within
    ``angle_band`` (radians) of ``theta`` and whose midpoint is within ``band`` px of the current
    line are kept; the line is refitted (principal axis of the weighted midpoints, closed form
    for the 2x2 covariance) and the band halved, ``iterations`` times. Returns
    ``(theta, r, n_pairs)`` (unfolded)."""
    thetas = np.asarray(thetas, dtype=np.float64)
    z = np.exp(2j * (thetas - theta))
    dth = np.arctan2(z.imag, z.real) / 2  # per bin, angle difference modulo pi (np.angle(z) / 2)
    # (this take checks pairs.k against thetas; the later ones index what it validated: "wrap"
    # takes the same elements without a second bounds check)
    sel = (np.abs(dth) <= angle_band).take(pairs.k).nonzero()[0]
    if sel.size == 0:
        return theta, r, 0
    k = pairs.k.take(sel, mode="wrap")
    c, s = np.cos(thetas).take(k, mode="wrap"), np.sin(thetas).take(k, mode="wrap")
    a, b, w0 = (v.take(sel, mode="wrap") for v in (pairs.a, pairs.b, pairs.w))
    mx = a * c - b * s
    my = a * s + b * c
    near = (np.abs(mx * math.cos(theta) + my * math.sin(theta) - r) <= band).nonzero()[0]
    mx, my, w0 = (v.take(near, mode="wrap") for v in (mx, my, w0))
    n_used = 0
    for it in range(iterations):
        nx, ny = math.cos(theta), math.sin(theta)
        if it == 0:  # the first band test is the one `near` applied: every pair passes
            w, x, y, n_keep = w0, mx, my, mx.size
        else:
            keep = (np.abs(mx * nx + my * ny - r) <= band).nonzero()[0]
            w, n_keep = w0.take(keep, mode="wrap"), keep.size
        sw = float(np.add.reduce(w))
        if sw <= 0 or n_keep < 3:
            break
        if it > 0:
            x, y = mx.take(keep, mode="wrap"), my.take(keep, mode="wrap")
        cx, cy = float(w @ x) / sw, float(w @ y) / sw
        dx, dy = x - cx, y - cy
        wdx = w * dx
        sxx, sxy, syy = float(wdx @ dx), float(wdx @ dy), float((w * dy) @ dy)
        # normal = the eigenvector of the smaller eigenvalue: perpendicular to the major axis
        phi = 0.5 * math.atan2(2.0 * sxy, sxx - syy) + 0.5 * math.pi
        n0, n1 = math.cos(phi), math.sin(phi)
        if n0 * nx + n1 * ny < 0:
            n0, n1 = -n0, -n1
        theta = math.atan2(n1, n0)
        r = n0 * cx + n1 * cy
        n_used = int(n_keep)
        band = max(band * 0.5, 0.75)
    return theta, r, n_used


@lru_cache(maxsize=8)
def _coarse_thetas(n: int) -> np.ndarray:
    """The coarse pass's angle bins ``arange(n) * (pi / n)``; cached, read-only."""
    th = np.arange(n) * (math.pi / n)
    th.setflags(write=False)
    return th


def _fine_bins(centres: list[float], step: float, half_w: int) -> tuple[np.ndarray, list[int]]:
    """The fine pass's angle bins: the indices ``i`` (theta = ``i * step``) within ``half_w`` bins
    of the bin of each centre, merged and sorted (int64), and the bounds ``[0, ..., size]`` of
    the windows they form (separate accumulators: cut where the indices jump). One centre (what
    ``analyse_image`` always has) is one range."""
    if len(centres) == 1:
        i0 = int(round(centres[0] / step))
        idx = np.arange(i0 - half_w, i0 + half_w + 1)
        return idx, [0, idx.size]
    idx = np.array(sorted({i + int(round(cen / step)) for cen in centres
                           for i in range(-half_w, half_w + 1)}))
    return idx, [0, *(np.flatnonzero(np.diff(idx) > 1) + 1).tolist(), idx.size]


def detect_symmetry(X: np.ndarray, Y: np.ndarray, psi: np.ndarray | None, params: SymmetryParams,
                    prior_theta: float | None = None, window_deg: float | None = None,
                    verify: Callable[[list[tuple[float, float]]], np.ndarray] | None = None
                    ) -> SymmetryResult | None:
    """Detect the dominant symmetry line of edge pixels at ``(X, Y)`` (relative to the image
    centre, undistorted) with gradient angles ``psi``; ``None`` without any mirror pair.

    ``verify`` (optional) maps candidate lines ``[(theta, r), ...]`` to costs (lower = more
    symmetric, e.g. :func:`cgavs.vision.refine.rank_lines`): then the coarse candidates are
    compared by their best cost over a 3x3 neighbourhood (+- half a coarse angle bin, +- two
    coarse r bins) instead of by their votes, and only the best line of those neighbourhoods gets
    a fine pass."""
    p = params
    coarse: tuple[tuple[float, float, float], ...] = ()
    n_points = int(np.asarray(X).size)
    Xs, Ys, Ps, sub = subsample(np.asarray(X), np.asarray(Y), np.asarray(psi) if psi is not None
                                else np.zeros(n_points, np.float32), p.max_points)
    n_used = int(Xs.size)
    if n_used < 2:
        return None
    rho = float(np.maximum.reduce(np.hypot(Xs, Ys))) + 1.0
    tol = MIRROR_TOL_DEG if psi is not None else None
    step = math.radians(p.theta_step_deg)
    half_w = int(round(math.radians(p.fine_window_deg) / step))
    band_point = None
    if prior_theta is not None and window_deg is not None:
        # (a window beyond 90 degrees is the whole half circle; an infinite one had no bin count)
        half_w = max(int(round(math.radians(min(window_deg, 90.0)) / step)), 1)
        centres = [prior_theta]
        if (2 * half_w + 1) * n_used > MAX_VOTE_CELLS:
            Xs, Ys, Ps, _ = subsample(Xs, Ys, Ps, max(MAX_VOTE_CELLS // (2 * half_w + 1), 2))
            n_used, sub = int(Xs.size), True
    else:
        cstep = math.radians(p.coarse_theta_step_deg)
        n_coarse = max(int(round(math.pi / cstep)), 1)
        cth = _coarse_thetas(n_coarse)
        # about one pixel per coarse row and outline crossing (spacing ~ coarse_row_width), but
        # never fewer than coarse_min_points: a sparse coarse pass misses small objects' axes
        n_c = min(p.coarse_max_points,
                  max(int(n_used / max(p.coarse_row_width, 1.0)), p.coarse_min_points))
        Xc, Yc, Pc, _ = subsample(Xs, Ys, Ps, n_c)
        # a mirror axis passes through the centroid of a symmetric edge set: with
        # coarse_band > 0 only pairs whose midpoint is within coarse_band * (rms radius) of the
        # line through the centroid are voted
        cband = None
        if p.coarse_band > 0:
            cx_, cy_ = float(_mean(Xc)), float(_mean(Yc))
            rms = float(np.sqrt(_mean((Xc - cx_) ** 2 + (Yc - cy_) ** 2)))
            cband = ((cx_, cy_), max(p.coarse_band * rms, 10.0))
        acc_c, _ = vote(Xc, Yc, Pc, cth, r_step=p.coarse_r_step, r_max=rho, row_width=p.coarse_row_width,
                        min_dist=p.min_pair_dist, max_dist=p.max_pair_dist,
                        gradient_power=p.gradient_power, min_edge_angle=p.min_edge_angle_deg,
                        band_point=None if cband is None else cband[0],
                        band=0.0 if cband is None else cband[1],
                        mirror_tol_deg=tol)
        # a weaker coarse peak is only considered if it comes close to the best one
        pk = peaks(acc_c, p.coarse_candidates, wrap=True, sigma=p.blur_sigma, min_ratio=p.coarse_keep_ratio)
        if not pk:
            return None
        nrc = acc_c.shape[1]
        cands = [(cth[k] + dk * (math.pi / n_coarse), (j + dj - (nrc - 1) // 2) * p.coarse_r_step)
                 for k, j, v, dk, dj in pk]
        if verify is not None and len(cands) > 1:
            grid = [(th + a * cstep / 2, r + b * 2 * p.coarse_r_step) for th, r in cands
                    for a in (-1, 0, 1) for b in (-1, 0, 1)]
            cost = np.asarray(verify(grid), dtype=np.float64)
            best9 = cost.reshape(len(cands), 9)
            arg9 = best9.argmin(axis=1)
            coarse = tuple(sorted(((*fold_line(*grid[9 * q + int(arg9[q])]), float(best9[q, arg9[q]]))
                                   for q in range(len(cands))), key=lambda c: c[2]))
            cands = [grid[int(cost.argmin())]]  # the best neighbour of the best candidate
        centres = [th for th, _ in cands]
        if len(cands) == 1 and p.fine_band > 0:
            th_c, r_c = cands[0]
            # the foot of the centroid on the line, in scalar float64 arithmetic (the numbers of
            # the 2-vector expression c - (c . n - r) n; numpy's 2-element dot has no FMA)
            nx, ny = math.cos(th_c), math.sin(th_c)
            ex, ey = float(_mean(Xs)), float(_mean(Ys))
            d_e = float(ex * nx + ey * ny - r_c)
            band_point = (ex - d_e * nx, ey - d_e * ny)
    idx, cuts = _fine_bins(centres, step, half_w)
    thetas = idx * step
    acc, pairs = vote(Xs, Ys, Ps, thetas, r_step=p.r_step, r_max=rho, row_width=p.row_width,
                      min_dist=p.min_pair_dist, max_dist=p.max_pair_dist,
                      gradient_power=p.gradient_power, min_edge_angle=p.min_edge_angle_deg,
                      return_pairs=p.refine in ("midpoints", "homology"),
                      band_point=band_point, band=p.fine_band,
                      mirror_tol_deg=tol)
    nr = acc.shape[1]
    found = []
    for lo, hi in pairwise(cuts):
        win = acc[lo:hi]
        pk = peaks(win, 1, wrap=False, sigma=p.blur_sigma)
        if not pk:
            continue
        k, j, value, dk, dj = pk[0]
        theta0 = float(thetas[lo + k] + dk * step)
        r0 = float((j + dj - (nr - 1) // 2) * p.r_step)
        score = min(_peak_mass(win, k, j, 2, wrap=False) / (0.5 * n_used), 1.0)
        theta, r, n_pairs = theta0, r0, 0
        if p.refine in ("midpoints", "homology") and pairs is not None:
            theta, r, n_pairs = fit_midpoints(pairs, thetas, theta0, r0, band=3.0 * p.r_step,
                                              angle_band=1.5 * step)
            if n_pairs == 0:
                theta, r = theta0, r0
        found.append((value, fold_line(theta, r), fold_line(theta0, r0), score, n_pairs))
    if not found:
        return None
    found.sort(key=lambda f: -f[0])
    _, (theta, r), (theta0, r0), score, n_pairs = found[0]
    cands = tuple((f[1][0], f[1][1], f[3]) for f in found)
    return SymmetryResult(theta=theta, r=r, score=score, n_points=n_points, n_used=n_used,
                          subsampled=sub, n_pairs=n_pairs, theta0=theta0, r0=r0,
                          candidates=cands, coarse=coarse)
