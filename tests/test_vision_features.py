"""analyse_image on rendered scenes with a closed-form symmetry line (tests/vision_render.py)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from vision_render import line_of, outline_pixels, render

from cgavs.io.calibration import CameraIntrinsics
from cgavs.io.estimate_config import load_estimate_config
from cgavs.vision.features import ImageFeatures, Prior, analyse_image

K = np.array([[600.0, 0, 318.0], [0, 600.0, 243.0], [0, 0, 1]])
PINHOLE = CameraIntrinsics(K, np.zeros(5))
PARAMS = load_estimate_config(None, {})


def angle_err(theta: float, truth: float) -> float:
    """Signed line-angle difference modulo pi, in degrees."""
    return math.degrees((theta - truth + math.pi / 2) % math.pi - math.pi / 2)


def same_r(theta: float, r: float, truth_theta: float) -> float:
    """``r`` expressed for the truth's orientation (flip if the angles differ by ~pi)."""
    return r if abs(angle_err(theta, truth_theta)) < 45 and abs(theta - truth_theta) < math.pi / 2 else -r


@pytest.mark.parametrize("kind", ["bottle", "egg", "kite"])
def test_line_and_centre_many_angles(kind: str) -> None:
    errs, rerrs = [], []
    for i, th in enumerate(np.linspace(-0.02, 2 * math.pi, 25)):
        c = (320 + 35 * math.cos(3 * i), 240 + 25 * math.sin(2 * i))
        img = render(kind, c, th, seed=i)
        f = analyse_image(img, PINHOLE, PARAMS)
        assert f.status == "ok", (kind, th, f.status)
        tt, rt = line_of(c, th, 640, 480)
        errs.append(angle_err(f.theta, tt))
        rerrs.append(same_r(f.theta, f.r, tt) - rt)
        assert 0 <= f.theta < math.pi
        assert 0.3 < f.score <= 1.0
    errs, rerrs = np.array(errs), np.array(rerrs)
    assert np.median(np.abs(errs)) < 0.15, errs
    assert np.abs(errs).max() < 0.6, errs
    assert np.median(np.abs(rerrs)) < 0.4, rerrs
    assert abs(errs.mean()) < 0.05  # no constant bin bias


def test_mass_centre_of_ellipse() -> None:
    c = (301.3, 255.7)
    f = analyse_image(render("ellipse", c, 0.7, seed=3), PINHOLE, PARAMS)
    assert f.ok
    assert abs(f.cx - c[0]) < 0.2 and abs(f.cy - c[1]) < 0.2


def test_no_object() -> None:
    img = render("bottle", (320, 240), 0.3, color=(200, 60, 40), seed=1)  # blue object, red wanted
    f = analyse_image(img, PINHOLE, PARAMS)
    assert isinstance(f, ImageFeatures)
    assert f.status == "no_object" and math.isnan(f.theta)


def test_results_are_frozen() -> None:
    f = analyse_image(render("bottle", (320, 240), 0.3), PINHOLE, PARAMS)
    with pytest.raises(AttributeError):
        f.theta = 0.0  # type: ignore[misc]


def test_distorted_image_gives_undistorted_line() -> None:
    dist = np.array([-0.28, 0.09, 0.0012, -0.0008, 0.0])
    cam = CameraIntrinsics(K, dist)
    c, th = (420.0, 170.0), 0.45  # off-centre, where distortion bends the outline most
    outline = outline_pixels("bottle", c, th, size=1.1)
    img = render("bottle", camera=(K, dist), outline=outline, seed=5)
    tt, rt = line_of(c, th, 640, 480)
    f = analyse_image(img, cam, PARAMS)
    assert f.ok
    assert abs(angle_err(f.theta, tt)) < 0.3
    assert abs(same_r(f.theta, f.r, tt) - rt) < 0.5
    # the same image read as if it had no distortion is clearly off
    g = analyse_image(img, PINHOLE, PARAMS)
    assert abs(angle_err(g.theta, tt)) > 3 * abs(angle_err(f.theta, tt)) or abs(g.r - f.r) > 2


