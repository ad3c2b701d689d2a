"""3D references from a stereo pair of symmetry lines and mass centres (paper Section IV, eqs. 21-31).

Frames and signs: the left camera frame is the world frame (OpenCV: x right, y down, z
forward); ``X_r = R X_l + T`` (OpenCV extrinsics), so ``X_l = R^T (X_r - T)`` and the right
camera centre is ``c_r = -R^T T``. All inputs are in undistorted pixels and ARCHITECTURE.md's
image-line convention (see :mod:`cgavs.vision.image_lines`). Batched over frames: every
function takes arrays with a leading frame axis ``N``.

Per pair (with the paper's misprints fixed):

1. Eq. (21): the image line ``(theta, r)`` becomes the line ``L`` of the normalised image plane
   ``z = 1``, not ``z = 0`` as printed: ``c_l = e0`` lies in ``z = 0``, so with the printed
   form every image line would give the same plane ``z = 0``. On ``z = 1`` the line is
   ``n . (x, y, 1) = 0`` with
   ``n = K^T l`` (``l`` the homogeneous pixel line), i.e. the OPNS line through the two points
   ``q0 = (n0 (-n2), n1 (-n2), n0^2 + n1^2) / (n0^2 + n1^2)`` (the foot of the principal axis)
   and ``q0 + (-n1, n0, 0)``, ``L = Q0 ^ Q1 ^ einf``.
2. Eqs. (22)-(25): ``L_l = L``, ``c_l = e0``; the right camera's line and centre come from the
   calibration motor ``M`` that maps right-frame coordinates to the left frame
   (``X_l = R^T (X_r - T)``): ``L_r = M L M~``, ``c_r = M e0 M~``.
3. Eqs. (26)-(27): the interpretation planes ``pi = c ^ L`` (OPNS, through the camera centre
   and the image line).
4. Eq. (28): ``L_Mref = meet(pi_l, pi_r)``, the 3D symmetry line, with its unit direction.
   When the planes are nearly parallel (the symmetry plane contains the baseline: the two
   views say nothing about where the line is inside it) the frame gets
   ``status = 'degenerate_planes'`` and NaN geometry instead of a wild line. The test is the
   angle between the planes, ``asin |n_l x n_r|`` below ``min_plane_angle``.
   The opposite failure, a wrong line in one image (the detector locked onto another
   mirror axis, an occluder), makes the planes meet at a line near the cameras and at a large
   angle: both planes contain ``L_Mref``, so their dihedral angle is at most about the angle
   ``alpha`` that the baseline subtends at the object (exactly so for an axis perpendicular to
   the baseline; smaller otherwise). With ``alpha`` measured at the triangulated mass centre
   (step 5, independent of the lines), a frame with ``plane_angle > max_plane_ratio * alpha``
   gets ``status = 'inconsistent_planes'``. On synthetic scenes correct pairs stay below
   ``1.35 alpha`` and wrong ones are mostly above ``1.8 alpha``; the default ratio is 1.5
   (``None`` or 0 turns the test off).
5. ``x_Mref``: the mass centres' viewing rays ``c_l + s K_l^-1 (u_l, v_l, 1)`` and
   ``c_r + t R^T K_r^-1 (u_r, v_r, 1)``; the midpoint of their closest points, projected
   orthogonally onto ``L_Mref`` (the paper just "calculates the 3D point"; the projection
   keeps ``x_Mref`` on the line so that it is a point *of* the symmetry axis).
6. Eq. (29): ``L_Vref = x_Mref ^ c_l ^ einf`` (OPNS), the line of sight from the left camera
   centre through ``x_Mref``; its direction is reported from ``c_l`` towards ``x_Mref``.
7. Eqs. (30)-(31): the image of ``L_Mref`` in each camera. As printed, ``(L . pi_c) pi_c^-1``
   is the *orthogonal* projection onto the image plane, which is not what a pinhole camera
   sees (it ignores depth); this module uses the perspective projection instead: the plane
   ``c ^ L_Mref`` met with the normalised image plane ``z = 1``. For two views the
   reprojection of the meet reproduces the detected lines exactly (each plane contains the
   line), so the reprojection angle/offset are a consistency check (~1e-12) that catches
   convention errors and corrupt inputs, not a measure of accuracy.

Sign of the axis direction (a line has none): ``axis`` is chosen with ``axis . (0, -1, 0) > 0``
(pointing up in the image, since y points down); a horizontal axis (``|dy| < 1e-9``) is
oriented towards ``+x``, then ``+z``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from cgavs.errors import GeometryError
from cgavs.vision import _stereo_cga
from cgavs.vision._stereo_cga import camera_motor as camera_motor  # public: right -> left motor
from cgavs.vision.camera import StereoCalibration
from cgavs.vision.image_lines import (
    line_angle_offset,
    line_from_normalised,
    line_from_pixel,
    normalised_line,
    rowmat,
)

DEGENERATE = "degenerate_planes"
INCONSISTENT = "inconsistent_planes"
#: Default smallest angle between the two interpretation planes (radians): 0.5 degree.
MIN_PLANE_ANGLE = float(np.deg2rad(0.5))
#: Default largest ratio of the plane angle to the angle the baseline subtends at the object.
MAX_PLANE_RATIO = 1.5


@dataclass(frozen=True)
class StereoParams:
    """Thresholds of :func:`triangulate`: ``min_plane_angle`` (rad) and ``max_plane_ratio``."""

    min_plane_angle: float = MIN_PLANE_ANGLE
    max_plane_ratio: float | None = MAX_PLANE_RATIO


@dataclass(frozen=True)
class StereoRig:
    """The parts of a calibration the geometry needs (undistorted pinhole cameras)."""

    image_size: tuple[int, int]
    K_left: np.ndarray
    K_right: np.ndarray
    R: np.ndarray
    T: np.ndarray

    @classmethod
    def from_calibration(cls, calib: StereoCalibration) -> StereoRig:
        """Take ``image_size``, ``K`` (both cameras), ``R``, ``T`` of a ``StereoCalibration``."""
        return cls(tuple(calib.image_size), np.asarray(calib.left.K, float), np.asarray(calib.right.K, float),
                   np.asarray(calib.R, float), np.asarray(calib.T, float).reshape(3))

    @property
    def right_centre(self) -> np.ndarray:
        """``c_r = -R^T T`` in the left frame."""
        return -self.R.T @ self.T

    @cached_property
    def _rows(self) -> _RigRows:
        """The rig's matrices in :func:`rowmat`'s layout, both cameras stacked (computed once)."""
        return _RigRows.of(self)


@dataclass(frozen=True)
class _RigRows:
    """Per-rig constants of :func:`triangulate`, left camera first on axis 1 (``M[i, c]`` is row
    ``i`` of camera ``c``'s matrix; ``np.repeat(M, n, axis=1)`` is the :func:`rowmat` matrix of
    a ``2n``-row batch: ``n`` left rows, then ``n`` right rows):

    - ``K`` (3, 2, 3): ``K_l``, ``K_r`` (``n_l = K^T l``, :func:`normalised_line`);
    - ``K_inv`` (3, 2, 3): ``K_l^-1``, ``K_r^-1`` (``l = K^-T n``, the image of a normal);
    - ``ray`` (3, 2, 3): ``K_l^-T``, ``K_r^-T R`` (viewing rays ``K_l^-1 p``, ``R^T K_r^-1 p``);
    - ``centre`` (3,): ``c_r = -R^T T``; ``baseline``: ``|T| > 0``.
    """

    K: np.ndarray
    K_inv: np.ndarray
    ray: np.ndarray
    centre: np.ndarray
    baseline: bool

    @classmethod
    def of(cls, rig: StereoRig) -> _RigRows:
        inv_l, inv_r = np.linalg.inv(rig.K_left), np.linalg.inv(rig.K_right)
        arrays = (np.stack([rig.K_left, rig.K_right], axis=1), np.stack([inv_l, inv_r], axis=1),
                  np.stack([inv_l.T, inv_r.T @ rig.R], axis=1), rig.right_centre)
        for a in arrays:
            a.setflags(write=False)
        return cls(*arrays, bool(np.linalg.norm(rig.T) > 0))

    def per_row(self, name: str, n: int) -> np.ndarray:
        """The (3, 2n, 3) :func:`rowmat` matrix of ``name`` for ``n`` left then ``n`` right rows."""
        return np.repeat(getattr(self, name), n, axis=1)


@dataclass(frozen=True)
class StereoReferences:
    """Per-frame results of :func:`triangulate` (leading axis ``N``; NaN where not ``ok``).

    - ``status``: ``'ok'``, ``'degenerate_planes'`` or ``'inconsistent_planes'``;
    - ``mass`` (N, 3): ``x_Mref``; ``axis`` (N, 3): unit direction of ``L_Mref``;
      ``view`` (N, 3): unit direction of ``L_Vref`` (from ``c_l`` to ``x_Mref``);
    - ``mass_raw`` (N, 3): the triangulated mass centre before projection onto ``L_Mref``;
      ``ray_gap`` (N,): distance between the two viewing rays (m); ``mass_offset`` (N,):
      distance of ``mass_raw`` from ``L_Mref`` (m);
    - ``plane_angle`` (N,): angle between the interpretation planes (rad); ``baseline_angle``
      (N,): the angle ``alpha`` the baseline subtends at ``mass_raw`` (rad);
    - ``left_reproj``/``right_reproj`` (N, 2): ``(theta, r)`` of ``L_Mref`` in each image;
      ``left_angle``/``right_angle`` (rad) and ``left_offset``/``right_offset`` (px): against
      the detected lines (offset at the detected mass centre).
    """

    status: np.ndarray
    mass: np.ndarray
    axis: np.ndarray
    view: np.ndarray
    mass_raw: np.ndarray
    ray_gap: np.ndarray
    mass_offset: np.ndarray
    plane_angle: np.ndarray
    baseline_angle: np.ndarray
    left_reproj: np.ndarray
    right_reproj: np.ndarray
    left_angle: np.ndarray
    left_offset: np.ndarray
    right_angle: np.ndarray
    right_offset: np.ndarray

    @property
    def ok(self) -> np.ndarray:
        return self.status == "ok"

    def __len__(self) -> int:
        return int(self.status.shape[0])


def _unit(v: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / np.linalg.norm(v, axis=-1, keepdims=True)


def orient_axis(d: np.ndarray) -> np.ndarray:
    """Flip unit directions ``d`` (..., 3) to the sign convention of the module docstring."""
    key = np.where(np.abs(d[..., 1]) >= 1e-9, -d[..., 1],
                   np.where(np.abs(d[..., 0]) >= 1e-9, d[..., 0], d[..., 2]))
    return np.where((key < 0)[..., None], -d, d)


def viewing_rays(rig: StereoRig, left_c: np.ndarray, right_c: np.ndarray) -> tuple[np.ndarray, ...]:
    """Origins and unit directions (left frame) of the rays through pixels ``left_c``, ``right_c`` (N, 2):
    ``K_l^-1 (u_l, v_l, 1)`` and ``R^T K_r^-1 (u_r, v_r, 1)`` (both cameras in one batch)."""
    n = left_c.shape[0]
    p = np.ones((2 * n, 3))
    p[:n, :2] = left_c
    p[n:, :2] = right_c
    d = _unit(rowmat(p, rig._rows.per_row("ray", n)))
    return np.zeros((n, 3)), d[:n], np.broadcast_to(rig._rows.centre, (n, 3)), d[n:]


def closest_point_of_rays(o1: np.ndarray, d1: np.ndarray, o2: np.ndarray,
                          d2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Midpoint of the closest points of two lines ``o + s d`` (unit ``d``), and their distance."""
    w = o1 - o2
    b = np.sum(d1 * d2, axis=-1)
    d = np.sum(d1 * w, axis=-1)
    e = np.sum(d2 * w, axis=-1)
    den = 1.0 - b * b
    with np.errstate(invalid="ignore", divide="ignore"):
        s = (b * e - d) / den
        t = (e - b * d) / den
    p1 = o1 + s[..., None] * d1
    p2 = o2 + t[..., None] * d2
    return 0.5 * (p1 + p2), np.linalg.norm(p1 - p2, axis=-1)


