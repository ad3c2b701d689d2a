"""Sub-pixel edge positions (cgavs.vision.subpixel) against closed-form outlines."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from vision_render import outline_pixels, render

from cgavs.vision.edges import EdgeParams, edge_pixels
from cgavs.vision.lens import get_lut
from cgavs.vision.segmentation import COLOR_PRESETS, segment
from cgavs.vision.subpixel import subpixel_edges, undistort_points_lut


def _outline_distance(outline: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Distance of each point from the closed polygon ``outline`` (closed-form segment distance)."""
    a = outline
    b = np.roll(outline, -1, axis=0)
    p = np.stack([x, y], 1)[:, None, :]
    ab = (b - a)[None]
    t = np.clip(((p - a[None]) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12), 0, 1)
    foot = a[None] + t[..., None] * ab
    return np.sqrt(((p - foot) ** 2).sum(-1)).min(axis=1)


@pytest.mark.parametrize("kind,theta", [("kite", 0.3), ("bottle", 1.1), ("ellipse", 2.0)])
def test_subpixel_edges_lie_on_the_true_outline(kind: str, theta: float) -> None:
    outline = outline_pixels(kind, (317.3, 242.6), theta)
    img = render(outline=outline, clutter=0, seed=3)
    comp = segment(img, *COLOR_PRESETS["red"], 3, 5, 200)
    e = edge_pixels(img, comp, EdgeParams())
    d_int = _outline_distance(outline, e.x.astype(float), e.y.astype(float))
    xs, ys = subpixel_edges(img, e.x, e.y, e.psi)
    d_sub = _outline_distance(outline, xs, ys)
    # integer mask pixels: about half a pixel off; sub-pixel: a fraction of that
    assert np.mean(d_int) > 0.3
    assert np.mean(d_sub) < 0.2 and np.mean(d_sub) < 0.4 * np.mean(d_int), (np.mean(d_int), np.mean(d_sub))
    assert np.percentile(d_sub, 95) < 0.4
    # grey input works the same way (a light object: red on grey-90 has no luminance contrast)
    g = cv2.cvtColor(render(outline=outline, clutter=0, seed=3, color=(210, 210, 250)), cv2.COLOR_BGR2GRAY)
    gx, gy = subpixel_edges(g, e.x, e.y, e.psi)
    assert np.mean(_outline_distance(outline, gx, gy)) < 0.2


def test_subpixel_edges_stay_within_reach_and_empty_input() -> None:
    outline = outline_pixels("kite", (320.0, 240.0), 0.7)
    img = render(outline=outline, clutter=0)
    comp = segment(img, *COLOR_PRESETS["red"], 3, 5, 200)
    e = edge_pixels(img, comp, EdgeParams())
    for reach in (2, 3):
        xs, ys = subpixel_edges(img, e.x, e.y, e.psi, reach=reach)
        assert np.all(np.hypot(xs - e.x, ys - e.y) <= reach - 0.5 + 1e-9)
    with pytest.raises(ValueError):
        subpixel_edges(img, e.x, e.y, e.psi, reach=1)
    ex, ey = subpixel_edges(img, np.empty(0, np.int32), np.empty(0, np.int32), np.empty(0, np.float32))
    assert ex.size == 0 and ey.size == 0


def test_subpixel_edges_keep_pixels_without_an_interior_maximum() -> None:
    """A flat image, a linear ramp and a step at the image border: the pixel stays (it used to
    move by a sample); a step half a pixel away is found, also with a stronger edge beyond the
    search's reach."""
    flat = np.full((40, 60), 100, np.uint8)
    xs, ys = subpixel_edges(flat, np.array([30]), np.array([20]), np.array([0.0], np.float32))
    assert (xs[0], ys[0]) == (30.0, 20.0)
    step = np.zeros((40, 100), np.uint8)
    step[:, 51:] = 200  # edge at x = 50.5
    xs, _ = subpixel_edges(step, np.array([50]), np.array([20]), np.array([0.0], np.float32), sigma=0.7)
    assert abs(xs[0] - 50.5) < 0.1
    two = step.copy()
    two[:, 46:51] = 120  # a second, stronger step at 45.5, beyond the search's reach
    two[:, :46] = 0
    xs, _ = subpixel_edges(two, np.array([50]), np.array([20]), np.array([0.0], np.float32), sigma=0.0)
    assert abs(xs[0] - 50.5) < 0.1  # not pulled towards the other edge
    ramp = np.tile(np.linspace(0, 250, 100).astype(np.uint8), (40, 1))  # no maximum anywhere
    xs, _ = subpixel_edges(ramp, np.array([50]), np.array([20]), np.array([0.0], np.float32), sigma=0.0)
    assert xs[0] == 50.0
    border = np.zeros((40, 100), np.uint8)
    border[:, 1:] = 200  # edge at x = 0.5: the samples would leave the image
    xs, _ = subpixel_edges(border, np.array([0]), np.array([20]), np.array([0.0], np.float32))
    assert xs[0] == 0.0


