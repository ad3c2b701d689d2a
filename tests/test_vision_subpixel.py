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
    xs, ys = subpixel_edges(img, e.x, e.y, e.psi, reach=1)
    assert np.all(np.hypot(xs - e.x, ys - e.y) <= 1.5 + 1e-9)
    ex, ey = subpixel_edges(img, np.empty(0, np.int32), np.empty(0, np.int32), np.empty(0, np.float32))
    assert ex.size == 0 and ey.size == 0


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
    assert math.isfinite(float(undistort_points_lut(lut, np.array([-3.0]), np.array([700.0]))[0][0]))
