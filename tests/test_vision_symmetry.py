"""The symmetry detector on point sets with a known mirror line (closed-form truth)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from vision_render import outline_pixels

from cgavs.vision.symmetry import SymmetryParams, detect_symmetry, fold_line, r_bins, vote

P = SymmetryParams()


def angle_err(theta: float, truth: float) -> float:
    return math.degrees((theta - truth + math.pi / 2) % math.pi - math.pi / 2)


def line_dist(theta: float, r: float, tt: float, rt: float) -> tuple[float, float]:
    """(angle error in degrees, r error in px) between two lines, allowing (theta+pi, -r)."""
    d = (theta - tt) % (2 * math.pi)
    flip = math.pi / 2 < d < 3 * math.pi / 2
    return angle_err(theta, tt), (-r if flip else r) - rt


def mirrored_outline(theta: float, r: float, seed: int, kind: str = "bottle",
                     w: int = 640, h: int = 480) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Integer edge pixels of a symmetric outline whose axis is the line (theta, r), relative
    to the image centre, with outward-normal-like gradient angles. Rasterised, so like a real
    edge map the pixels are only approximately mirror images of each other."""
    rng = np.random.default_rng(seed)
    n = np.array([math.cos(theta), math.sin(theta)])
    t = np.array([-math.sin(theta), math.cos(theta)])
    u0, v0 = (w - 1) / 2, (h - 1) / 2
    foot = np.array([u0, v0]) + r * n + rng.uniform(-40, 40) * t
    pts = outline_pixels(kind, tuple(foot), theta, size=rng.uniform(0.8, 1.4))
    dense = np.concatenate([np.linspace(pts[i], pts[(i + 1) % len(pts)], 6, endpoint=False)
                            for i in range(len(pts))])
    tang = np.roll(dense, -1, 0) - np.roll(dense, 1, 0)
    area2 = np.sum(dense[:, 0] * np.roll(dense[:, 1], -1) - np.roll(dense[:, 0], -1) * dense[:, 1])
    normal = np.stack([tang[:, 1], -tang[:, 0]], 1) * np.sign(area2)  # outward
    pix, first = np.unique(np.round(dense).astype(int), axis=0, return_index=True)
    psi = np.arctan2(normal[first, 1], normal[first, 0])
    return pix[:, 0] - u0, pix[:, 1] - v0, psi.astype(np.float32)


ANGLES = np.concatenate([[0.0, 1e-3, math.pi - 1e-3, math.pi / 2, math.pi / 4],
                         np.random.default_rng(7).uniform(0, math.pi, 45)])


def test_many_angles_no_bias() -> None:
    errs, errs0, rerrs = [], [], []
    for i, th in enumerate(ANGLES):
        r = (-1) ** i * 25.0 * (i % 5)
        X, Y, psi = mirrored_outline(th, r, seed=i)
        res = detect_symmetry(X, Y, psi, P)
        assert res is not None and 0 <= res.theta < math.pi
        de, dr = line_dist(res.theta, res.r, th, r)
        errs.append(de)
        rerrs.append(dr)
        errs0.append(line_dist(res.theta0, res.r0, th, r)[0])
    errs, errs0, rerrs = map(np.array, (errs, errs0, rerrs))
    assert np.median(np.abs(errs)) < 0.1
    assert np.abs(errs).max() < 0.5
    assert np.median(np.abs(rerrs)) < 0.3
    # a constant one-bin offset (0.5 deg here, 1 deg in the C++ code) would show in the means
    assert abs(errs.mean()) < 0.03
    assert abs(errs0.mean()) < 0.1 * P.theta_step_deg


@pytest.mark.parametrize("th,r", [(0.0005, 40.0), (math.pi - 0.0005, 40.0), (0.0005, -40.0),
                                  (math.pi - 0.0005, -40.0)])
def test_wrap_and_r_sign(th: float, r: float) -> None:
    X, Y, psi = mirrored_outline(th, r, seed=3)
    res = detect_symmetry(X, Y, psi, P)
    de, dr = line_dist(res.theta, res.r, th, r)
    assert abs(de) < 0.2 and abs(dr) < 0.5
    # folded representation: theta in [0, pi), and the r sign follows the fold
    tf, rf = fold_line(th, r)
    assert 0 <= res.theta < math.pi
    if abs(res.theta - tf) < 0.1:
        assert np.sign(res.r) == np.sign(rf)