def triangulate(rig: StereoRig, left_line: np.ndarray, right_line: np.ndarray, left_c: np.ndarray,
                right_c: np.ndarray, *, min_plane_angle: float = MIN_PLANE_ANGLE,
                max_plane_ratio: float | None = MAX_PLANE_RATIO, reproject: bool = True) -> StereoReferences:
    """The 3D references of ``N`` stereo frames (see the module docstring, steps 1-7).

    ``left_line``/``right_line`` (N, 2): ``(theta, r)`` of the detected symmetry lines;
    ``left_c``/``right_c`` (N, 2): mass centres ``(cx, cy)``, all in undistorted pixels.
    Frames whose planes meet at less than ``min_plane_angle`` (rad) are ``degenerate_planes``,
    at more than ``max_plane_ratio`` times the baseline's angle at the mass centre
    ``inconsistent_planes``. ``reproject=False`` skips steps 6-7 (``view`` and the reprojection
    fields are NaN; everything else, the status included, is the same): what a consistency
    test needs, at about half the cost for small batches.
    """
    left_line = np.atleast_2d(np.asarray(left_line, dtype=float))
    right_line = np.atleast_2d(np.asarray(right_line, dtype=float))
    left_c = np.atleast_2d(np.asarray(left_c, dtype=float))
    right_c = np.atleast_2d(np.asarray(right_c, dtype=float))
    n = left_line.shape[0]
    if not rig._rows.baseline:
        raise GeometryError("the stereo rig has a zero baseline (T = 0): the two cameras coincide "
                            "and nothing can be triangulated")
    for name, a in (("right_line", right_line), ("left_c", left_c), ("right_c", right_c)):
        if a.shape != (n, 2):
            raise ValueError(f"{name}: expected shape ({n}, 2), got {a.shape}")
    # lines or centres far outside any image (r = 1e308 in a hand-edited file) overflow to
    # inf/NaN: such a frame ends degenerate_planes (or with NaN columns), without numpy warnings
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        return _triangulate(rig, left_line, right_line, left_c, right_c, min_plane_angle, max_plane_ratio,
                            reproject)


