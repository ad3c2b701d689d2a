"""cgavs.vision.stereo against closed-form truth: a known 3D line and point seen by a known rig.

The truth is built independently of the code under test: 3D points are projected with
``K (R X + T)`` (and ``cv2.projectPoints``), the image line is the line through two projected
points, and ``cv2.triangulatePoints`` is the oracle for the mass centre.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cgavs.vision.image_lines import (
    fold_line,
    line_angle_offset,
    line_from_pixel,
    line_segment_in_image,
    normalised_line,
)
from cgavs.vision.stereo import DEGENERATE, StereoRig, orient_axis, triangulate

SIZE = (640, 480)


def rot(axis, angle):
    R, _ = cv2.Rodrigues(np.asarray(axis, float) / np.linalg.norm(axis) * angle)
    return R


def make_rig(baseline=0.12, yaw=-0.08, f=600.0, f2=610.0) -> StereoRig:
    Kl = np.array([[f, 0.0, 322.5], [0.0, f * 1.01, 236.0], [0, 0, 1]])
    Kr = np.array([[f2, 0.0, 317.0], [0.0, f2, 242.5], [0, 0, 1]])
    R = rot([0.1, 1.0, 0.05], yaw)
    c_r = np.array([baseline, 0.004, -0.01])  # right centre in the left frame
    T = -R @ c_r
    return StereoRig(SIZE, Kl, Kr, R, T)


def project(K, R, T, X):
    """Pixels of the points X (N, 3) given in the left frame, camera X_c = R X + T."""
    Xc = X @ R.T + T
    p = Xc @ K.T
    return p[:, :2] / p[:, 2:3]


def line_through(p, q, size=SIZE):
    """(theta, r) of the pixel line through p and q (independent of the code's conversion)."""
    u0, v0 = (size[0] - 1) / 2, (size[1] - 1) / 2
    d = q - p
    nrm = np.stack([d[:, 1], -d[:, 0]], axis=1)
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    r = (p[:, 0] - u0) * nrm[:, 0] + (p[:, 1] - v0) * nrm[:, 1]
    theta = np.arctan2(nrm[:, 1], nrm[:, 0])
    flip = (theta < 0) | (theta >= np.pi)
    theta = np.where(theta < 0, theta + np.pi, theta)
    theta = np.where(theta >= np.pi, theta - np.pi, theta)
    return np.stack([theta, np.where(flip, -r, r)], axis=1)


def views(rig, point, direction, mass):
    I, z = np.eye(3), np.zeros(3)
    a, b = point, point + 0.1 * direction
    ll = line_through(project(rig.K_left, I, z, a), project(rig.K_left, I, z, b))
    rl = line_through(project(rig.K_right, rig.R, rig.T, a), project(rig.K_right, rig.R, rig.T, b))
    return ll, rl, project(rig.K_left, I, z, mass), project(rig.K_right, rig.R, rig.T, mass)


def random_scene(rng, n):
    mass = np.column_stack([rng.uniform(-0.15, 0.15, n), rng.uniform(-0.1, 0.1, n), rng.uniform(0.5, 0.8, n)])
    d = rng.normal(size=(n, 3))
    d[:, 1] += 2.5 * np.sign(d[:, 1] + 1e-12)  # mostly upright objects, never along the baseline
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return mass, d


def dist_point_line(x, p, d):
    return np.linalg.norm(np.cross(x - p, d), axis=-1)


def test_known_line_and_point_come_back_exactly():
    rig = make_rig()
    rng = np.random.default_rng(3)
    mass, d = random_scene(rng, 200)
    ll, rl, lc, rc = views(rig, mass, d, mass)
    ref = triangulate(rig, ll, rl, lc, rc)
    assert np.all(ref.status == "ok")
    cos = np.abs(np.sum(ref.axis * d, axis=1))
    assert np.max(np.arccos(np.clip(cos, -1, 1))) < 1e-9 or np.max(1 - cos) < 1e-15
    assert np.max(np.linalg.norm(np.cross(ref.axis, d), axis=1)) < 1e-9
    assert np.max(np.linalg.norm(ref.mass - mass, axis=1)) < 1e-9
    assert np.max(ref.ray_gap) < 1e-9 and np.max(ref.mass_offset) < 1e-9
    view = mass / np.linalg.norm(mass, axis=1, keepdims=True)
    assert np.max(np.linalg.norm(ref.view - view, axis=1)) < 1e-9  # from c_l towards x_Mref
    # reprojection (eqs. 30-31, perspective) reproduces the detected lines
    assert np.max(ref.left_angle) < 1e-9 and np.max(np.abs(ref.left_offset)) < 1e-7
    assert np.max(ref.right_angle) < 1e-9 and np.max(np.abs(ref.right_offset)) < 1e-7
    d_theta = np.abs(np.mod(ref.left_reproj[:, 0] - ll[:, 0] + np.pi / 2, np.pi) - np.pi / 2)
    assert np.max(d_theta) < 1e-9


def test_mass_centre_projected_onto_axis_matches_opencv():
    """Mass centre off the axis: cv2.triangulatePoints is the oracle for the raw midpoint,
    x_Mref is its foot on the axis."""
    rig = make_rig()
    rng = np.random.default_rng(5)
    p, d = random_scene(rng, 50)
    offset = np.cross(d, rng.normal(size=(50, 3)))
    offset *= 0.01 / np.linalg.norm(offset, axis=1, keepdims=True)
    mass = p + offset  # 1 cm off the axis
    ll, rl, lc, rc = views(rig, p, d, mass)
    ref = triangulate(rig, ll, rl, lc, rc)
    P1 = rig.K_left @ np.hstack([np.eye(3), np.zeros((3, 1))])
    P2 = rig.K_right @ np.hstack([rig.R, rig.T[:, None]])
    X = cv2.triangulatePoints(P1, P2, lc.T.copy(), rc.T.copy())
    X = (X[:3] / X[3]).T
    np.testing.assert_allclose(ref.mass_raw, X, atol=1e-9)
    np.testing.assert_allclose(ref.mass_offset, 0.01, atol=1e-9)
    foot = p + np.sum((mass - p) * d, axis=1, keepdims=True) * d
    np.testing.assert_allclose(ref.mass, foot, atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(st.floats(0.05, 0.4), st.floats(-0.3, 0.3), st.integers(0, 2**31 - 1))
def test_random_rigs_property(baseline, yaw, seed):
    rig = make_rig(baseline=baseline, yaw=yaw)
    rng = np.random.default_rng(seed)
    mass, d = random_scene(rng, 20)
    ll, rl, lc, rc = views(rig, mass, d, mass)
    ref = triangulate(rig, ll, rl, lc, rc)
    ok = ref.status == "ok"
    # the planes are only degenerate when the axis is (nearly) coplanar with the baseline
    assert np.all(dist_point_line(ref.mass[ok], mass[ok], d[ok]) < 1e-8)
    assert np.all(np.linalg.norm(np.cross(ref.axis[ok], d[ok]), axis=1) < 1e-7)


def test_axis_sign_convention():
    d = np.array([[0.0, 1.0, 0.0], [0.1, -0.9, 0.2], [1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    o = orient_axis(d)
    assert np.all(o[:2, 1] < 0)
    np.testing.assert_array_equal(o[2:], [[1, 0, 0], [1, 0, 0], [0, 0, 1]])


def test_degenerate_planes_flagged():
    """A symmetry plane that contains the baseline: both cameras see the same plane."""
    rig = StereoRig(SIZE, np.array([[600.0, 0, 319.5], [0, 600, 239.5], [0, 0, 1]]),
                    np.array([[600.0, 0, 319.5], [0, 600, 239.5], [0, 0, 1]]), np.eye(3),
                    np.array([-0.1, 0.0, 0.0]))
    # a horizontal axis at the cameras' height, parallel to the baseline: same plane y = 0
    p = np.array([[0.0, 0.0, 0.6], [0.0, 0.0, 0.6]])
    d = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.02]])
    ll, rl, lc, rc = views(rig, p, d, p)
    ref = triangulate(rig, ll, rl, lc, rc)
    assert list(ref.status) == [DEGENERATE, DEGENERATE]
    assert np.all(np.isnan(ref.mass)) and np.all(np.isnan(ref.axis))
    # tilt the axis out of the baseline plane: fine again
    d2 = np.array([[0.0, 1.0, 0.0]])
    ll, rl, lc, rc = views(rig, p[:1], d2, p[:1])
    assert triangulate(rig, ll, rl, lc, rc).status[0] == "ok"


def test_wrong_line_in_one_image_is_inconsistent():
    """A detector that locked onto another axis in the left image: the planes meet at a large
    angle near the cameras, far above the angle the baseline subtends at the object."""
    rig = make_rig()
    rng = np.random.default_rng(4)
    mass, d = random_scene(rng, 50)
    ll, rl, lc, rc = views(rig, mass, d, mass)
    ok = triangulate(rig, ll, rl, lc, rc)
    assert np.all(ok.status == "ok")
    ratio = ok.plane_angle / ok.baseline_angle
    assert np.max(ratio) < 1.2  # correct pairs: dihedral angle <= about the baseline's angle
    c_r = -rig.R.T @ rig.T
    a, b = -mass, c_r - mass  # independent: the angle of the baseline at the object
    alpha = np.arccos(np.sum(a * b, 1) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1))
    np.testing.assert_allclose(ok.baseline_angle, alpha, atol=1e-12)
    bad = ll.copy()
    bad[:, 0] = np.mod(bad[:, 0] + np.deg2rad(50), np.pi)  # turned by 50 degrees
    u0, v0 = (SIZE[0] - 1) / 2, (SIZE[1] - 1) / 2
    # keep the wrong line through the mass centre, as a second mirror axis of the object would be
    bad[:, 1] = (lc[:, 0] - u0) * np.cos(bad[:, 0]) + (lc[:, 1] - v0) * np.sin(bad[:, 0])
    ref = triangulate(rig, bad, rl, lc, rc)
    assert np.mean(ref.status == "inconsistent_planes") > 0.9
    assert np.all(np.isnan(ref.axis[ref.status != "ok"]))
    off = triangulate(rig, bad, rl, lc, rc, max_plane_ratio=None)
    assert np.all(off.status == "ok")


def _exact_random_lines(rig, rng, n):
    """Exact pairs of random 3D lines (every direction) 0.5-0.8 m ahead; ``phi``: the angle of
    each line to its viewing ray (degrees). Lines within 25 deg of the ray or the baseline
    (near-degenerate) are left out."""
    mass = np.column_stack([rng.uniform(-0.15, 0.15, n), rng.uniform(-0.1, 0.1, n), rng.uniform(0.5, 0.8, n)])
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    ray = mass / np.linalg.norm(mass, axis=1, keepdims=True)
    phi = np.degrees(np.arccos(np.abs(np.sum(d * ray, axis=1))))
    base = -rig.R.T @ rig.T
    keep = (phi > 25) & (np.degrees(np.arccos(np.abs(d @ base) / np.linalg.norm(base))) > 25)
    return mass[keep], d[keep], phi[keep]


@pytest.mark.parametrize("ratio", [1.5, 3.0])
def test_the_plane_ratio_test_is_a_prior_on_the_axis_pose(ratio):
    """An exact pair's planes meet at ``beta``, the angle between the camera centres seen along
    the axis from the object (independent geometry here), ~alpha / sin(phi) for an axis across
    the baseline at ``phi`` from its viewing ray; the test keeps exactly the pairs with
    ``beta <= ratio * alpha`` (docs/estimate.md, "Statuses": axes within ~48 deg of the image
    plane at the default 1.5) and flags steeper ones, which two views cannot tell from a wrong
    line through the mass centre; without the test (``None``) every exact pair is kept."""
    rig = make_rig()
    mass, d, phi = _exact_random_lines(rig, np.random.default_rng(11), 600)
    ll, rl, lc, rc = views(rig, mass, d, mass)
    ref = triangulate(rig, ll, rl, lc, rc, max_plane_ratio=ratio)
    c_r = -rig.R.T @ rig.T
    a, b = -mass, c_r - mass
    alpha = np.arccos(np.sum(a * b, 1) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1))
    ap = a - np.sum(a * d, 1)[:, None] * d
    bp = b - np.sum(b * d, 1)[:, None] * d
    beta = np.arccos(np.sum(ap * bp, 1) / np.linalg.norm(ap, axis=1) / np.linalg.norm(bp, axis=1))
    beta = np.minimum(beta, np.pi - beta)
    fine = ref.status != "degenerate_planes"
    np.testing.assert_allclose(ref.plane_angle[fine], beta[fine], atol=1e-9)
    kept = fine & (beta < 0.99 * ratio * alpha)
    assert kept.sum() > 200 and np.all(ref.status[kept] == "ok")
    err = np.degrees(np.arccos(np.minimum(1.0, np.abs(np.sum(ref.axis[kept] * d[kept], axis=1)))))
    assert err.max() < 1e-5  # degrees (arccos near 1)
    steep = fine & (beta > 1.01 * ratio * alpha)
    assert np.all(ref.status[steep] == "inconsistent_planes")
    if ratio == 1.5:
        assert steep.sum() > 20 and np.median(phi[steep]) < 45  # the flagged ones point at the rig
        off = triangulate(rig, ll, rl, lc, rc, max_plane_ratio=None)
        assert np.all(off.status[fine] == "ok")


