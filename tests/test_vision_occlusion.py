"""Occluders in front of the object (cgavs/vision/occlusion.py) against independent truth: drawn
shapes whose depth order is known by construction, and rendered scenes (cgavs.synth) whose
renderer gives the object's hidden pixels and the true projected axes."""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np
import pytest

from cgavs.io.estimate_config import load_estimate_config
from cgavs.synth.rig import random_rig
from cgavs.synth.scene import random_scene, render_scene, rig_cameras, scene_truth
from cgavs.vision.features import analyse_image
from cgavs.vision.lens import get_lut
from cgavs.vision.occlusion import STEP, boundary_pixels, find_occluder, occluded_field
from cgavs.vision.refine import edge_field
from cgavs.vision.segmentation import COLOR_PRESETS, segment

RED = COLOR_PRESETS["red"]
RED_BGR = (30, 30, 220)
BLUE_BGR = (200, 60, 20)
GREY = (90, 90, 90)


def _component(image: np.ndarray):
    lut = get_lut(np.array([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]]), np.zeros(5), image.shape[:2])
    return segment(image, RED[0], RED[1], 3, 5, 200, None, lut), lut


def _canvas() -> np.ndarray:
    img = np.empty((480, 640, 3), np.uint8)
    img[:] = GREY
    return img


def _bottle(img: np.ndarray) -> None:
    """A red bottle: a body, a narrower neck (concave shoulders), drawn last = in front."""
    cv2.rectangle(img, (280, 220), (360, 400), RED_BGR, -1)
    cv2.rectangle(img, (305, 120), (335, 222), RED_BGR, -1)


def test_a_disc_in_front_is_an_occluder_and_covers_the_hidden_part() -> None:
    img = _canvas()
    cv2.rectangle(img, (260, 150), (380, 400), RED_BGR, -1)
    cv2.circle(img, (380, 200), 45, BLUE_BGR, -1)  # drawn after: in front, cuts the corner
    hidden = np.zeros(img.shape[:2], bool)
    cv2.rectangle(hidden.view(np.uint8), (260, 150), (380, 400), 1, -1)
    disc = np.zeros(img.shape[:2], np.uint8)
    cv2.circle(disc, (380, 200), 45, 1, -1)
    hidden &= disc > 0
    comp, _ = _component(img)
    occ = find_occluder(img, comp, *RED)
    assert occ is not None
    ys, xs = np.nonzero(hidden)
    i, j = (ys - occ.y0) // STEP, (xs - occ.x0) // STEP
    ok = (i >= 0) & (j >= 0) & (i < occ.mask.shape[0]) & (j < occ.mask.shape[1])
    assert ok.mean() > 0.99
    assert (occ.mask[i[ok], j[ok]] > 0).mean() > 0.9
    # the edge pixels on the disc's arc are its outline, those of the rectangle's far sides not
    ex = np.array([380 - 45, 300, 260, 320], np.int32)  # on the arc (left of the disc centre)...
    ey = np.array([200, 400, 300, 150], np.int32)  # ... then the bottom, left and top sides
    got = boundary_pixels(occ, ex, ey)
    assert got.tolist() == [True, False, False, False]


def test_a_disc_behind_the_object_is_not_an_occluder() -> None:
    # the same shapes, the disc drawn first (behind): the rectangle is whole, no concavity
    img = _canvas()
    cv2.circle(img, (380, 200), 45, BLUE_BGR, -1)
    cv2.rectangle(img, (260, 150), (380, 400), RED_BGR, -1)
    comp, _ = _component(img)
    assert find_occluder(img, comp, *RED) is None
    # a bottle's own concave shoulders against a disc behind it: the disc fills the concavity,
    # but it is the disc that is cut (the bottle lies inside the disc's hull)
    img = _canvas()
    cv2.circle(img, (320, 215), 70, BLUE_BGR, -1)
    _bottle(img)
    comp, _ = _component(img)
    assert find_occluder(img, comp, *RED) is None


def test_a_grey_occluder_is_not_found() -> None:
    # only saturated regions of another hue count (the background's grey never does)
    img = _canvas()
    cv2.rectangle(img, (260, 150), (380, 400), RED_BGR, -1)
    cv2.circle(img, (380, 200), 45, (140, 140, 140), -1)
    comp, _ = _component(img)
    assert find_occluder(img, comp, *RED) is None


def test_occluded_field_is_free_on_the_occluder_and_plain_elsewhere() -> None:
    img = _canvas()
    cv2.rectangle(img, (260, 150), (380, 400), RED_BGR, -1)
    cv2.circle(img, (380, 200), 45, BLUE_BGR, -1)
    comp, lut = _component(img)
    occ = find_occluder(img, comp, *RED)
    assert occ is not None
    rng = np.random.default_rng(0)
    ux = rng.uniform(262, 330, 300)
    uy = rng.uniform(260, 398, 300)
    keep = np.ones(ux.size, bool)
    f = occluded_field(ux, uy, keep, occ, lut)
    plain = edge_field(ux, uy)
    # inside the disc (undistorted = raw here): distance 0; the box covers the disc as far as
    # it was looked for (the component's box + PAD)
    for x, y in ((380, 200), (400, 180), (360, 230)):
        assert f.dt[y - f.y0, x - f.x0] == 0.0
    assert f.x0 <= 380 - 44 and f.y0 <= 200 - 44
    assert f.x0 + f.dt.shape[1] > 400
    # far from the disc, the distances of the plain field (same points, a larger box)
    y, x = 300, 270
    assert f.dt[y - f.y0, x - f.x0] == pytest.approx(plain.dt[y - plain.y0, x - plain.x0], abs=1e-5)
    np.testing.assert_array_equal(f.x, plain.x)
    np.testing.assert_array_equal(f.y, plain.y)


