"""The harmonic homology (cgavs/vision/refine.py) and the perspective refinement it drives."""

from __future__ import annotations

import math

import numpy as np
import pytest
from vision_render import profile, render

from cgavs.io.calibration import CameraIntrinsics
from cgavs.io.estimate_config import load_estimate_config
from cgavs.vision.features import analyse_image
from cgavs.vision.refine import edge_field, homology, line_cost, reflection

K = np.array([[520.0, 0, 322.0], [0, 520.0, 236.0], [0, 0, 1]])
SIZE = (640, 480)


def hline(theta: float, r: float) -> np.ndarray:
    u0, v0 = (SIZE[0] - 1) / 2, (SIZE[1] - 1) / 2
    return np.array([math.cos(theta), math.sin(theta), -(u0 * math.cos(theta) + v0 * math.sin(theta)) - r])


@pytest.mark.parametrize("theta,r", [(0.3, 20.0), (2.0, -75.0), (1e-4, 5.0)])
def test_homology_is_an_involution_fixing_the_line(theta: float, r: float) -> None:
    W = homology(theta, r, K, SIZE)
    np.testing.assert_allclose(W @ W, np.eye(3), atol=1e-12)
    line = hline(theta, r)
    # points of the line are fixed: x = foot + s t
    u0, v0 = (SIZE[0] - 1) / 2, (SIZE[1] - 1) / 2
    n, t = np.array([math.cos(theta), math.sin(theta)]), np.array([-math.sin(theta), math.cos(theta)])
    for s in (-200.0, 0.0, 150.0):
        p = np.append(np.array([u0, v0]) + r * n + s * t, 1.0)
        q = W @ p
        np.testing.assert_allclose(q[:2] / q[2], p[:2], atol=1e-9)
    # the vertex v = K K^T l is mapped to itself too (eigenvalue -1), and W maps lines through v
    # to themselves: x, W x and v are collinear
    v = K @ K.T @ line
    np.testing.assert_allclose(W @ v, -v, atol=1e-9 * np.abs(v).max())
    x = np.array([100.0, 50.0, 1.0])
    assert abs(np.linalg.det(np.stack([x, W @ x, v]))) < 1e-6 * np.linalg.norm(v) * 1e4
    # camera whose principal point lies on the line: v is at infinity along the normal and W is
    # the plain mirror
    Kc = K.copy()
    Kc[0, 2], Kc[1, 2] = u0 + r * n[0], v0 + r * n[1]
    np.testing.assert_allclose(homology(theta, r, Kc, SIZE), reflection(theta, r, SIZE), atol=1e-9)


def perspective_kite(seed: int) -> tuple[np.ndarray, tuple[float, float]]:
    """A planar kite in 3D whose mirror plane contains the camera centre, seen strongly tilted:
    its image is exactly invariant under the harmonic homology of the projected axis, and not
    under the reflection. Returns (outline pixels, truth line)."""
    rng = np.random.default_rng(seed)
    C = np.array([rng.uniform(-0.15, 0.15), rng.uniform(-0.1, 0.1), 0.55])
    e1 = np.cross(C, rng.normal(size=3))
    e1 /= np.linalg.norm(e1)
    d0 = np.array([rng.uniform(-0.5, 0.5), -1.0, rng.uniform(-1.2, 1.2)])
    e2 = d0 - (d0 @ e1) * e1
    e2 /= np.linalg.norm(e2)
    pts = profile("kite", n=600) * 0.0011
    X = C + pts[:, :1] * e1 + pts[:, 1:] * e2
    pix = (K @ X.T).T
    pix = pix[:, :2] / pix[:, 2:]
    a, b = K @ C, K @ (C + 0.1 * e2)
    a, b = a[:2] / a[2], b[:2] / b[2]
    t = (b - a) / np.linalg.norm(b - a)
    n = np.array([-t[1], t[0]])
    theta = math.atan2(n[1], n[0]) % math.pi
    n = np.array([math.cos(theta), math.sin(theta)])
    r = float((a - np.array([(SIZE[0] - 1) / 2, (SIZE[1] - 1) / 2])) @ n)
    return pix, (theta, r)