def test_transferred_line_predicts_the_true_line():
    """The line the other camera predicts passes through this camera's mass centre and lies
    within the re-detection window (max_plane_ratio * alpha) of the true line."""
    from cgavs.vision.stereo import transferred_line

    rig = make_rig()
    rng = np.random.default_rng(8)
    mass, d = random_scene(rng, 60)
    ll, rl, lc, rc = views(rig, mass, d, mass)
    ref = triangulate(rig, ll, rl, lc, rc)
    u0, v0 = (SIZE[0] - 1) / 2, (SIZE[1] - 1) / 2
    for side, truth, centre, other in (("left", ll, lc, rl), ("right", rl, rc, ll)):
        t, r = transferred_line(rig, side, other, centre)
        dist = (centre[:, 0] - u0) * np.cos(t) + (centre[:, 1] - v0) * np.sin(t) - r
        assert np.max(np.abs(dist)) < 1e-9
        dt = np.abs(np.mod(t - truth[:, 0] + np.pi / 2, np.pi) - np.pi / 2)
        assert np.all(dt <= 1.5 * ref.baseline_angle)
    with pytest.raises(ValueError):
        transferred_line(rig, "middle", rl, lc)


def test_degenerate_threshold_is_the_plane_angle():
    rig = make_rig()
    rng = np.random.default_rng(11)
    mass, d = random_scene(rng, 30)
    ll, rl, lc, rc = views(rig, mass, d, mass)
    ref = triangulate(rig, ll, rl, lc, rc, min_plane_angle=0.0)
    thr = np.median(ref.plane_angle)
    ref2 = triangulate(rig, ll, rl, lc, rc, min_plane_angle=thr)
    np.testing.assert_array_equal(ref2.status == "ok", ref.plane_angle >= thr)