def test_prior_window_and_nearest_component() -> None:
    # two red bottles: the prior centre picks the right one, the angle window keeps the prior
    c1, c2 = (180.0, 240.0), (470.0, 240.0)
    img = render(outline=[outline_pixels("bottle", c1, 0.2, size=0.9),
                          outline_pixels("bottle", c2, 1.2, size=1.0)], seed=2)
    near1 = analyse_image(img, PINHOLE, PARAMS, Prior(cx=c1[0], cy=c1[1]))
    near2 = analyse_image(img, PINHOLE, PARAMS, Prior(cx=c2[0], cy=c2[1]))
    assert abs(near1.cx - c1[0]) < 30 and abs(near2.cx - c2[0]) < 30
    assert abs(angle_err(near1.theta, 0.2)) < 0.3
    assert abs(angle_err(near2.theta, 1.2)) < 0.3
    windowed = load_estimate_config(None, {"tracking.theta_window_deg": 5.0})
    f = analyse_image(img, PINHOLE, windowed, Prior(theta=0.2 + math.radians(3), cx=c1[0], cy=c1[1]))
    assert f.ok and abs(angle_err(f.theta, 0.2)) < 0.3


def test_nan_prior_is_ignored() -> None:
    img = render("bottle", (320, 240), 0.4, seed=4)
    windowed = load_estimate_config(None, {"tracking.theta_window_deg": 5.0})
    base = analyse_image(img, PINHOLE, windowed)
    f = analyse_image(img, PINHOLE, windowed, Prior(theta=float("nan"), cx=float("nan"), cy=float("nan")))
    assert f.ok and (f.theta, f.r, f.cx) == (base.theta, base.r, base.cx)


def test_subsampling_reported_by_analyse_image() -> None:
    img = render("bottle", (320, 240), 0.9, size=1.3, seed=6)
    full = analyse_image(img, PINHOLE, PARAMS)
    few = analyse_image(img, PINHOLE, load_estimate_config(None, {"symmetry.max_points": 300}))
    assert not full.subsampled and full.n_used == full.n_edges > 300
    assert few.subsampled and few.n_used == 300 and few.n_edges == full.n_edges
    assert few.ok and abs(angle_err(few.theta, 0.9)) < 0.5


@pytest.mark.parametrize("seed", range(4))
def test_sobel_at_points_equals_opencv(seed: int) -> None:
    """``edges.sobel5_at`` gives exactly ``cv2.Sobel(ksize=5)``'s float32 values at the points,
    also within 2 px of the image border (OpenCV's reflect-101 border)."""
    import cv2

    from cgavs.vision.edges import sobel5_at

    rng = np.random.default_rng(seed)
    src = rng.integers(0, 256, (37 + seed, 53), dtype=np.uint8)
    if seed % 2:
        src = np.where(src > 128, 255, 0).astype(np.uint8)  # binary, like the mask source
    ys, xs = np.mgrid[:src.shape[0], :src.shape[1]]
    pick = rng.random(src.shape) < 0.3
    pick[0, :] = pick[-1, :] = pick[:, 0] = pick[:, -1] = True
    xs, ys = xs[pick].astype(np.int32), ys[pick].astype(np.int32)
    gx, gy = sobel5_at(src, xs, ys)
    want_x = cv2.Sobel(src, cv2.CV_32F, 1, 0, ksize=5)[ys, xs]
    want_y = cv2.Sobel(src, cv2.CV_32F, 0, 1, ksize=5)[ys, xs]
    assert gx.dtype == np.float32 and np.array_equal(gx, want_x) and np.array_equal(gy, want_y)
    # the largest gradients an 8-bit image has: 255 * 48 on a step, either sign, both axes
    step = np.zeros((20, 24), np.uint8)
    step[:, 12:] = 255
    step[10:, :] = 255 - step[10:, :]
    for img in (step, step.T.copy()):
        ys, xs = np.mgrid[:img.shape[0], :img.shape[1]]
        gx, gy = sobel5_at(img, xs.ravel().astype(np.int32), ys.ravel().astype(np.int32))
        assert np.array_equal(gx, cv2.Sobel(img, cv2.CV_32F, 1, 0, ksize=5).ravel())
        assert np.array_equal(gy, cv2.Sobel(img, cv2.CV_32F, 0, 1, ksize=5).ravel())
        assert max(np.abs(gx).max(), np.abs(gy).max()) == 255 * 48