def angle_err(theta: float, truth: float) -> float:
    return abs(math.degrees((theta - truth + math.pi / 2) % math.pi - math.pi / 2))


def test_homology_cost_prefers_the_true_axis() -> None:
    pix, (tt, rt) = perspective_kite(0)
    dense = np.concatenate([np.linspace(pix[i], pix[(i + 1) % len(pix)], 4, endpoint=False)
                            for i in range(len(pix))])
    field = edge_field(dense[:, 0], dense[:, 1])
    at_truth = line_cost(field, tt, rt, K, SIZE, 5.0)
    assert at_truth < 0.3  # exact invariance up to the rasterisation
    assert line_cost(field, tt, rt, None, SIZE, 5.0) > 2 * at_truth  # the mirror does worse
    assert line_cost(field, tt + math.radians(1), rt, K, SIZE, 5.0) > at_truth + 0.3


def test_homology_refinement_beats_the_plain_detector() -> None:
    cam = CameraIntrinsics(K, np.zeros(5))
    plain = load_estimate_config(None, {"symmetry.refine": "midpoints", "symmetry.rerank": "reflection"})
    persp = load_estimate_config(None, {})
    e_plain, e_persp = [], []
    for seed in range(8):
        pix, (tt, rt) = perspective_kite(seed)
        img = render(outline=pix, seed=seed)
        a = analyse_image(img, cam, plain)
        b = analyse_image(img, cam, persp)
        assert a.ok and b.ok
        e_plain.append(angle_err(a.theta, tt))
        e_persp.append(angle_err(b.theta, tt))
    assert np.median(e_persp) < 0.25
    assert np.median(e_persp) < 0.5 * np.median(e_plain), (e_plain, e_persp)


def _occluded_kite() -> tuple:
    """Edge field of a kite whose one side's upper part is hidden (an occluder), its true line
    ``(theta, r)``, and a start 6 degrees / 4 px off it."""
    from vision_render import line_of, outline_pixels

    c, theta = (300.0, 250.0), 0.4
    pts = outline_pixels("kite", c, theta, size=1.0)
    dense = np.concatenate([np.linspace(pts[i], pts[(i + 1) % len(pts)], 4, endpoint=False)
                            for i in range(len(pts))])
    n = np.array([math.cos(theta), math.sin(theta)])
    t = np.array([-math.sin(theta), math.cos(theta)])
    a, b = (dense - c) @ n, (dense - c) @ t
    keep = ~((a > 5) & (b > -40))
    th0, r0 = line_of(c, theta, *SIZE)
    return edge_field(dense[keep, 0], dense[keep, 1]), (th0, r0), (th0 + math.radians(6.0), r0 + 4.0)


def test_search_line_leaves_a_wrong_local_minimum_of_an_occluded_outline() -> None:
    """Half of one side of a kite hidden (an occluder): from a start 6 degrees off, the grid of
    search_line finds the true axis, where the local refinement alone stays in a wrong minimum."""
    from cgavs.vision.refine import refine_line, search_line

    field, (th0, r0), start = _occluded_kite()
    plain = refine_line(field, *start, None, SIZE, 2.0)
    found = search_line(field, *start, None, SIZE, 2.0)
    err = abs(math.degrees((found[0] - th0 + math.pi / 2) % math.pi - math.pi / 2))
    assert abs(math.degrees(plain[0] - th0)) > 2.0  # the local search alone stays in the wrong minimum
    assert err < 0.5 and abs(found[1] - r0) < 1.5, (err, found, (th0, r0))
    # span 0: exactly the plain refinement
    assert search_line(field, *start, None, SIZE, 2.0, span_deg=0.0) == plain