def _triangulate(rig: StereoRig, left_line: np.ndarray, right_line: np.ndarray, left_c: np.ndarray,
                 right_c: np.ndarray, min_plane_angle: float,
                 max_plane_ratio: float | None, reproject: bool = True) -> StereoReferences:
    n = left_line.shape[0]
    lines = np.concatenate([left_line, right_line])  # both cameras in one batch: left rows first
    centres = np.concatenate([left_c, right_c])

    # step 1: lines on the normalised image planes (unit normals of the interpretation planes
    # in each camera's own frame)
    nlr = normalised_line(lines[:, 0], lines[:, 1], rig._rows.per_row("K", n), rig.image_size)
    nl, nr = nlr[:n], nlr[n:]

    # steps 2-4 and 6 in CGA
    geo = _stereo_cga.meet_interpretation_planes(nl, nr, rig.R, rig.T)
    point, direction, plane_angle = geo.point, geo.direction, geo.plane_angle
    good = np.isfinite(plane_angle) & (plane_angle >= min_plane_angle)
    direction = orient_axis(direction)

    # step 5: mass centre
    o1, d1, o2, d2 = viewing_rays(rig, left_c, right_c)
    mass_raw, gap = closest_point_of_rays(o1, d1, o2, d2)
    a, b = o1 - mass_raw, o2 - mass_raw
    with np.errstate(invalid="ignore", divide="ignore"):
        cos_alpha = np.sum(a * b, axis=1) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
    alpha = np.arccos(np.clip(cos_alpha, -1.0, 1.0))
    consistent = np.ones(n, dtype=bool)
    if max_plane_ratio:
        consistent = ~(np.isfinite(alpha) & (plane_angle > max_plane_ratio * alpha))
    rel = mass_raw - point
    along = np.sum(rel * direction, axis=-1)
    mass = point + along[:, None] * direction
    mass_offset = np.linalg.norm(rel - along[:, None] * direction, axis=-1)

    # steps 6 and 7: L_Vref, and the reprojection of L_Mref into both images
    if reproject:
        view, pl, pr = _stereo_cga.view_and_image_lines(mass, point, direction, rig.R, rig.T)
        # l = K^-T n (image_lines.line_from_normalised, both cameras in one batch)
        l = rowmat(np.concatenate([pl, pr]), rig._rows.per_row("K_inv", n))
        t, r = line_from_pixel(l, rig.image_size)
        a, o = line_angle_offset(lines[:, 0], lines[:, 1], t, r, centres[:, 0], centres[:, 1], rig.image_size)
    else:
        view = np.full((n, 3), np.nan)
        t = r = a = o = np.full(2 * n, np.nan)
    lt, lr, rt, rr = t[:n], r[:n], t[n:], r[n:]
    la, lo, ra, ro = a[:n], o[:n], a[n:], o[n:]

    status = np.where(good, np.where(consistent, "ok", INCONSISTENT), DEGENERATE).astype(object)
    good = good & consistent

    def m(a: np.ndarray) -> np.ndarray:
        mask = good if a.ndim == 1 else good[:, None]
        return np.where(mask, a, np.nan)

    return StereoReferences(
        status=status, mass=m(mass), axis=m(direction), view=m(view), mass_raw=mass_raw,
        ray_gap=gap, mass_offset=m(mass_offset), plane_angle=plane_angle, baseline_angle=alpha,
        left_reproj=m(np.stack([lt, lr], axis=1)), right_reproj=m(np.stack([rt, rr], axis=1)),
        left_angle=m(la), left_offset=m(lo), right_angle=m(ra), right_offset=m(ro),
    )