def test_plane_angle_against_euclidean_normals():
    """Independent Euclidean cross-check: angle between the planes through each camera centre
    and two 3D points of the line."""
    rig = make_rig()
    rng = np.random.default_rng(2)
    mass, d = random_scene(rng, 40)
    ll, rl, lc, rc = views(rig, mass, d, mass)
    ref = triangulate(rig, ll, rl, lc, rc)
    c_r = -rig.R.T @ rig.T
    n1 = np.cross(mass, mass + d)
    n2 = np.cross(mass - c_r, mass + d - c_r)
    s = np.linalg.norm(np.cross(n1, n2), axis=1) / np.linalg.norm(n1, axis=1) / np.linalg.norm(n2, axis=1)
    np.testing.assert_allclose(ref.plane_angle, np.arcsin(s), atol=1e-9)


def test_axis_against_euclidean_plane_normals():
    """The interpretation planes' normals from the pixel lines alone, n_l = K_l^T l_l and
    n_r = R^T K_r^T l_r (left frame): the axis is their cross product."""
    rig = make_rig()
    rng = np.random.default_rng(9)
    mass, d = random_scene(rng, 40)
    ll, rl, lc, rc = views(rig, mass, d, mass)
    ref = triangulate(rig, ll, rl, lc, rc)
    u0, v0 = (SIZE[0] - 1) / 2, (SIZE[1] - 1) / 2

    def hom(line):
        c, s = np.cos(line[:, 0]), np.sin(line[:, 0])
        return np.column_stack([c, s, -(line[:, 1] + u0 * c + v0 * s)])

    n_l = hom(ll) @ rig.K_left
    n_r = hom(rl) @ rig.K_right @ rig.R
    u = np.cross(n_l, n_r)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    assert np.max(np.linalg.norm(np.cross(u, ref.axis), axis=1)) < 1e-9