def test_polish_line_finds_the_minimum_near_a_good_start() -> None:
    """A symmetric outline, start 0.35 deg / 0.6 px off: polish_line lands within 0.05 deg / 0.1
    px of the true line (its grid re-centres when the minimum is on its border)."""
    from vision_render import line_of, outline_pixels

    from cgavs.vision.refine import polish_line

    c, theta = (330.0, 230.0), 1.2
    pts = outline_pixels("bottle", c, theta, size=1.0)
    field = edge_field(pts[:, 0], pts[:, 1])
    th0, r0 = line_of(c, theta, *SIZE)
    th, r, cost = polish_line(field, th0 + math.radians(0.35), r0 - 0.6, None, SIZE, 0.75)
    assert abs(math.degrees(th - th0)) < 0.05 and abs(r - r0) < 0.1, (math.degrees(th - th0), r - r0)
    assert math.isfinite(cost)


def test_search_line_skips_the_grid_for_a_well_matched_start() -> None:
    """min_cost: a start whose refined cost is at most min_cost skips the grid (even when the
    grid would find a better line), a worse one still searches."""
    from cgavs.vision.refine import refine_line, search_line

    field, (th0, _r0), start = _occluded_kite()
    plain = refine_line(field, *start, None, SIZE, 2.0)
    assert search_line(field, *start, None, SIZE, 2.0, min_cost=plain[2] + 0.01) == plain
    found = search_line(field, *start, None, SIZE, 2.0, min_cost=plain[2] - 0.01)
    assert abs(math.degrees(found[0] - th0)) < 0.5


def test_costs_equal_the_per_line_definition_bit_for_bit() -> None:
    """costs() (batched products, in-place scaling, sum / n) against the straightforward
    per-line computation: W x per line, x (1/z) - x0, one cv2.remap per line, np.mean of the
    capped distances; the numbers are the same to the last bit (the refinement's ties and
    comparisons depend on them)."""
    import cv2

    from cgavs.vision.refine import _maps, costs

    rng = np.random.default_rng(6)
    x = rng.uniform(150, 450, 600)
    y = rng.uniform(100, 380, 600)
    field = edge_field(x, y)
    lines = np.stack([rng.uniform(0, math.pi, 23), rng.uniform(-60, 60, 23)], axis=1)
    for Kc in (K, None):
        Ws = _maps(lines, Kc, SIZE)
        got = costs(field, Ws, 2.0)
        for i, (th, r) in enumerate(lines):
            W = homology(th, r, Kc, SIZE) if Kc is not None else reflection(th, r, SIZE)
            np.testing.assert_allclose(Ws[i], W, rtol=1e-12, atol=1e-12)
            m = Ws[i] @ field.homogeneous
            iz = 1.0 / m[2]
            mx = (m[0] * iz - field.x0).astype(np.float32)[None]
            my = (m[1] * iz - field.y0).astype(np.float32)[None]
            d = cv2.remap(field.dt, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                          borderValue=2.0)
            want = np.minimum(d, 2.0).mean()
            assert got[i].dtype == np.float32 and got[i] == want, (i, got[i], want)


def _pattern_search_one_call_per_round(field, theta, r, Kc, cap, st=math.radians(0.3), sr=0.75, rounds=6):
    """refine_line's definition, one cost call per 3x3 round (no look-ahead)."""
    from cgavs.vision.refine import rank_lines

    last = None
    for _ in range(rounds):
        g = rank_lines(field, [(theta + a * st, r + b * sr) for a in (-1, 0, 1) for b in (-1, 0, 1)],
                       Kc, SIZE, cap).reshape(3, 3)
        a, b = np.unravel_index(int(np.argmin(g)), g.shape)
        if g[1, 1] <= g[a, b]:
            a, b = 1, 1
        if (a, b) == (1, 1):
            last = (g, st, sr, theta, r)
            st, sr = st * 0.5, sr * 0.5
        else:
            theta, r = theta + (a - 1) * st, r + (b - 1) * sr
    if last is not None and last[3:] == (theta, r):
        g, s1, s2 = last[:3]

        def vertex(fm, f0, fp):
            den = fm - 2 * f0 + fp
            return 0.0 if den <= 0 else float(np.clip(0.5 * (fm - fp) / den, -1, 1))
        theta += vertex(g[0, 1], g[1, 1], g[2, 1]) * s1
        r += vertex(g[1, 0], g[1, 1], g[1, 2]) * s2
    return theta, r, float(rank_lines(field, [(theta, r)], Kc, SIZE, cap)[0])