def test_subpixel_edges_many_pixels() -> None:
    """More edge pixels than cv2.remap takes in one map (2^15 rows) are done in chunks."""
    img = np.zeros((300, 400), np.uint8)
    img[:, 200:] = 200
    rng = np.random.default_rng(1)
    n = 40000
    x = np.full(n, 199)
    y = rng.integers(10, 290, n)
    xs, _ = subpixel_edges(img, x, y, np.zeros(n, np.float32))
    assert xs.size == n and np.all(np.abs(xs - 199.5) < 0.1)


def test_undistort_points_lut_matches_opencv_between_pixel_centres() -> None:
    K = np.array([[520.0, 0, 318.0], [0, 515.0, 243.0], [0, 0, 1]])
    dist = np.array([-0.25, 0.08, 0.001, -0.002, 0.0])
    lut = get_lut(K, dist, (480, 640))
    rng = np.random.default_rng(0)
    xi = rng.integers(0, 640, 500)
    yi = rng.integers(0, 480, 500)
    ux, uy = undistort_points_lut(lut, xi.astype(float), yi.astype(float))
    lx, ly = lut.lookup(xi, yi)
    assert np.allclose(ux, lx, atol=1e-4) and np.allclose(uy, ly, atol=1e-4)  # = the table at centres
    x = rng.uniform(20, 620, 2000)
    y = rng.uniform(20, 460, 2000)
    ux, uy = undistort_points_lut(lut, x, y)
    ref = cv2.undistortPoints(np.stack([x, y], 1).reshape(-1, 1, 2), K, dist, P=K).reshape(-1, 2)
    err = np.hypot(ux - ref[:, 0], uy - ref[:, 1])
    assert np.median(err) < 0.005 and err.max() < 0.05, (np.median(err), err.max())  # table curvature
    ident = get_lut(K, np.zeros(5), (480, 640))
    assert np.array_equal(undistort_points_lut(ident, x, y)[0], x)
    # beyond the border: linear extrapolation of the last cells, close to OpenCV 1-2 px outside
    xo = np.array([-1.5, -1.0, 640.5, 641.0, 300.0, 300.0])
    yo = np.array([200.0, -1.2, 100.0, 480.6, -2.0, 481.0])
    ux, uy = undistort_points_lut(lut, xo, yo)
    ref = cv2.undistortPoints(np.stack([xo, yo], 1).reshape(-1, 1, 2), K, dist, P=K).reshape(-1, 2)
    assert np.hypot(ux - ref[:, 0], uy - ref[:, 1]).max() < 0.1
    nan = undistort_points_lut(lut, np.array([np.nan, 10.0]), np.array([5.0, 5.0]))
    assert math.isnan(nan[0][0]) and math.isfinite(nan[0][1])


def _reference_subpixel(img: np.ndarray, x: np.ndarray, y: np.ndarray, psi: np.ndarray, sigma: float,
                        reach: int) -> tuple[np.ndarray, np.ndarray]:
    """The module docstring's recipe, one pixel at a time in float64: the whole image blurred,
    bilinear samples with a replicated border, the parabola through the largest inner sample."""
    f = img.astype(np.float32)
    b = cv2.GaussianBlur(f, (0, 0), sigma, borderType=cv2.BORDER_REPLICATE) if sigma > 0 else f
    b = b.astype(np.float64).reshape(img.shape[0], img.shape[1], -1)
    h, w = img.shape[:2]

    def sample(px: float, py: float) -> np.ndarray:
        i, j = math.floor(px), math.floor(py)
        fx, fy = px - i, py - j
        def at(ii: int, jj: int) -> np.ndarray:
            return b[min(max(jj, 0), h - 1), min(max(ii, 0), w - 1)]
        top = at(i, j) * (1 - fx) + at(i + 1, j) * fx
        return top * (1 - fy) + (at(i, j + 1) * (1 - fx) + at(i + 1, j + 1) * fx) * fy

    xs, ys = x.astype(np.float64), y.astype(np.float64)
    for m in range(x.size):
        c, s = math.cos(psi[m]), math.sin(psi[m])
        ends = [(x[m] + e * c, y[m] + e * s) for e in (-reach - 1, reach + 1)]
        if not all(0 <= ex <= w - 1 and 0 <= ey <= h - 1 for ex, ey in ends):
            continue
        g = [float(np.sum((sample(x[m] + (t + 0.5) * c, y[m] + (t + 0.5) * s)
                           - sample(x[m] + (t - 0.5) * c, y[m] + (t - 0.5) * s)) ** 2))
             for t in range(-reach, reach + 1)]
        k = 1 + int(np.argmax(g[1:-1]))
        fm, f0, fp = g[k - 1], g[k], g[k + 1]
        den = fm - 2 * f0 + fp
        if den < 0 and f0 >= fm and f0 >= fp:
            t = k - reach + min(max(0.5 * (fm - fp) / den, -0.5), 0.5)
            xs[m], ys[m] = x[m] + t * c, y[m] + t * s
    return xs, ys