def test_frames_do_not_depend_on_their_batch():
    """Bit-identical numbers whether a frame is triangulated alone, in a chunk or in a big
    batch (estimate triangulates per chunk, triangulate a whole file: same bytes)."""
    rig = make_rig()
    rng = np.random.default_rng(12)
    mass, d = random_scene(rng, 200)
    ll, rl, lc, rc = views(rig, mass, d, mass)
    ll = ll + rng.normal(0, 0.01, ll.shape)
    big = triangulate(rig, ll, rl, lc, rc)
    for n in (1, 2, 3, 5, 16, 127, 128, 150):  # no padding inside: cgavs.cga is batch-exact
        for i in range(0, 200, 37):
            part = triangulate(rig, ll[i:i + n], rl[i:i + n], lc[i:i + n], rc[i:i + n])
            for name in ("mass", "axis", "view", "plane_angle", "left_reproj", "right_reproj", "ray_gap",
                         "mass_offset", "baseline_angle", "left_angle", "left_offset", "right_angle",
                         "right_offset"):
                np.testing.assert_array_equal(getattr(part, name), getattr(big, name)[i:i + n])


def test_single_frame_and_shapes():
    rig = make_rig()
    mass, d = np.array([[0.0, 0.0, 0.6]]), np.array([[0.0, 1.0, 0.0]])
    ll, rl, lc, rc = views(rig, mass, d, mass)
    ref = triangulate(rig, ll[0], rl[0], lc[0], rc[0])
    assert len(ref) == 1 and ref.mass.shape == (1, 3)
    with pytest.raises(ValueError):
        triangulate(rig, ll, np.vstack([rl, rl]), lc, rc)