def _fields(f: ImageFeatures) -> tuple:
    return (f.status, f.theta, f.r, f.score, f.cx, f.cy, f.area, f.n_edges, f.n_used, f.n_pairs, f.theta0,
            f.r0, f.cost, f.alternatives)


def test_reuse_analyses_gives_the_same_results_and_skips_the_edge_work(monkeypatch) -> None:
    """Inside ``reuse_analyses`` a second analysis of the same image (another prior centre, a theta
    window, as the stereo re-detection asks) returns exactly what it returns outside it, and the
    edge pixels are found once per image and component; another image object is analysed anew."""
    import cgavs.vision.features as features

    c1, c2 = (180.0, 240.0), (470.0, 240.0)
    img = render(outline=[outline_pixels("bottle", c1, 0.2, size=0.9),
                          outline_pixels("bottle", c2, 1.2, size=1.0)], seed=2)
    windowed = load_estimate_config(None, {"tracking.theta_window_deg": 5.0})
    calls = [(PARAMS, Prior(cx=c1[0], cy=c1[1])), (PARAMS, Prior(cx=c1[0] + 3, cy=c1[1] - 2)),
             (windowed, Prior(theta=0.2 + math.radians(3), cx=c1[0], cy=c1[1])),
             (windowed, Prior(theta=0.2 - math.radians(4), cx=c1[0], cy=c1[1])),
             (PARAMS, Prior(cx=c2[0], cy=c2[1])), (PARAMS, None)]
    plain = [_fields(analyse_image(img, PINHOLE, p, prior)) for p, prior in calls]
    counted = []
    real = features.edge_pixels
    monkeypatch.setattr(features, "edge_pixels", lambda *a, **k: counted.append(1) or real(*a, **k))
    with features.reuse_analyses():
        reused = [_fields(analyse_image(img, PINHOLE, p, prior)) for p, prior in calls]
        assert len(counted) == 2  # one per component (left and right bottle)
        other = img.copy()
        assert _fields(analyse_image(other, PINHOLE, PARAMS, calls[0][1])) == plain[0]
        assert len(counted) == 3
    assert reused == plain
    assert features._REUSE is None  # forgotten outside the block
    analyse_image(img, PINHOLE, PARAMS)
    assert len(counted) == 4


def test_an_angle_window_is_kept_by_the_refinement() -> None:
    """Tracking/re-detection windows confine the result: a prior 12 degrees off with a 2 degree
    window must not be pulled back to the image's best line by the refinement's grid search
    (it was: the +-9 degree grid found the true axis, 11.9 degrees from the prior)."""
    c, th = (300.0, 240.0), 0.5
    img = render("kite", c, th, seed=2, clutter=0)
    tt, _ = line_of(c, th, 640, 480)
    windowed = load_estimate_config(None, {"tracking.theta_window_deg": 2.0})
    strict = dataclasses.replace(windowed.tracking, reacquire_cost=None)  # no re-acquisition
    windowed = dataclasses.replace(windowed, tracking=strict)
    prior = tt + math.radians(12.0)
    f = analyse_image(img, PINHOLE, windowed, Prior(theta=prior))
    half_bin = PARAMS.symmetry.theta_step_deg / 2
    assert abs(angle_err(f.theta, prior)) <= 2.0 + half_bin + 1e-9, angle_err(f.theta, prior)
    free = analyse_image(img, PINHOLE, PARAMS)  # without the window: the true axis
    assert abs(angle_err(free.theta, tt)) < 0.3


@pytest.mark.parametrize("override", [{"edges.subpixel": False}, {"symmetry.polish_cap": 0.0},
                                      {"symmetry.search_span_deg": 0.0}])
def test_each_refinement_stage_can_be_switched_off(override: dict) -> None:
    """With a stage off the line is still right, and it differs from the default (the stage ran)."""
    c, th = (330.0, 250.0), 1.1
    img = render("bottle", c, th, seed=5)
    tt, _ = line_of(c, th, 640, 480)
    on = analyse_image(img, PINHOLE, PARAMS)
    off = analyse_image(img, PINHOLE, load_estimate_config(None, override))
    assert on.ok and off.ok and abs(angle_err(off.theta, tt)) < 0.5
    if "symmetry.search_span_deg" not in override:  # the grid only acts on wrong local minima
        assert (on.theta, on.r) != (off.theta, off.r)