def transferred_line(rig: StereoRig, side: str, other_line: np.ndarray,
                     centre: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The image line in camera ``side`` most consistent with the other camera's line: ``(theta, r)``.

    Of the planes through the camera centre and the viewing ray of ``centre`` (the mass centre
    in this image, pixels (N, 2)), the one closest in dihedral angle to the other camera's
    interpretation plane (normal ``n_o``, carried into this camera's frame: ``R^T n_r`` for the
    left camera, ``R n_l`` for the right) has the normal ``n_o - (n_o . u) u`` (``u`` the unit
    ray). Its image is the centre of the window in which the true line must lie: a wrong line
    makes the plane angle exceed ``max_plane_ratio * alpha``, a correct one cannot.
    """
    other_line = np.atleast_2d(np.asarray(other_line, dtype=float))
    centre = np.atleast_2d(np.asarray(centre, dtype=float))
    if side == "left":
        n_o = rowmat(normalised_line(other_line[:, 0], other_line[:, 1], rig.K_right, rig.image_size), rig.R)
        K = rig.K_left
    elif side == "right":
        n_o = rowmat(normalised_line(other_line[:, 0], other_line[:, 1], rig.K_left, rig.image_size), rig.R.T)
        K = rig.K_right
    else:
        raise ValueError(f"side must be 'left' or 'right', got {side!r}")
    ones = np.ones((centre.shape[0], 1))
    u = _unit(rowmat(np.concatenate([centre, ones], axis=1), np.linalg.inv(K).T))
    n = n_o - np.sum(n_o * u, axis=1, keepdims=True) * u
    return line_from_normalised(n, K, rig.image_size)