def test_refine_line_look_ahead_changes_nothing() -> None:
    """refine_line costs the next round's half-step grid ahead (fewer calls): the same lines,
    costs and result, to the last bit, as one call per round, from starts that move and halve."""
    from cgavs.vision.refine import refine_line

    rng = np.random.default_rng(8)
    pix, (tt, rt) = perspective_kite(seed=3)
    t_ = np.linspace(0, 2 * math.pi, 300, endpoint=False)
    blob = (320 + 90 * np.cos(t_) + rng.normal(0, 0.3, t_.size), 240 + 60 * np.sin(t_) + 25 * np.cos(3 * t_))
    import cgavs.vision.refine as refine

    real = refine.line_costs
    sizes: list[int] = []

    def counted(field, theta, *a, **k):
        sizes.append(len(theta))
        return real(field, theta, *a, **k)

    for (x, y), (th_c, r_c) in (((pix[:, 0], pix[:, 1]), (tt, rt)), (blob, (0.0, 0.0))):
        field = edge_field(x, y)
        for Kc in (K, None):
            for _ in range(10):
                th0, r0 = th_c + rng.uniform(-0.05, 0.05), r_c + rng.uniform(-5, 5)
                refine.line_costs = counted
                try:
                    got = refine_line(field, th0, r0, Kc, SIZE, 2.0)
                finally:
                    refine.line_costs = real
                assert got == _pattern_search_one_call_per_round(field, th0, r0, Kc, 2.0)
    # the look-ahead (a 17-line call: the 3x3 grid and the next round's 8 half-step lines) ran
    assert sizes.count(17) > 0


def test_rank_lines_equals_the_matrix_definition() -> None:
    """rank_lines (line_costs: centred coordinates, no 3x3 matrices per line, the pixel products
    in float32) against costs(field, _maps(lines)) (float64 homology matrices, checked against
    homology() above): within 2e-5 px (float32 maps of ~300 px move by ~3e-5 px, which moves a
    sample across remap's 1/32-pixel grid now and then; seen: at most 5e-6 px), for batches of
    1 to 169 lines, homologies and reflections, two caps, fields of several sizes."""
    from cgavs.vision.refine import _maps, costs, rank_lines

    rng = np.random.default_rng(11)
    Kb = np.array([[661.3, 0, 318.2], [0, 659.8, 243.1], [0, 0, 1]])
    checked = 0
    for trial in range(40):
        n = int(rng.integers(30, 1200))
        t = rng.uniform(0, 2 * math.pi, n)
        cx, cy = rng.uniform(120, 520), rng.uniform(100, 380)
        x = cx + rng.uniform(20, 110) * np.cos(t) + rng.normal(0, 0.4, n)
        y = cy + rng.uniform(20, 110) * np.sin(t)
        field = edge_field(x, y)
        m = (1, 2, 9, 17, 25, 169)[trial % 6]
        th = rng.uniform(0, math.pi, m)
        r = (cx - 319.5) * np.cos(th) + (cy - 239.5) * np.sin(th) + rng.normal(0, 4, m)
        lines = np.stack([th, r], axis=1)
        for Kc in (Kb, K, None):
            for cap in (2.0, 0.75):
                want = costs(field, _maps(lines, Kc, SIZE), cap)
                got = rank_lines(field, lines, Kc, SIZE, cap)
                assert got.dtype == want.dtype == np.float32
                np.testing.assert_allclose(got, want, rtol=0, atol=2e-5)
                checked += m
    assert checked > 3000


def test_subfield_is_the_smaller_subsample_of_the_same_edge_set() -> None:
    """search_line's grid runs on _subfield(field, n): the n pixels of smallest position hash of
    the field's own subsample, which are those edge_field(..., max_points=n) picks from all the
    pixels (the hashes are nested), over the same distance transform."""
    from cgavs.vision.refine import _subfield

    rng = np.random.default_rng(12)
    t = rng.uniform(0, 2 * math.pi, 900)
    x, y = 300 + 80 * np.cos(t) + rng.normal(0, 0.3, t.size), 250 + 60 * np.sin(t)
    field = edge_field(x, y)
    sub = _subfield(field, 100)
    want = edge_field(x, y, max_points=100)
    assert sub.x.size == 100 and sub.dt is field.dt and (sub.x0, sub.y0) == (field.x0, field.y0)
    assert sorted(zip(sub.x, sub.y, strict=True)) == sorted(zip(want.x, want.y, strict=True))
    assert _subfield(field, 100) is sub and _subfield(field, 5000) is field


