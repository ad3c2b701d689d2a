"""Thick plates (cgavs/vision/plate.py): the fixed-vertex homology cost, the shared mirror plane
on exact face outlines of a stereo rig, and the flat face found in a rendered image."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from cgavs.vision.image_lines import line_from_pixel, pixel_line
from cgavs.vision.lens import get_lut
from cgavs.vision.plate import PlateParams, face_outline, fit_plates, mirror_normal, pencil_normal
from cgavs.vision.refine import edge_field, homology, line_costs
from cgavs.vision.segmentation import Component
from cgavs.vision.stereo import StereoRig, triangulate

SIZE = (640, 480)
K = np.array([[560.0, 0, 318.0], [0, 560.0, 242.0], [0, 0, 1]])
K_R = np.array([[555.0, 0, 322.0], [0, 556.0, 238.0], [0, 0, 1]])


def _rot(axis: np.ndarray, ang: float) -> np.ndarray:
    a = axis / np.linalg.norm(axis)
    X = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(ang) * X + (1 - math.cos(ang)) * X @ X


def _rig(baseline: float = 0.09) -> StereoRig:
    R = _rot(np.array([0.1, 1.0, 0.05]), math.radians(-2.0))
    C_r = np.array([baseline, 0.003, -0.002])  # right centre in the left frame
    return StereoRig(SIZE, K, K_R, R, -R @ C_r)


def _project(rig: StereoRig, X: np.ndarray, right: bool) -> np.ndarray:
    Xc = X @ rig.R.T + rig.T if right else X
    p = Xc @ (rig.K_right if right else rig.K_left).T
    return p[:, :2] / p[:, 2:]


def _dense(poly: np.ndarray, step: float = 0.25) -> np.ndarray:
    out = []
    for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        n = max(2, int(np.linalg.norm(b - a) / step))
        out.append(a + np.linspace(0, 1, n, endpoint=False)[:, None] * (b - a))
    return np.vstack(out)


def _line(p1: np.ndarray, p2: np.ndarray) -> tuple[float, float]:
    t, r = line_from_pixel(np.cross(np.r_[p1, 1.0], np.r_[p2, 1.0]), SIZE)
    return float(t), float(r)


def _plate_scene(seed: int, turn_deg: float = 0.0):
    """A symmetric pentagon face (a plate's front face) 0.55-0.75 m away whose mirror plane
    contains the rig's mid point (turned by ``turn_deg`` about the axis when asked), strongly
    pitched. Returns the rig, both outlines (dense, exact), the true axis direction and both
    true projected axes."""
    rng = np.random.default_rng(seed)
    rig = _rig()
    mid = rig.right_centre / 2
    c = np.array([rng.uniform(-0.12, 0.12), rng.uniform(-0.08, 0.08), rng.uniform(0.55, 0.75)])
    a = _rot(np.array([0, 0, 1.0]), math.radians(rng.uniform(-40, 40))) @ \
        _rot(np.array([1.0, 0, 0]), math.radians(rng.uniform(-35, 35))) @ np.array([0, -1.0, 0])
    towards = (mid - c) - a * (a @ (mid - c))
    towards /= np.linalg.norm(towards)
    u = np.cross(a, towards)  # the mirror plane's normal: contains a, c and mid
    u = _rot(a, math.radians(turn_deg)) @ u
    m = np.cross(u, a)  # the face normal, perpendicular to the mirror plane
    w, h = rng.uniform(0.03, 0.05), rng.uniform(0.05, 0.09)
    poly2 = np.array([(-w, -h), (w, -h), (w, 0.3 * h), (0.0, h), (-w, 0.3 * h)])
    P = c + poly2[:, :1] * u + poly2[:, 1:] * a + 0.0 * m
    outs, lines = [], []
    ends = np.array([c - h * a, c + h * a])
    for right in (False, True):
        outs.append(_dense(_project(rig, P, right)))
        e = _project(rig, ends, right)
        lines.append(_line(e[0], e[1]))
    return rig, outs, a, lines


def _fields(outs: list[np.ndarray]) -> list[tuple]:
    """Fine fields (4 cells per pixel, exact distances) of exact outlines: the test is of the
    geometry, not of the raster."""
    return [tuple(edge_field(o[:, 0], o[:, 1], scale=4) for o in outs)]


def _axis_error(rig: StereoRig, lines: np.ndarray, rlines: np.ndarray, truth: np.ndarray,
                centres: tuple[np.ndarray, np.ndarray]) -> float:
    ref = triangulate(rig, lines, rlines, centres[0], centres[1], max_plane_ratio=None, reproject=False)
    return math.degrees(math.acos(min(1.0, abs(float(ref.axis[0] @ truth)))))


def test_fixed_vertex_cost_equals_the_camera_homology_when_the_vertex_is_k_kt_l() -> None:
    rng = np.random.default_rng(1)
    for theta, r in ((0.4, 12.0), (2.1, -40.0)):
        # a point set symmetric under the line's homology, so the right vertex costs ~0
        W = homology(theta, r, K, SIZE)
        p = np.c_[rng.uniform([200, 150], [440, 330], size=(200, 2)), np.ones(200)]
        q = p @ W.T
        pts = np.vstack([p[:, :2], q[:, :2] / q[:, 2:]])
        field = edge_field(pts[:, 0], pts[:, 1])
        v = K @ K.T @ pixel_line(np.array(theta), np.array(r), SIZE).ravel()
        a = line_costs(field, np.array([theta]), np.array([r]), K, SIZE, 2.0)
        b = line_costs(field, np.array([theta]), np.array([r]), None, SIZE, 2.0, vertex=v)
        np.testing.assert_allclose(a, b, atol=1e-5)
        assert float(a[0]) < 0.5
        # and another vertex gives another, higher cost
        c = line_costs(field, np.array([theta]), np.array([r]), None, SIZE, 2.0,
                       vertex=v + 0.3 * np.linalg.norm(v) * np.array([0.0, 1.0, 0.0]))
        assert float(c[0]) > float(a[0]) + 0.3


def test_pencil_normal_is_the_mirror_normal_of_the_triangulated_line() -> None:
    """The plane of the pencil of the two interpretation planes through the rig's mid point has
    the normal of the plane through L_Mref (the CGA meet) and that point."""
    for seed in range(4):
        rig, _outs, _a, lines = _plate_scene(seed)
        ll, rl = np.array([lines[0]]) + [0.01, 2.0], np.array([lines[1]]) - [0.01, 1.0]
        ref = triangulate(rig, ll, rl, np.array([[320.0, 240.0]]), np.array([[300.0, 240.0]]),
                          max_plane_ratio=None, reproject=False)
        u0 = mirror_normal(ref.mass[0], ref.axis[0], rig.right_centre / 2)
        u1 = pencil_normal((tuple(ll[0]), tuple(rl[0])), rig, 1e-3)
        assert min(np.linalg.norm(u0 - u1), np.linalg.norm(u0 + u1)) < 1e-9
    # planes meeting at less than the minimum angle: no normal
    assert pencil_normal((tuple(ll[0]), tuple(rl[0])), rig, math.radians(60)) is None


def test_mirror_normal_is_the_plane_through_the_line_and_the_point() -> None:
    p, d, m = np.array([0.1, 0.0, 0.6]), np.array([0.0, -1.0, 0.2]), np.array([0.045, 0.0, 0.0])
    u = mirror_normal(p, d / np.linalg.norm(d), m)
    assert abs(u @ d) < 1e-12 and abs(u @ (m - p)) < 1e-12 and abs(np.linalg.norm(u) - 1) < 1e-12
    assert mirror_normal(p, d, p + 2 * d) is None


@pytest.mark.parametrize("seed", range(6))
def test_shared_mirror_plane_recovers_the_axis_of_an_exact_face(seed: int) -> None:
    rig, outs, a, truth_lines = _plate_scene(seed)
    fields = _fields(outs)
    # start from lines 0.6 deg / 1.5 px off, in opposite senses (the silhouette's typical fault)
    start_l = np.array([[truth_lines[0][0] + math.radians(0.6), truth_lines[0][1] + 1.5]])
    start_r = np.array([[truth_lines[1][0] - math.radians(0.6), truth_lines[1][1] - 1.5]])
    centres = (np.array([[320.0, 240.0]]), np.array([[300.0, 240.0]]))
    e0 = _axis_error(rig, start_l, start_r, a, centres)
    nl, nr, fitted = fit_plates(rig, fields, start_l, start_r, PlateParams(), 1e-3)
    assert fitted[0]
    e1 = _axis_error(rig, nl, nr, a, centres)
    assert e0 > 2.0  # the start really is off in 3D
    assert e1 < 0.1, (e0, e1)


def test_the_camera_homology_is_biased_on_a_face_seen_off_its_mirror_plane() -> None:
    """Why the plate step exists: the per-camera vertex K K^T l (right for solids of revolution)
    fits a planar face's lines off in opposite senses; the shared vertex does not."""
    from cgavs.vision.refine import refine_line

    worst_camera = worst_shared = 0.0
    for seed in range(6):
        rig, outs, a, truth_lines = _plate_scene(seed)
        centres = (np.array([[320.0, 240.0]]), np.array([[300.0, 240.0]]))
        per = []
        for pts, (t, r), Kc in zip(outs, truth_lines, (rig.K_left, rig.K_right), strict=True):
            t2, r2, _ = refine_line(edge_field(pts[:, 0], pts[:, 1]), t, r, Kc, SIZE, 2.0, rounds=8)
            per.append([t2, r2])
        e_cam = _axis_error(rig, np.array([per[0]]), np.array([per[1]]), a, centres)
        worst_camera = max(worst_camera, e_cam)
        fields = _fields(outs)
        nl, nr, _ = fit_plates(rig, fields, np.array([truth_lines[0]]), np.array([truth_lines[1]]),
                               PlateParams(), 1e-3)
        worst_shared = max(worst_shared, _axis_error(rig, nl, nr, a, centres))
    assert worst_camera > 0.5
    assert worst_shared < 0.1


@pytest.mark.parametrize("turn", [2.0, 5.0, 10.0])
def test_a_mirror_plane_off_the_rig_mid_point(turn: float) -> None:
    """The plane through L_Mref and the mid point is an assumption. Turned 2 degrees about the
    axis (the face's real mirror plane elsewhere) both cameras share the error and the axis stays
    within 1.5 degrees (0.13-1.37 with the default 2 rounds); turned further, a pair either still
    refits closer to the truth than the start lines (a third of their error) or the model choice
    keeps them unchanged (never worse than without the step)."""
    centres = (np.array([[320.0, 240.0]]), np.array([[300.0, 240.0]]))
    for seed in range(6):
        rig, outs, a, tl = _plate_scene(seed, turn_deg=turn)
        start_l = np.array([[tl[0][0] + math.radians(0.6), tl[0][1] + 1.5]])
        start_r = np.array([[tl[1][0] - math.radians(0.6), tl[1][1] - 1.5]])
        nl, nr, fitted = fit_plates(rig, _fields(outs), start_l, start_r, PlateParams(), 1e-3)
        if turn <= 2.0:
            assert fitted[0] and _axis_error(rig, nl, nr, a, centres) < 1.5
        elif fitted[0]:
            assert _axis_error(rig, nl, nr, a, centres) < _axis_error(rig, start_l, start_r, a, centres) / 3
        else:
            assert np.array_equal(nl, start_l) and np.array_equal(nr, start_r)


def _plate_image(seed: int, side_v: float, gradient: float = 0.08, noise: float = 3.0
                 ) -> tuple[np.ndarray, Component, np.ndarray]:
    """A red trapezoid face (V ~180 plus a linear gradient) with a side-face strip of brightness
    ``side_v`` on its right, on a grey background, noisy. Returns the image, the component of
    face + strip, and the face polygon (pixels)."""
    rng = np.random.default_rng(seed)
    img = np.full((480, 640, 3), 110, np.float32)
    face = np.array([[250.0, 330.0], [390.0, 330.0], [350.0, 150.0], [290.0, 150.0]])
    side = np.array([[390.0, 330.0], [402.0, 322.0], [362.0, 143.0], [350.0, 150.0]])
    fm = np.zeros((480, 640), np.uint8)
    cv2.fillConvexPoly(fm, np.round(face * 16).astype(np.int32), 1, cv2.LINE_8, 4)
    sm = np.zeros((480, 640), np.uint8)
    cv2.fillConvexPoly(sm, np.round(side * 16).astype(np.int32), 1, cv2.LINE_8, 4)
    sm[fm > 0] = 0
    yy, xx = np.mgrid[0:480, 0:640].astype(np.float32)
    V = 180 + gradient * (xx - 320) - 0.5 * gradient * (yy - 240)
    for mk, val in ((fm, V), (sm, np.full_like(V, side_v))):
        img[mk > 0] = np.stack([0.1 * val[mk > 0], 0.1 * val[mk > 0], val[mk > 0]], axis=1)
    img = cv2.GaussianBlur(img, (0, 0), 0.8) + rng.normal(0, noise, img.shape)
    img = np.clip(np.round(img), 0, 255).astype(np.uint8)
    both = ((fm > 0) | (sm > 0)).astype(np.uint8) * 255
    x, y, w, h = cv2.boundingRect(both)
    return img, Component((x, y, w, h), int(np.count_nonzero(both)), both[y:y + h, x:x + w].copy()), face


def _polygon_distance(pts: np.ndarray, poly: np.ndarray) -> np.ndarray:
    d = np.full(len(pts), np.inf)
    for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        ab = b - a
        t = np.clip(((pts - a) @ ab) / (ab @ ab), 0, 1)
        d = np.minimum(d, np.linalg.norm(pts - (a + t[:, None] * ab), axis=1))
    return d


@pytest.mark.parametrize("seed", range(3))
def test_face_outline_follows_the_face_not_the_side_face(seed: int) -> None:
    img, comp, face = _plate_image(seed, side_v=140.0)
    lut = get_lut(K, np.zeros(5), (480, 640))
    out = face_outline(img, comp, lut, PlateParams())
    assert out is not None
    d = _polygon_distance(out, face)
    assert np.median(d) < 1.5 and np.percentile(d, 95) < 2.5
    # the side strip's outer edge (8-12 px out) is not in it
    assert np.mean(out[:, 0] > 393) < 0.01


def test_face_outline_none_for_shading_without_a_flat_face() -> None:
    """A cylinder-like shading (V changes across the object as a cosine): no plane fits most of
    it within the noise band, so it is not a plate."""
    rng = np.random.default_rng(3)
    img = np.full((480, 640, 3), 110, np.float32)
    x0, x1, y0, y1 = 270, 370, 140, 340
    xs = np.arange(x0, x1)
    V = 60 + 170 * np.cos((xs - (x0 + x1) / 2) / ((x1 - x0) / 2) * 1.3)
    img[y0:y1, x0:x1, 2] = V[None, :]
    img[y0:y1, x0:x1, :2] = 0.1 * V[None, :, None]
    img = np.clip(np.round(img + rng.normal(0, 3.0, img.shape)), 0, 255).astype(np.uint8)
    roi = np.full((y1 - y0, x1 - x0), 255, np.uint8)
    comp = Component((x0, y0, x1 - x0, y1 - y0), roi.size, roi)
    assert face_outline(img, comp, get_lut(K, np.zeros(5), (480, 640)), PlateParams()) is None
    # the same object flat-shaded is a plate
    img[y0:y1, x0:x1, 2] = np.clip(np.round(180 + rng.normal(0, 3.0, (y1 - y0, x1 - x0))), 0, 255)
    assert face_outline(img, comp, get_lut(K, np.zeros(5), (480, 640)), PlateParams()) is not None


def test_a_finer_field_measures_distances_in_pixels() -> None:
    """edge_field(scale=s): s cells per pixel; costs stay in pixels, through both cost paths."""
    from cgavs.vision.refine import costs, reflection

    rng = np.random.default_rng(5)
    pts = np.c_[rng.uniform(250, 390, 150), rng.uniform(180, 300, 150)]
    coarse, fine = edge_field(pts[:, 0], pts[:, 1]), edge_field(pts[:, 0], pts[:, 1], scale=4)
    # every point shifted by (0.3, 0.4) px: a distance of 0.5 px from its own point (if nearest)
    shifted = pts + [0.3, 0.4]
    nearest = np.sqrt(((shifted[:, None, :] - pts[None, :, :]) ** 2).sum(-1)).min(axis=1)
    truth = np.minimum(nearest, 2.0).mean()
    W = np.array([[1.0, 0, 0.3], [0, 1.0, 0.4], [0, 0, 1.0]])
    f_fine = edge_field(pts[:, 0], pts[:, 1], scale=4, max_points=1000)
    assert abs(float(costs(f_fine, W[None], 2.0)[0]) - truth) < 0.05
    # line_costs on a reflection: the scaled and unscaled fields agree to the raster's error
    for theta, r in ((0.3, 10.0), (1.9, -30.0)):
        a = line_costs(coarse, np.array([theta]), np.array([r]), None, SIZE, 2.0)[0]
        b = line_costs(fine, np.array([theta]), np.array([r]), None, SIZE, 2.0)[0]
        c = costs(fine, reflection(theta, r, SIZE)[None], 2.0)[0]
        assert abs(a - b) < 0.35 and abs(b - c) < 1e-3


@pytest.mark.parametrize("shape", [(300, 1), (1, 300), (2, 2)])
def test_face_outline_of_a_component_one_or_two_pixels_wide_is_none(shape: tuple[int, int]) -> None:
    """(A reviewer's reproduction: a 1 px wide component, possible with open_px 0, crashed.)"""
    h, w = shape
    img = np.zeros((480, 640, 3), np.uint8)
    img[100:100 + h, 200:200 + w] = (0, 0, 200)
    comp = Component((200, 100, w, h), h * w, np.full((h, w), 255, np.uint8))
    assert face_outline(img, comp, get_lut(K, np.zeros(5), (480, 640)), PlateParams()) is None


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_face_from_the_segmentations_value_is_the_same_face(seed: int) -> None:
    """The segmentation keeps its HSV value of the box (``Component.value``) and the face reads
    it instead of computing ``max(B, G, R)`` again: the value must be that maximum exactly (numpy
    on the pixels), and the outline must be the one found without it."""
    from cgavs.vision.lens import get_lut
    from cgavs.vision.segmentation import segment

    img, _comp, _face = _plate_image(seed, side_v=120.0)
    lut = get_lut(np.eye(3), np.zeros(5), img.shape[:2])
    comp = segment(img, (0, 100, 50), (10, 255, 255), 3, 5, 200)
    assert comp is not None and comp.value is not None
    x, y, w, h = comp.bbox
    np.testing.assert_array_equal(comp.value, img[y:y + h, x:x + w].max(axis=2))
    bare = Component(comp.bbox, comp.area, comp.roi_mask)  # no value: computed from the image
    with_value = face_outline(img, comp, lut, PlateParams())
    without = face_outline(img, bare, lut, PlateParams())
    assert with_value is not None and without is not None
    np.testing.assert_array_equal(with_value, without)