# --- image-line helpers ----------------------------------------------------------------------


def test_normalised_line_contains_normalised_points():
    K = make_rig().K_left
    rng = np.random.default_rng(0)
    p, q = rng.uniform(0, 600, (2, 100, 2))
    line = line_through(p, q)
    n = normalised_line(line[:, 0], line[:, 1], K, SIZE)
    for pts in (p, q):
        x = np.column_stack([pts, np.ones(len(pts))]) @ np.linalg.inv(K).T
        assert np.max(np.abs(np.sum(n * x, axis=1))) < 1e-12


def test_line_from_pixel_and_fold():
    t, r = fold_line(np.array([-0.5, np.pi + 0.2, 0.3]), np.array([10.0, -4.0, 2.0]))
    np.testing.assert_allclose(t, [np.pi - 0.5, 0.2, 0.3])
    np.testing.assert_allclose(r, [-10.0, 4.0, 2.0])
    # vertical line x = 400 (theta 0, r = 400 - 319.5)
    theta, r = line_from_pixel(np.array([-2.0, 0.0, 800.0]), SIZE)
    assert abs(theta) < 1e-15 and abs(r - 80.5) < 1e-12


def test_angle_offset():
    a, off = line_angle_offset(np.array([0.0]), np.array([0.0]), np.array([np.pi - 0.01]), np.array([-3.0]),
                               np.array([319.5]), np.array([239.5]), SIZE)
    assert abs(a[0] - 0.01) < 1e-12
    # line b: x cos(pi-.01) + y sin(pi-.01) = -3, at the centre (0, 0): signed distance 3
    assert abs(off[0] - 3.0) < 1e-9


