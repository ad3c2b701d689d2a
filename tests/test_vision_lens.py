"""The undistortion tables built in bands on first use equal one whole-image build, bit for bit."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from cgavs.vision import lens
from cgavs.vision.lens import get_lut

K = np.array([[420.0, 0.0, 161.3], [0.0, 418.0, 47.9], [0.0, 0.0, 1.0]])
DIST = np.array([-0.31, 0.12, 0.0015, -0.0021, -0.02])


def eager(K: np.ndarray, dist: np.ndarray, h: int, w: int) -> tuple[np.ndarray, ...]:
    """The tables of one ``undistortPoints`` call over every pixel centre (the old build)."""
    xs, ys = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    pts = np.stack([xs.ravel(), ys.ravel()], axis=1).reshape(-1, 1, 2)
    und = cv2.undistortPoints(pts, K, dist, P=K, criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS,
                                                           40, 1e-10))
    ux, uy = und[:, 0, 0].reshape(h, w), und[:, 0, 1].reshape(h, w)
    jac = np.abs(np.gradient(ux, axis=1) * np.gradient(uy, axis=0)
                 - np.gradient(ux, axis=0) * np.gradient(uy, axis=1))
    return ux.astype(np.float32), uy.astype(np.float32), jac.astype(np.float32)


@pytest.fixture(autouse=True)
def _fresh_cache(monkeypatch):
    monkeypatch.setattr(lens, "_CACHE", {})


@pytest.mark.parametrize("h", [2, 17, 97, 100])
def test_bands_in_any_order_equal_the_whole_image_build(h: int) -> None:
    w = 321
    want = eager(K, DIST, h, w)
    rng = np.random.default_rng(h)
    lut = get_lut(K, DIST, (h, w))
    for _ in range(6):  # random row ranges first (bands at the edges, in the middle, merged runs)
        y0 = int(rng.integers(0, h))
        lut.rows(y0, y0 + int(rng.integers(1, 40)))
    got = (lut.ux, lut.uy, lut.jac)  # the rest on full access
    for g, e in zip(got, want, strict=True):
        assert g.dtype == np.float32 and np.array_equal(g, e)


def test_only_the_rows_read_are_built() -> None:
    h, w = 480, 640
    lut = get_lut(K, DIST, (h, w))
    ys = np.array([40, 47, 50])
    xs = np.array([10, 300, 600])
    ux, uy = lut.lookup(xs, ys)
    assert lut._ready.nonzero()[0].tolist() == [2, 3]  # rows 32-63 of 480, bands of 16
    want = eager(K, DIST, h, w)
    assert np.array_equal(ux, want[0][ys, xs]) and np.array_equal(uy, want[1][ys, xs])


def test_mass_centre_and_subpixel_lookups_build_their_rows() -> None:
    from cgavs.vision.segmentation import Component, mass_centre
    from cgavs.vision.subpixel import undistort_points_lut

    h, w = 240, 320
    want = eager(K, DIST, h, w)
    lut = get_lut(K, DIST, (h, w))
    mask = np.zeros((30, 40), np.uint8)
    cv2.circle(mask, (20, 15), 12, 1, -1)
    comp = Component(bbox=(100, 150, 40, 30), area=int(mask.sum()), roi_mask=mask)
    cx, cy = mass_centre(comp, lut)
    ys, xs = np.nonzero(mask)
    ys, xs = ys + 150, xs + 100
    j = want[2][ys, xs].astype(np.float64)
    ref = ((want[0][ys, xs] * j).sum() / j.sum(), (want[1][ys, xs] * j).sum() / j.sum())
    assert (cx, cy) == pytest.approx(ref, abs=1e-4)  # float32 sums in mass_centre; unbuilt rows: garbage
    px, py = np.array([5.5, 200.25, 318.9]), np.array([0.3, 100.5, 238.7])
    gx, gy = undistort_points_lut(lut, px, py)
    i0, j0 = np.minimum(px, w - 2).astype(int), np.minimum(py, h - 2).astype(int)
    fx, fy = px - i0, py - j0
    for got, t in ((gx, want[0]), (gy, want[1])):
        t = t.astype(np.float64)
        top = t[j0, i0] * (1 - fx) + t[j0, i0 + 1] * fx
        ref = top * (1 - fy) + (t[j0 + 1, i0] * (1 - fx) + t[j0 + 1, i0 + 1] * fx) * fy
        assert np.allclose(got, ref, atol=1e-9, rtol=0)


def test_a_lens_without_distortion_has_no_tables() -> None:
    lut = get_lut(K, np.zeros(5), (480, 640))
    assert lut.identity and lut.ux.size == 0
    x, y = np.array([3, 4]), np.array([5, 6])
    ux, uy = lut.lookup(x, y)
    assert ux.tolist() == [3.0, 4.0] and uy.tolist() == [5.0, 6.0]