def test_pixel_order_does_not_matter() -> None:
    X, Y, psi = mirrored_outline(1.1, -17.0, seed=11)
    a = detect_symmetry(X, Y, psi, P)
    perm = np.random.default_rng(0).permutation(X.size)
    b = detect_symmetry(X[perm], Y[perm], psi[perm], P)
    assert (a.theta, a.r, a.score, a.n_pairs) == (b.theta, b.r, b.score, b.n_pairs)


def test_subsampling_is_reported_and_harmless() -> None:
    X, Y, psi = mirrored_outline(0.6, 12.0, seed=5)
    small = SymmetryParams(max_points=X.size // 2)
    res = detect_symmetry(X, Y, psi, small)
    assert res.subsampled and res.n_used == X.size // 2 and res.n_points == X.size
    de, dr = line_dist(res.theta, res.r, 0.6, 12.0)
    assert abs(de) < 0.3 and abs(dr) < 0.7
    full = detect_symmetry(X, Y, psi, P)
    assert not full.subsampled and full.n_used == X.size


def test_theta_window_restricts_search() -> None:
    X, Y, psi = mirrored_outline(0.9, 5.0, seed=2)
    near = detect_symmetry(X, Y, psi, P, prior_theta=0.9 + math.radians(4), window_deg=8)
    assert abs(angle_err(near.theta, 0.9)) < 0.2
    far = detect_symmetry(X, Y, psi, P, prior_theta=0.9 + math.radians(40), window_deg=8)
    assert far is None or abs(angle_err(far.theta, 0.9 + math.radians(40))) <= 8.5


def test_score_drops_for_asymmetric_points() -> None:
    X, Y, psi = mirrored_outline(0.3, 0.0, seed=4)
    good = detect_symmetry(X, Y, psi, P)
    rng = np.random.default_rng(1)
    Xr, Yr = rng.uniform(-200, 200, X.size), rng.uniform(-200, 200, X.size)
    bad = detect_symmetry(Xr, Yr, rng.uniform(-np.pi, np.pi, X.size).astype(np.float32), P)
    assert good.score > 0.6
    assert bad is None or bad.score < 0.5 * good.score


def _reference_vote(X, Y, psi, thetas, r_step, row_width, dmin, dmax, min_edge_angle, power):
    """The definition, pair by pair over all N^2 pairs (broadcast), for a small point set, with
    the same quantisation (rows floor((b + rho)/w), a to 1/4 px) as the fast vote."""
    rho = int(math.ceil(np.sqrt(X.astype(np.float64) ** 2 + Y ** 2).max())) + 1
    nr = r_bins(rho, r_step)
    acc = np.zeros((len(thetas), nr))
    X32, Y32 = X.astype(np.float32), Y.astype(np.float32)
    psi_q = np.floor(np.mod(psi.astype(np.float64), 2 * np.pi) * (16 / (2 * np.pi))).astype(int) & 15
    for k, th in enumerate(thetas):
        c, s = np.float32(math.cos(th)), np.float32(math.sin(th))
        a = c * X32 + s * Y32
        b = -s * X32 + c * Y32
        row = ((b + rho) * np.float32(1.0 / row_width)).astype(int)
        aq = np.rint((a + rho) * 4).astype(int)
        keep = np.abs(c * np.cos(psi).astype(np.float32) + s * np.sin(psi).astype(np.float32)) \
            >= math.sin(math.radians(min_edge_angle))
        d = aq[None, :] - aq[:, None]
        ok = (row[None, :] == row[:, None]) & (d >= math.ceil(dmin * 4)) & (d <= dmax * 4)
        ok &= keep[None, :] & keep[:, None]
        i, j = np.nonzero(ok)
        amid = (aq[i] + aq[j]) / 8 - rho
        rb = np.floor(amid / r_step + 0.5).astype(int) + (nr - 1) // 2
        ang = (psi_q[i] + psi_q[j] + 1) * (2 * np.pi / 16) - 2 * th
        np.add.at(acc[k], rb, (0.5 * (1 - np.cos(ang))) ** power)
    return acc


def test_fast_vote_equals_pairwise_definition() -> None:
    X, Y, psi = mirrored_outline(0.4, 9.0, seed=8)
    rng = np.random.default_rng(3)
    sel = rng.choice(X.size, 300, replace=False)
    X, Y, psi = X[sel], Y[sel], psi[sel]
    thetas = np.concatenate([np.arange(0.3, 0.5, 0.01), [2.9, 3.1, -0.2]])
    kw = dict(r_step=1.0, row_width=1.5, min_dist=3.0, max_dist=150.0)
    fast, _ = vote(X, Y, psi, thetas, r_max=1e4, gradient_power=1.0, min_edge_angle=20.0, **kw)
    ref = _reference_vote(X, Y, psi, thetas, kw["r_step"], kw["row_width"], kw["min_dist"],
                          kw["max_dist"], 20.0, 1.0)
    nr_ref = ref.shape[1]
    mid = (fast.shape[1] - nr_ref) // 2
    assert fast[:, :mid].sum() == 0
    np.testing.assert_allclose(fast[:, mid:mid + nr_ref], ref, atol=1e-9)
    assert ref.sum() > 100


@pytest.mark.parametrize("clutter", [0, 800, 5000])  # sparse rows (filtered row pairs) ... crowded
def test_band_limited_vote_matches_the_full_vote_inside_the_band(clutter: int) -> None:
    X, Y, psi = mirrored_outline(0.7, -20.0, seed=6)
    rng = np.random.default_rng(2)
    X = np.concatenate([X, rng.uniform(-100, 100, clutter)])
    Y = np.concatenate([Y, rng.uniform(-100, 100, clutter)])
    psi = np.concatenate([psi, rng.uniform(-np.pi, np.pi, clutter).astype(np.float32)])
    thetas = 0.7 + np.radians(np.arange(-4, 5) * 0.5)
    m = (-20.0 * math.cos(0.7) + 30 * -math.sin(0.7), -20.0 * math.sin(0.7) + 30 * math.cos(0.7))
    kw = dict(r_step=1.0, r_max=400.0, row_width=1.0, min_dist=5.0, max_dist=1000.0,
              gradient_power=1.0, min_edge_angle=20.0)
    full, _ = vote(X, Y, psi, thetas, **kw)
    band, _ = vote(X, Y, psi, thetas, band_point=m, band=10.0, **kw)
    nr = full.shape[1]
    centres = (np.arange(nr) - (nr - 1) // 2) * 1.0
    for k, th in enumerate(thetas):
        rk = m[0] * math.cos(th) + m[1] * math.sin(th)
        inside = np.abs(centres - rk) <= 8.5
        outside = np.abs(centres - rk) > 11.5
        np.testing.assert_allclose(band[k, inside], full[k, inside])
        assert band[k, outside].sum() == 0
    assert band.sum() > 0
    if clutter:
        assert band.sum() < 0.5 * full.sum()


# --- the mirror gate (gradient mirror classes in the sort key) ---------------------------------

from cgavs.vision.symmetry import _GATE, mirror_table, phi_cells, rotate_quantise  # noqa: E402


def _reference_mirror_vote(X, Y, psi, thetas, r_step, row_width, dmin, dmax, min_edge_angle, power, tol,
                           copies=True, band_point=None, band=0.0, a_quant=4):
    """The gated vote by its definition, over all N^2 pairs (broadcast): same row, opposite signs of
    cos(psi - theta), mirror levels within the gate (and, without copies, the same class),
    min <= |a_i - a_j| <= max, midpoint in the band; the quantisation helpers are the module's."""
    rho = int(math.ceil(np.sqrt(X.astype(np.float64) ** 2 + Y.astype(np.float64) ** 2).max())) + 1
    nr = r_bins(rho, r_step)
    acc = np.zeros((len(thetas), nr))
    minus, used, q, cls, _, delta = mirror_table(float(tol), float(min_edge_angle))
    ab = rotate_quantise(X, Y, np.asarray(thetas, np.float64), rho, a_quant, row_width, np.int64)
    cells = phi_cells(psi, thetas)
    K = len(thetas)
    for k, th in enumerate(thetas):
        aq, row, cell = ab[k], ab[K + k], cells[k]
        mi, us, qq, cc = minus[cell], used[cell], q[cell], cls[cell]
        d = np.abs(aq[None, :] - aq[:, None])
        ok = (row[None, :] == row[:, None]) & ~mi[:, None] & mi[None, :] & us[:, None] & us[None, :]
        ok &= (d >= max(math.ceil(dmin * a_quant - 1e-9), 1)) & (d <= dmax * a_quant)
        ok &= np.abs(qq[:, None] - qq[None, :]) <= _GATE
        if not copies:
            ok &= cc[:, None] == cc[None, :]
        asum = aq[:, None] + aq[None, :]
        if band_point is not None:
            rk = band_point[0] * math.cos(th) + band_point[1] * math.sin(th)
            ok &= np.abs(asum - np.rint(2.0 * (rk + rho) * a_quant)) <= math.ceil(2.0 * band * a_quant)
        i, j = np.nonzero(ok)
        rb = np.floor((asum[i, j] / (2 * a_quant) - rho) / r_step + 0.5).astype(int) + (nr - 1) // 2
        w = (0.5 * (1 + np.cos((qq[i] - qq[j]) * delta))) ** power
        np.add.at(acc[k], rb, w)
    return acc


@pytest.mark.parametrize("copies,band,scale", [(True, None, 1), (False, None, 1), (True, 12.0, 1),
                                               (True, 12.0, 8)])  # 8: int64 keys (large image)
@pytest.mark.parametrize("return_pairs", [False, True])  # False: the split keys (no copies), True: copies
def test_mirror_vote_equals_pairwise_definition(copies: bool, band: float | None, scale: int,
                                                return_pairs: bool) -> None:
    X, Y, psi = mirrored_outline(0.4, 9.0, seed=8)
    rng = np.random.default_rng(3)
    sel = rng.choice(X.size, 300, replace=False)
    X = scale * np.concatenate([X[sel], rng.uniform(-150, 150, 200)])  # plus clutter, random gradients
    Y = scale * np.concatenate([Y[sel], rng.uniform(-150, 150, 200)])
    psi = np.concatenate([psi[sel], rng.uniform(-np.pi, np.pi, 200).astype(np.float32)])
    thetas = np.concatenate([np.arange(0.3, 0.5, 0.01), [2.9, 3.1, -0.2]])
    kw = dict(r_step=1.0, row_width=1.5, min_dist=3.0, max_dist=150.0 * scale)
    bp = None if band is None else (-5.0 * scale, 20.0 * scale)
    fast, pairs = vote(X, Y, psi, thetas, r_max=1e4, gradient_power=1.0, min_edge_angle=20.0,
                       mirror_tol_deg=20.0, mirror_copies=copies, band_point=bp, band=band or 0.0,
                       return_pairs=return_pairs, **kw)
    ref = _reference_mirror_vote(X, Y, psi, thetas, kw["r_step"], kw["row_width"], kw["min_dist"],
                                 kw["max_dist"], 20.0, 1.0, 20.0, copies=copies, band_point=bp,
                                 band=band or 0.0)
    nr_ref = ref.shape[1]
    mid = (fast.shape[1] - nr_ref) // 2
    assert fast[:, :mid].sum() == 0
    np.testing.assert_allclose(fast[:, mid:mid + nr_ref], ref, atol=1e-9)
    assert ref.sum() > (100 if scale == 1 else 10)  # scale 8: 8x sparser rows
    if return_pairs:
        assert pairs.k.size == int(round(vote(X, Y, psi, thetas, r_max=1e4, mirror_tol_deg=20.0,
                                              min_edge_angle=20.0, mirror_copies=copies, band_point=bp,
                                              band=band or 0.0, **kw)[0].sum()))
    if band is None and not return_pairs:  # the gate drops most of the pairs of the ungated vote
        n_gated = vote(X, Y, psi, thetas, r_max=1e4, min_edge_angle=20.0, mirror_tol_deg=20.0,
                       mirror_copies=copies, **kw)[0].sum()
        n_plain = vote(X, Y, psi, thetas, r_max=1e4, min_edge_angle=20.0, **kw)[0].sum()
        assert n_gated < 0.5 * n_plain


@pytest.mark.parametrize("tol,min_edge_angle,power", [(20.0, 0.0, 2.0), (10.0, 45.0, 1.0), (40.0, 20.0, 0.0)])
def test_mirror_vote_key_layouts_equal_pairwise_definition(tol: float, min_edge_angle: float,
                                                           power: float) -> None:
    """Other gates (other level and slot counts in the keys) and pruning angles (0: every cell
    used), both key layouts, against the all-pairs definition."""
    X, Y, psi = mirrored_outline(1.1, -7.0, seed=12)
    rng = np.random.default_rng(6)
    X = np.concatenate([X, rng.uniform(-150, 150, 300)])
    Y = np.concatenate([Y, rng.uniform(-150, 150, 300)])
    psi = np.concatenate([psi, rng.uniform(-7, 7, 300).astype(np.float32)])  # any range of angles
    thetas = np.concatenate([np.arange(0.9, 1.3, 0.02), [0.0, 2.0, 3.1]])
    kw = dict(r_step=1.0, row_width=1.0, min_dist=5.0, max_dist=1000.0)
    ref = _reference_mirror_vote(X, Y, psi, thetas, kw["r_step"], kw["row_width"], kw["min_dist"],
                                 kw["max_dist"], min_edge_angle, power, tol)
    assert ref.sum() > 50
    for return_pairs in (False, True):
        fast, _ = vote(X, Y, psi, thetas, r_max=1e4, gradient_power=power, min_edge_angle=min_edge_angle,
                       mirror_tol_deg=tol, return_pairs=return_pairs, **kw)
        mid = (fast.shape[1] - ref.shape[1]) // 2
        assert fast.sum() == pytest.approx(ref.sum(), rel=1e-12)
        np.testing.assert_allclose(fast[:, mid:mid + ref.shape[1]], ref, atol=1e-9)


@pytest.mark.parametrize("band", [None, 8.0])
def test_split_keys_list_the_pairs_of_the_copies(band: float | None) -> None:
    """The two key layouts of the gated vote (:func:`vote` uses the one without copies when it
    returns no pairs) list the same pairs with the same numbers, in another order."""
    from cgavs.vision.symmetry import _vote_mirror

    X, Y, psi = mirrored_outline(2.0, 15.0, seed=13)
    rng = np.random.default_rng(7)
    X = np.concatenate([X, rng.uniform(-150, 150, 1500)]).astype(np.float32)
    Y = np.concatenate([Y, rng.uniform(-150, 150, 1500)]).astype(np.float32)
    psi = np.concatenate([psi, rng.uniform(-np.pi, np.pi, 1500).astype(np.float32)])
    thetas = np.concatenate([2.0 + np.radians(np.arange(-4, 5) * 0.5), np.arange(0, np.pi, np.pi / 30)])
    kw = dict(r_step=1.0, r_max=400.0, row_width=1.0, min_dist=5.0, max_dist=1000.0, gradient_power=1.0,
              min_edge_angle=20.0, a_quant=4, return_pairs=True, tol_deg=20.0,
              band_point=None if band is None else (4.0, -3.0), band=band or 0.0)
    a, pa = _vote_mirror(X, Y, psi, thetas, split=False, **kw)
    b, pb = _vote_mirror(X, Y, psi, thetas, split=True, **kw)

    def rows(p):
        return np.unique(np.stack([p.k.astype(float), p.a, p.b, p.w], 1), axis=0, return_counts=True)

    assert pa.k.size == pb.k.size > 1000
    for u, v in zip(rows(pa), rows(pb), strict=True):
        assert np.array_equal(u, v)
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
    assert np.array_equal(a.astype(np.float32), b.astype(np.float32))  # what peaks() sees


def test_mirror_gate_keeps_exact_mirror_pairs() -> None:
    """Random points with random gradients and their exact mirror images about a known line: the
    gated vote at that line's angle bin keeps (almost) every mirror pair at the right r."""
    rng = np.random.default_rng(4)
    th, r = 0.7, 13.0
    n = np.array([math.cos(th), math.sin(th)])
    P = rng.uniform(-120, 120, (400, 2))
    P = P[np.abs(P @ n - r) > 4]  # keep the pair distance above min_dist
    psi = rng.uniform(-np.pi, np.pi, len(P))
    Q = P - 2 * ((P @ n) - r)[:, None] * n  # mirror images
    psi_q = 2 * th + np.pi - psi  # mirrored gradients
    X = np.concatenate([P[:, 0], Q[:, 0]])
    Y = np.concatenate([P[:, 1], Q[:, 1]])
    ps = np.concatenate([psi, psi_q]).astype(np.float32)
    edge = np.abs(np.cos(psi - th)) >= math.sin(math.radians(20.0))  # pairs the pruning keeps
    acc, pairs = vote(X, Y, ps, np.array([th]), r_step=1.0, r_max=400.0, row_width=1.0, min_dist=5.0,
                      max_dist=1000.0, gradient_power=1.0, min_edge_angle=20.0, mirror_tol_deg=20.0,
                      return_pairs=True)
    nr = acc.shape[1]
    jr = int(round(r)) + (nr - 1) // 2
    assert acc[0, jr - 1:jr + 2].sum() >= 0.97 * edge.sum()
    assert pairs.k.size >= 0.97 * edge.sum() and np.all(pairs.w > 0.9)


def test_mirror_vote_does_not_depend_on_pixel_order() -> None:
    X, Y, psi = mirrored_outline(1.0, 5.0, seed=9)
    rng = np.random.default_rng(5)
    X = np.concatenate([X, rng.uniform(-150, 150, 1500)])
    Y = np.concatenate([Y, rng.uniform(-150, 150, 1500)])
    psi = np.concatenate([psi, rng.uniform(-np.pi, np.pi, 1500).astype(np.float32)])
    thetas = 1.0 + np.radians(np.arange(-4, 5) * 0.5)
    kw = dict(r_step=1.0, r_max=400.0, row_width=1.0, min_dist=5.0, max_dist=1000.0, gradient_power=1.0,
              min_edge_angle=20.0, mirror_tol_deg=20.0, return_pairs=True, band_point=(3.0, 4.0), band=8.0)
    a, pa = vote(X, Y, psi, thetas, **kw)
    perm = rng.permutation(X.size)
    b, pb = vote(X[perm], Y[perm], psi[perm], thetas, **kw)
    assert np.array_equal(a, b) and a.sum() > 0
    for u, v in zip((pa.k, pa.a, pa.b, pa.w), (pb.k, pb.a, pb.b, pb.w), strict=True):
        assert np.array_equal(u, v)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_detect_in_dense_clutter(seed: int) -> None:
    """An outline inside 2-3x as many clutter pixels (random segments, random-side normals): the
    detector (mirror gate on) still finds the axis."""
    rng = np.random.default_rng(seed)
    th, r = rng.uniform(0, math.pi), rng.uniform(-30, 30)
    X, Y, psi = mirrored_outline(th, r, seed=20 + seed)
    xs, ys, ps = [X], [Y], [psi]
    lo, hi = np.array([X.min(), Y.min()]), np.array([X.max(), Y.max()])
    for _ in range(int(2.5 * X.size / 20)):
        p0, ang = rng.uniform(lo, hi), rng.uniform(0, math.pi)
        t = np.arange(20.0)
        xs.append(np.round(p0[0] + t * math.cos(ang)))
        ys.append(np.round(p0[1] + t * math.sin(ang)))
        ps.append(np.full(20, ang + math.pi / 2 + (math.pi if rng.random() < 0.5 else 0), np.float32))
    res = detect_symmetry(np.concatenate(xs), np.concatenate(ys), np.concatenate(ps), P)
    de, dr = line_dist(res.theta, res.r, th, r)
    assert abs(de) < 0.3 and abs(dr) < 1.0


@pytest.mark.parametrize("r_max", [40.0, None])  # None: the data's radius + 1, as detect_symmetry
def test_mirror_vote_r_max_clips_or_keeps_every_vote(r_max: float | None) -> None:
    """Against the all-pairs definition: with a small ``r_max`` the accumulator is the central
    ``r`` bins of the full one (votes outside are dropped); with ``r_max`` = the largest pixel
    radius + 1 (what detect_symmetry passes; the vote then skips its range test) no vote is lost."""
    X, Y, psi = mirrored_outline(0.7, 12.0, seed=11)
    rng = np.random.default_rng(4)
    X = np.concatenate([X, rng.uniform(-150, 150, 300)])
    Y = np.concatenate([Y, rng.uniform(-150, 150, 300)])
    psi = np.concatenate([psi, rng.uniform(-np.pi, np.pi, 300).astype(np.float32)])
    thetas = np.concatenate([np.arange(0.6, 0.8, 0.02), [2.5, 3.0]])
    if r_max is None:
        r_max = float(np.hypot(X, Y).max()) + 1.0
    fast, _ = vote(X, Y, psi, thetas, r_step=1.0, r_max=r_max, row_width=1.0, min_dist=5.0,
                   max_dist=1000.0, gradient_power=1.0, min_edge_angle=20.0, mirror_tol_deg=20.0)
    ref = _reference_mirror_vote(X, Y, psi, thetas, 1.0, 1.0, 5.0, 1000.0, 20.0, 1.0, 20.0)
    mid_f, mid_r = (fast.shape[1] - 1) // 2, (ref.shape[1] - 1) // 2
    h = min(mid_f, mid_r)
    np.testing.assert_allclose(fast[:, mid_f - h:mid_f + h + 1], ref[:, mid_r - h:mid_r + h + 1], atol=1e-9)
    if r_max < 100:
        assert ref.sum() > fast.sum() > 0 and fast.shape[1] == r_bins(r_max, 1.0)
    else:
        np.testing.assert_allclose(fast.sum(), ref.sum(), rtol=1e-12)


def test_peaks_of_a_cropped_accumulator_equal_those_of_the_full_one() -> None:
    """peaks() works on the columns around the non-zero ones: the same peaks (shifted) as on the
    accumulator without the zero margins, which it processes in full."""
    from cgavs.vision.symmetry import peaks

    rng = np.random.default_rng(2)
    core = np.zeros((40, 61))
    for _ in range(30):
        core[rng.integers(0, 40), rng.integers(10, 51)] += rng.uniform(0.5, 3.0)
    wide = np.zeros((40, 61 + 2 * 300))
    wide[:, 300:361] = core
    for wrap in (True, False):
        a = peaks(core, 4, wrap=wrap, sigma=1.0)
        b = peaks(wide, 4, wrap=wrap, sigma=1.0)
        assert len(a) == 4
        assert [(k, j + 300, v, dk, dj) for k, j, v, dk, dj in a] == b


@pytest.mark.parametrize("wrap", [True, False])
def test_one_peak_is_the_best_suppressed_peak(wrap: bool) -> None:
    """peaks(acc, 1) skips the suppression (the first global maximum of the blurred
    accumulator): the same peak as the suppression's best, also with tied maxima (integer votes,
    sigma 0) and none for an all-zero accumulator."""
    from cgavs.vision.symmetry import peaks

    rng = np.random.default_rng(5)
    n_checked = 0
    for trial in range(300):
        K, nr = int(rng.integers(1, 12)), int(rng.integers(1, 40))
        acc = np.zeros((K, nr))
        for _ in range(int(rng.integers(0, 12))):
            acc[rng.integers(0, K), rng.integers(0, nr)] += float(rng.integers(1, 4))
        sigma = (0.0, 0.7, 1.0)[trial % 3]
        one = peaks(acc, 1, wrap=wrap, sigma=sigma)
        assert one == peaks(acc, 3, wrap=wrap, sigma=sigma)[:1]
        n_checked += bool(one)
        if sigma == 0.0 and acc.any():  # the first of the tied maxima, in row-major order
            k, j = divmod(int(np.flatnonzero(acc == acc.max())[0]), nr)
            assert one[0][:3] == (k, j, acc.max())
    assert n_checked > 150
    assert peaks(np.zeros((5, 9)), 1, wrap=wrap, sigma=1.0) == []


def test_fine_bins_of_one_centre_equal_the_merged_windows() -> None:
    """The fine pass's bins for one centre (a range) are those of the merged-windows definition;
    several centres give the merged, sorted bins and the bounds where they jump."""
    from cgavs.vision.symmetry import _fine_bins

    def merged(centres: list[float], step: float, half_w: int) -> tuple[list[int], list[list[int]]]:
        idx = sorted({i + int(round(c / step)) for c in centres for i in range(-half_w, half_w + 1)})
        wins: list[list[int]] = []
        for i in idx:
            if wins and i == wins[-1][-1] + 1:
                wins[-1].append(i)
            else:
                wins.append([i])
        return idx, wins

    rng = np.random.default_rng(6)
    step = math.radians(0.5)
    for _ in range(200):
        centres = list(rng.uniform(-0.2, math.pi + 0.2, int(rng.integers(1, 4))))
        half_w = int(rng.integers(0, 6))
        idx, cuts = _fine_bins(centres, step, half_w)
        ref_idx, ref_wins = merged(centres, step, half_w)
        assert idx.dtype == np.int64 and idx.tolist() == ref_idx
        assert [idx[lo:hi].tolist() for lo, hi in itertools.pairwise(cuts)] == ref_wins


def test_cached_angle_terms_rotate_as_rotate_quantise() -> None:
    """The vote's cached angle terms (cos, sin, cells, float32 coefficients) give the keys'
    integers of ``rotate_quantise`` exactly, for random pixels, angle bins, radii, quantisations
    and row widths (the coarse and fine passes' among them), and the cache returns them again."""
    from cgavs.vision.symmetry import _angle_terms, _cells, _rotate

    rng = np.random.default_rng(8)
    for trial in range(60):
        n, K = int(rng.integers(1, 400)), int(rng.integers(1, 70))
        X = rng.uniform(-300, 300, n).astype(np.float32)
        Y = rng.uniform(-250, 250, n).astype(np.float32)
        thetas = np.arange(K) * (math.pi / K) if trial % 2 else rng.uniform(-0.1, math.pi, K)
        rho = int(np.ceil(np.hypot(X, Y).max())) + 1
        a_quant, row_width = int(rng.choice([1, 4, 8])), float(rng.choice([1.0, 2.0, 0.75]))
        c, s, tq, Rcs = _angle_terms(thetas.tobytes(), a_quant, row_width)
        assert np.array_equal(c, np.cos(thetas)) and np.array_equal(s, np.sin(thetas))
        assert np.array_equal(tq, _cells(thetas)) and not Rcs.flags.writeable
        for dtype in (np.int32, np.int64):
            got = _rotate(X, Y, Rcs, rho, a_quant, row_width, dtype)
            assert got.dtype == dtype
            assert np.array_equal(got, rotate_quantise(X, Y, thetas, rho, a_quant, row_width, dtype))
        assert _angle_terms(thetas.tobytes(), a_quant, row_width)[3] is Rcs


@pytest.mark.parametrize("wrap", [True, False])
def test_peaks_min_ratio_leaves_out_the_weaker_peaks_only(wrap: bool) -> None:
    """peaks(..., min_ratio=q) are the peaks of peaks(...) whose value is at least q times the
    best one's, with the same numbers (ties at the threshold included)."""
    from cgavs.vision.symmetry import peaks

    rng = np.random.default_rng(9)
    dropped = 0
    for trial in range(200):
        acc = np.zeros((int(rng.integers(3, 40)), int(rng.integers(5, 80))))
        for _ in range(int(rng.integers(1, 30))):
            acc[rng.integers(0, acc.shape[0]), rng.integers(0, acc.shape[1])] += float(rng.integers(1, 5))
        q = (0.0, 0.3, 0.5, 1.0)[trial % 4]
        full = peaks(acc, 4, wrap=wrap, sigma=(0.0, 1.0)[trial % 2])
        got = peaks(acc, 4, wrap=wrap, sigma=(0.0, 1.0)[trial % 2], min_ratio=q)
        assert got == [pk for pk in full if pk[2] >= q * full[0][2]]
        dropped += len(full) - len(got)
    assert dropped > 50


def test_a_window_too_wide_for_the_vote_size_votes_on_a_subsample() -> None:
    """A 90-degree window at 0.05-degree bins (3601 bins, what the stereo re-detection can ask
    with a fine ``theta_step_deg``) on all pixels would be (bins x pixels) > MAX_VOTE_CELLS:
    it votes on a uniform subsample instead, says so, and still finds the line. Before: a
    vote of that many cells (with 0.01-degree bins and 20000 pixels: several GB)."""
    from cgavs.vision.symmetry import MAX_VOTE_CELLS

    X, Y, psi = mirrored_outline(0.9, 5.0, seed=2)
    fine = SymmetryParams(theta_step_deg=0.05)
    res = detect_symmetry(X, Y, psi, fine, prior_theta=0.9, window_deg=90)
    bins = 2 * round(90 / 0.05) + 1
    assert bins * X.size > MAX_VOTE_CELLS  # the case this test is about
    assert res.subsampled and res.n_used == MAX_VOTE_CELLS // bins and res.n_points == X.size
    assert abs(angle_err(res.theta, 0.9)) < 0.5
    narrow = detect_symmetry(X, Y, psi, fine, prior_theta=0.9, window_deg=8)
    assert not narrow.subsampled and narrow.n_used == X.size