def test_segment_in_image():
    seg = line_segment_in_image(np.array([0.0, np.pi / 2, 0.0]), np.array([0.0, 0.0, 1000.0]), SIZE)
    np.testing.assert_allclose(seg[0], [319.5, 0, 319.5, 479])
    np.testing.assert_allclose(np.sort(seg[1][[0, 2]]), [0, 639])
    assert np.all(np.isnan(seg[2]))


def test_camera_motor_is_the_one_right_to_left_motor():
    """``camera_motor`` (used by triangulation and written by calibrate) maps right-camera
    points to the left frame, ``X_l = R^T (X_r - T)`` (numpy truth); the calibration file's
    blades/coefficients rebuild the same motor."""
    from cgavs import cga
    from cgavs.pipelines.calibrate import motor_coefficients
    from cgavs.vision.stereo import camera_motor

    rig = make_rig(baseline=0.2, yaw=0.3)
    x_r = np.random.default_rng(4).normal(size=(20, 3))
    want = (x_r - rig.T) @ rig.R  # rows of R^T (x_r - T)
    M = camera_motor(rig.R, rig.T.reshape(3, 1))  # OpenCV's (3, 1) T is accepted
    np.testing.assert_allclose(cga.down(M(cga.up(x_r))), want, atol=1e-12)
    with pytest.raises(ValueError, match="read-only"):
        M.values[0] = 2.0  # cached and shared between callers
    coeffs = motor_coefficients(rig.R, rig.T)
    F = cga.Multivector.from_blades(dict(zip(coeffs["blades"], coeffs["coefficients"], strict=True)))
    np.testing.assert_array_equal(F.values, M.values)
    np.testing.assert_allclose(cga.down(F(cga.up(x_r))), want, atol=1e-12)


def test_fold_line_scalars_are_floats_equal_to_the_array_form():
    """The one ``fold_line`` (also the symmetry search's): scalar calls give Python floats with
    the array form's values; truth: theta in [0, pi), same line (theta + k pi, (-1)^k r)."""
    rng = np.random.default_rng(9)
    th = np.concatenate([rng.uniform(-20, 20, 200), [0.0, np.pi, -np.pi, 2 * np.pi, np.pi - 1e-17, 1e-300]])
    r = rng.normal(0, 50, th.size)
    ta, ra = fold_line(th, r)
    assert np.all((ta >= 0) & (ta < np.pi))
    k = np.round((ta - th) / np.pi)
    np.testing.assert_allclose(ta, th + k * np.pi, atol=1e-12)
    np.testing.assert_array_equal(ra, np.where(k % 2 == 0, r, -r))
    for i in range(th.size):
        ts, rs = fold_line(float(th[i]), float(r[i]))
        assert type(ts) is float and type(rs) is float
        assert (ts, rs) == (ta[i], ra[i])
    assert fold_line(3, 2) == (3.0, 2.0)
    tn, rn = fold_line(float("nan"), 1.0)  # not finite: the array path (NaN, no exception)
    assert np.isnan(tn)


def test_rig_from_calibration_is_typed_and_takes_the_calibration():
    import typing

    from cgavs.vision.camera import CameraIntrinsics, StereoCalibration

    hints = typing.get_type_hints(StereoRig.from_calibration)
    assert hints["calib"] is StereoCalibration and hints["return"] is StereoRig
    rig = make_rig()
    calib = StereoCalibration(SIZE, CameraIntrinsics(rig.K_left, np.zeros(5)),
                              CameraIntrinsics(rig.K_right, np.zeros(5)), rig.R, rig.T.reshape(3, 1))
    got = StereoRig.from_calibration(calib)
    assert got.image_size == SIZE and got.T.shape == (3,)
    for name in ("K_left", "K_right", "R", "T"):
        np.testing.assert_array_equal(getattr(got, name), getattr(rig, name))
    np.testing.assert_allclose(calib.right_centre.reshape(3), got.right_centre, atol=1e-15)