@pytest.mark.parametrize("grey", [False, True])
def test_subpixel_edges_match_a_per_pixel_reference(grey: bool) -> None:
    """Against the recipe written out per pixel (float64, :func:`_reference_subpixel`), on an
    object over clutter with perturbed gradient angles, and on pixels near the image border
    (some of whose sample segments leave it)."""
    outline = outline_pixels("bottle", (300.0, 240.0), 0.4)
    colour = render(outline=outline, clutter=12, seed=5)
    img = cv2.cvtColor(colour, cv2.COLOR_BGR2GRAY) if grey else colour
    comp = segment(colour, *COLOR_PRESETS["red"], 3, 5, 200)
    e = edge_pixels(img, comp, EdgeParams())
    rng = np.random.default_rng(2)
    bx = np.concatenate([rng.integers(0, 6, 30), rng.integers(634, 640, 30), rng.integers(0, 640, 60)])
    by = np.concatenate([rng.integers(0, 480, 60), rng.integers(0, 6, 30), rng.integers(474, 480, 30)])
    x = np.concatenate([e.x, bx]).astype(np.int32)
    y = np.concatenate([e.y, by]).astype(np.int32)
    psi = np.concatenate([e.psi + rng.normal(0, 0.2, e.count), rng.uniform(-math.pi, math.pi, bx.size)])
    psi = psi.astype(np.float32)
    for sigma, reach in ((1.0, 3), (0.0, 2), (1.6, 4)):
        xs, ys = subpixel_edges(img, x, y, psi, sigma=sigma, reach=reach)
        rx, ry = _reference_subpixel(img, x, y, psi.astype(np.float64), sigma, reach)
        d = np.hypot(xs - rx, ys - ry)
        moved = np.hypot(rx - x, ry - y) > 0
        assert moved.mean() > 0.3 and (~moved).sum() > 10  # both kinds of pixels are there
        assert np.mean(d < 1e-3) > 0.99 and d.max() < 0.5, (sigma, reach, np.mean(d < 1e-3), d.max())


def test_undistort_points_lut_is_the_bilinear_table_value() -> None:
    """Against the bilinear interpolation written out per point (floor, last cell beyond the
    border), to the last bit, for points inside, on the last row/column, and beyond every
    border; infinite and NaN positions give NaN."""
    K = np.array([[520.0, 0, 318.0], [0, 515.0, 243.0], [0, 0, 1]])
    lut = get_lut(K, np.array([-0.25, 0.08, 0.001, -0.002, 0.0]), (48, 64))
    rng = np.random.default_rng(4)
    x = np.concatenate([rng.uniform(-3, 67, 400), [0.0, 63.0, 62.5, 63.7, -0.2]])
    y = np.concatenate([rng.uniform(-3, 51, 400), [0.0, 47.0, 46.5, -0.7, 47.2]])
    ux, uy = undistort_points_lut(lut, x, y)
    for t, got in ((lut.ux, ux), (lut.uy, uy)):
        ref = []
        for px, py in zip(x, y, strict=True):
            i, j = min(max(math.floor(px), 0), 62), min(max(math.floor(py), 0), 46)
            fx, fy = px - i, py - j
            top = float(t[j, i]) * (1 - fx) + float(t[j, i + 1]) * fx
            ref.append(top * (1 - fy) + (float(t[j + 1, i]) * (1 - fx) + float(t[j + 1, i + 1]) * fx) * fy)
        assert got.tolist() == ref  # the same float64 operations, so the same numbers
    bad = undistort_points_lut(lut, np.array([np.inf, 3.0, -np.inf, 4.0]), np.array([2.0, np.nan, 1.0, 5.0]))
    assert np.isnan(bad[0][:3]).all() and np.isnan(bad[1][:3]).all() and np.isfinite(bad[0][3])