def test_search_line_grid_on_a_subset_recovers_the_occluded_kite() -> None:
    """The grid costed on 100 of the pixels (the default) and on all of them both leave the wrong
    local minimum of the occluded kite."""
    from cgavs.vision.refine import search_line

    field, (th0, _r0), start = _occluded_kite()
    for pts in (100, 0):
        found = search_line(field, *start, None, SIZE, 2.0, min_cost=0.0, grid_points=pts)
        assert abs(math.degrees(found[0] - th0)) < 0.5, pts


def _polish_definition(field, theta, r, Kc, cap, st=math.radians(0.1), sr=0.25, moves=3):
    """polish_line's definition (the previous code): the 5x5 grid as an array, np.argmin, the
    vertex on the float32 grid."""
    from cgavs.vision.refine import _vertex, rank_lines

    ii, jj = np.repeat(np.arange(-2, 3), 5), np.tile(np.arange(-2, 3), 5)
    for _ in range(moves + 1):
        g = rank_lines(field, np.stack([theta + ii * st, r + jj * sr], axis=1), Kc, SIZE, cap).reshape(5, 5)
        a, b = np.unravel_index(int(np.argmin(g)), g.shape)
        if g[2, 2] <= g[a, b]:
            a, b = 2, 2
        theta, r = theta + (a - 2) * st, r + (b - 2) * sr
        if 1 <= a <= 3 and 1 <= b <= 3:
            break
    else:
        return theta, r, float(g[a, b])
    best = float(g[a, b])
    return (theta + _vertex(g[a - 1, b], g[a, b], g[a + 1, b]) * st,
            r + _vertex(g[a, b - 1], g[a, b], g[a, b + 1]) * sr, best)


def test_polish_line_equals_its_definition() -> None:
    """polish_line (Python lists for the argmin, float32 vertex) gives the definition's lines and
    costs to the last bit, from starts near and up to a few steps off the minimum (re-centred
    grids included)."""
    from cgavs.vision.refine import polish_line

    rng = np.random.default_rng(13)
    pix, (tt, rt) = perspective_kite(seed=4)
    field = edge_field(pix[:, 0], pix[:, 1])
    for Kc in (K, None):
        for _ in range(15):
            th0, r0 = tt + rng.uniform(-0.012, 0.012), rt + rng.uniform(-1.5, 1.5)
            for cap in (0.75, 2.0):
                want = _polish_definition(field, th0, r0, Kc, cap)
                assert polish_line(field, th0, r0, Kc, SIZE, cap) == want


def test_a_lines_cost_does_not_depend_on_its_batch() -> None:
    """refine_line reuses the look-ahead costs of a 17-line call as a later round's 3x3 grid:
    every line's cost is the same, to the last bit, alone, in small and in large batches."""
    from cgavs.vision.refine import rank_lines

    rng = np.random.default_rng(14)
    pix, (tt, rt) = perspective_kite(seed=5)
    field = edge_field(pix[:, 0], pix[:, 1])
    lines = np.stack([tt + rng.uniform(-0.05, 0.05, 40), rt + rng.uniform(-6, 6, 40)], axis=1)
    for Kc in (K, None):
        whole = rank_lines(field, lines, Kc, SIZE, 2.0)
        alone = np.array([rank_lines(field, lines[i:i + 1], Kc, SIZE, 2.0)[0] for i in range(40)])
        parts = np.concatenate([rank_lines(field, lines[i:i + 3], Kc, SIZE, 2.0) for i in range(0, 40, 3)])
        np.testing.assert_array_equal(whole, alone)
        np.testing.assert_array_equal(whole, parts)