def test_reproject_false_changes_nothing_but_the_reprojection():
    """``reproject=False`` (the re-detection's consistency test) gives bit for bit the full call's
    status, 3D line, mass centre and diagnostics, and NaN view/reprojection, for ok,
    inconsistent and degenerate frames alike."""
    rig = make_rig()
    rng = np.random.default_rng(21)
    mass, d = random_scene(rng, 60)
    ll, rl, lc, rc = views(rig, mass, d, mass)
    rl[::3, 0] = (rl[::3, 0] + 0.6) % np.pi  # a wrong right line: inconsistent planes
    full = triangulate(rig, ll, rl, lc, rc)
    part = triangulate(rig, ll, rl, lc, rc, reproject=False)
    assert set(full.status) >= {"ok", "inconsistent_planes"}
    assert list(part.status) == list(full.status)
    for name in ("mass", "axis", "mass_raw", "ray_gap", "mass_offset", "plane_angle", "baseline_angle"):
        assert getattr(part, name).tobytes() == getattr(full, name).tobytes(), name
    for name in ("view", "left_reproj", "right_reproj", "left_angle", "left_offset", "right_angle",
                 "right_offset"):
        assert getattr(part, name).shape == getattr(full, name).shape
        assert np.all(np.isnan(getattr(part, name))), name


def test_cached_rig_constants_equal_fresh_ones():
    """The per-rig constants triangulate caches are the matrices and CGA elements it would
    build on each call (numpy and cga as the oracles)."""
    from cgavs import cga
    from cgavs.vision import _stereo_cga

    rig = make_rig(baseline=0.2, yaw=0.3)
    rows = rig._rows
    np.testing.assert_array_equal(rows.K[:, 0], rig.K_left)
    np.testing.assert_array_equal(rows.K[:, 1], rig.K_right)
    np.testing.assert_array_equal(rows.K_inv[:, 1], np.linalg.inv(rig.K_right))
    np.testing.assert_array_equal(rows.ray[:, 1], np.linalg.inv(rig.K_right).T @ rig.R)
    np.testing.assert_array_equal(rows.centre, -rig.R.T @ rig.T)
    assert np.array_equal(rows.per_row("K", 2)[:, :2], np.repeat(rig.K_left[:, None], 2, axis=1))
    pair = _stereo_cga.camera_pair(rig.R, rig.T)
    M = cga.motor_from_rt(rig.R.T, -rig.R.T @ rig.T)
    np.testing.assert_array_equal(pair.M.values, M.values)
    np.testing.assert_array_equal(pair.M_rev.values, (~M).values)
    np.testing.assert_array_equal(pair.c_r.values, M(cga.e0).values)
    np.testing.assert_allclose(cga.down(pair.c_r), -rig.R.T @ rig.T, atol=1e-12)
    np.testing.assert_array_equal(pair.centres_for(3).values[:3], np.broadcast_to(cga.e0.values, (3, 32)))
    np.testing.assert_array_equal(pair.centres_for(3).values[3:], np.broadcast_to(M(cga.e0).values, (3, 32)))


def test_stacked_and_per_camera_cga_give_the_same_bytes(monkeypatch):
    """Small batches put both cameras through the CGA products as one batch, big ones per
    camera (``STACK_MAX_FRAMES``): every field is bit-identical either way."""
    from cgavs.vision import _stereo_cga

    rig = make_rig()
    rng = np.random.default_rng(22)
    mass, d = random_scene(rng, 20)
    ll, rl, lc, rc = views(rig, mass, d, mass)
    rl[::4, 0] = (rl[::4, 0] + 0.6) % np.pi
    stacked = triangulate(rig, ll, rl, lc, rc)
    monkeypatch.setattr(_stereo_cga, "STACK_MAX_FRAMES", 0)
    apart = triangulate(rig, ll, rl, lc, rc)
    for name in stacked.__dataclass_fields__:
        x, y = getattr(stacked, name), getattr(apart, name)
        assert (list(x) == list(y)) if x.dtype == object else x.tobytes() == y.tobytes(), name