def test_edge_field_without_free_cells_is_unchanged() -> None:
    rng = np.random.default_rng(1)
    x, y = rng.uniform(100, 200, 500), rng.uniform(50, 120, 500)
    a = edge_field(x, y)
    b = edge_field(x, y, free=None)
    np.testing.assert_array_equal(a.dt, b.dt)
    assert (a.x0, a.y0) == (b.x0, b.y0)
    with pytest.raises(ValueError):
        edge_field(x, y, scale=2, free=(x[:3], y[:3], [3]))


@pytest.fixture(scope="module")
def occluded_scenes():
    """Rendered scenes with an occluder each (rig 21, seed 5: three of its first 8 scenes have a
    view whose plain line is 75-88 degrees off)."""
    calib = random_rig(21)
    cams = rig_cameras(calib)
    rng = np.random.default_rng(5)
    out = []
    for _ in range(8):
        scene = random_scene(calib, cams, rng, 1.0, colour="red")
        left, right = render_scene(scene, cams, threads=False)
        out.append((scene, left, right, scene_truth(scene, cams)))
    return calib, out


def _angle_deg(a: float, b: float) -> float:
    return math.degrees(abs((a - b + math.pi / 2) % math.pi - math.pi / 2))


def test_occluders_found_in_rendered_scenes_cover_the_hidden_pixels(occluded_scenes) -> None:
    calib, scenes = occluded_scenes
    params = load_estimate_config(None, {"color": "red"})
    seg = params.segmentation
    found = 0
    for _scene, left, right, _truth in scenes:
        for view, cam in ((left, calib.left), (right, calib.right)):
            lut = get_lut(cam.K, cam.dist, view.image.shape[:2])
            comp = segment(view.image, seg.hsv_lower, seg.hsv_upper, seg.open_px, seg.close_px,
                           seg.min_area_px, None, lut)
            occ = find_occluder(view.image, comp, seg.hsv_lower, seg.hsv_upper)
            hidden = view.object_full & ~view.object_mask
            if occ is None:
                continue
            found += 1
            ys, xs = np.nonzero(hidden)
            i, j = (ys - occ.y0) // STEP, (xs - occ.x0) // STEP
            ok = (i >= 0) & (j >= 0) & (i < occ.mask.shape[0]) & (j < occ.mask.shape[1])
            # what the renderer hides of the object (inside the box searched) lies under the
            # found occluder
            assert ok.sum() > 0
            assert (occ.mask[i[ok], j[ok]] > 0).mean() >= 0.9
    assert found >= 8


def test_unoccluded_rendered_scenes_have_no_occluder() -> None:
    calib = random_rig(4)
    cams = rig_cameras(calib)
    rng = np.random.default_rng(9)
    params = load_estimate_config(None, {"color": "red"})
    seg = params.segmentation
    false = 0
    for _ in range(6):
        scene = random_scene(calib, cams, rng, 0.0, colour="red")
        views = render_scene(scene, cams, threads=False)
        for view, cam in zip(views, (calib.left, calib.right), strict=True):
            lut = get_lut(cam.K, cam.dist, view.image.shape[:2])
            comp = segment(view.image, seg.hsv_lower, seg.hsv_upper, seg.open_px, seg.close_px,
                           seg.min_area_px, None, lut)
            false += find_occluder(view.image, comp, seg.hsv_lower, seg.hsv_upper) is not None
    assert false <= 1


def test_occlusion_step_fixes_wrong_axes_and_leaves_the_rest(occluded_scenes) -> None:
    calib, scenes = occluded_scenes
    on = load_estimate_config(None, {"color": "red"})
    off = dataclasses.replace(on, occlusion=dataclasses.replace(on.occlusion, enabled=False))
    e_on, e_off = [], []
    for _scene, left, right, truth in scenes:
        for side, view, cam in (("left", left, calib.left), ("right", right, calib.right)):
            a = analyse_image(view.image, cam, off)
            b = analyse_image(view.image, cam, on)
            t = truth[f"{side}_line"][0]
            e_off.append(_angle_deg(a.theta, t) if a.ok else 90.0)
            e_on.append(_angle_deg(b.theta, t) if b.ok else 90.0)
            if b.theta != a.theta:  # a switch must be a turn away from the first line ...
                assert _angle_deg(a.theta, b.theta) >= on.occlusion.min_turn_deg
            else:  # ... else the result is the plain one
                assert (b.r, b.cost, b.score) == (a.r, a.cost, a.score)
    e_on, e_off = np.array(e_on), np.array(e_off)
    assert (e_off > 5).sum() >= 3  # the plain search has the cross axis in these views
    assert (e_on > 5).sum() <= (e_off > 5).sum() - 3
    assert np.all(e_on <= e_off + 1.0)
