"""The CGA steps of :mod:`cgavs.vision.stereo` (eqs. 21-31, misprints fixed), batched over frames.

Conventions are those of :mod:`cgavs.cga` (docs/cga.md): ``einf = e4 + e5``, ``e0 = (e5 - e4)/2``,
OPNS = outer product of points (the paper's starred entities), IPNS = ``undual(OPNS)``, the
meet of two IPNS planes is their outer product (eq. 28).

- Eq. (21), fixed: the image line as the OPNS line ``L* = Q0 ^ Q1 ^ einf`` of the normalised
  image plane ``z = 1`` (``Q = up(q)``; ``q0`` the foot of the perpendicular from the principal
  point, ``q1 = q0 + `` the line's unit direction).
- Eqs. (22)-(25): ``L_l = L``, ``c_l = e0``; ``M = motor_from_rt(R^T, -R^T T)`` maps right-frame
  coordinates to the left frame (``X_l = R^T (X_r - T)``), ``L_r = M L M~``, ``c_r = M e0 M~``.
- Eqs. (26)-(27): ``pi* = c ^ L*`` (OPNS planes), ``pi = undual(pi*)`` normalised
  (``pi = n + delta einf``, ``|n| = 1``).
- Eq. (28): ``L_Mref = pi_l ^ pi_r`` (IPNS line). For unit planes ``|L_Mref| = sin(angle)``, the
  degeneracy measure.
- Eq. (29): ``L_Vref* = x_Mref ^ c_l ^ einf``; its Plücker direction points from ``x_Mref`` to
  ``c_l``, so the reported view direction is its negative (from the camera to the object).
- Eqs. (30)-(31), as a perspective projection: the plane ``c ^ L_Mref*`` through the camera
  centre, carried into each camera's frame (``M~`` for the right one); its normal is the image
  line on ``z = 1``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cgavs import cga


@dataclass(frozen=True)
class MeetResult:
    """``L_Mref``: its IPNS bivector, point nearest the left camera centre, unit direction and the
    angle (rad) between the two interpretation planes."""

    line: cga.Multivector
    point: np.ndarray
    direction: np.ndarray
    plane_angle: np.ndarray


def image_line_opns(n: np.ndarray) -> cga.Multivector:
    """Eq. (21) fixed: the OPNS line ``Q0 ^ Q1 ^ einf`` of ``n . (x, y, 1) = 0`` on ``z = 1``."""
    n = np.asarray(n, dtype=float)
    a, b, c = n[..., 0], n[..., 1], n[..., 2]
    s2 = a * a + b * b
    s = np.sqrt(s2)
    q0 = np.stack([-c * a / s2, -c * b / s2, np.ones_like(a)], axis=-1)
    q1 = q0 + np.stack([-b / s, a / s, np.zeros_like(a)], axis=-1)
    return cga.line_from_points(q0, q1)


_MOTORS: dict[bytes, cga.Multivector] = {}


def camera_motor(R: np.ndarray, T: np.ndarray) -> cga.Multivector:
    """``M`` with ``M(up(X_r)) = up(R^T (X_r - T))``: right-camera coordinates to the left frame.

    ``R``, ``T``: OpenCV stereo extrinsics (``X_r = R X_l + T``); eqs. (22)-(25). The one place
    this motor is built (``cgavs.vision.stereo.camera_motor``; the calibration file's ``motor``
    is written from it). Cached per calibration (a run triangulates many chunks with the same
    rig), so the result is read-only.
    """
    R = np.ascontiguousarray(R, dtype=float)
    T = np.ascontiguousarray(T, dtype=float).reshape(3)
    key = R.tobytes() + T.tobytes()
    M = _MOTORS.get(key)
    if M is None:
        if len(_MOTORS) > 16:
            _MOTORS.clear()
        M = _MOTORS[key] = cga.motor_from_rt(R.T, -R.T @ T)
        M.values.setflags(write=False)
    return M


def interpretation_plane(centre: cga.Multivector, line_opns: cga.Multivector) -> cga.Multivector:
    """Eqs. (26)-(27): ``pi = undual(c ^ L*)``, normalised to a unit normal (IPNS ``n + delta einf``)."""
    return (centre ^ line_opns).undual().normalized()


def meet_interpretation_planes(nl: np.ndarray, nr: np.ndarray, R: np.ndarray, T: np.ndarray) -> MeetResult:
    """Eqs. (21)-(28): ``L_Mref`` from the normalised image lines ``nl`` (left) and ``nr`` (right,
    in the right camera's frame), arrays (N, 3)."""
    M = camera_motor(R, T)
    c_l = cga.e0
    c_r = M(cga.e0)
    L_l = image_line_opns(nl)
    L_r = M(image_line_opns(nr))
    pi_l = interpretation_plane(c_l, L_l)
    pi_r = interpretation_plane(c_r, L_r)
    L = cga.meet_planes(pi_l, pi_r)
    sin_angle = np.sqrt(np.abs(L.norm2()))  # |d| of d Ie + m ^ einf, unit planes
    d, m = cga.line_plucker(L)
    point = np.cross(d, m)  # closest point to c_l = origin, d x m
    return MeetResult(L, point, d, np.arcsin(np.clip(sin_angle, 0.0, 1.0)))


def view_line_direction(mass: np.ndarray) -> np.ndarray:
    """Eq. (29): direction of ``L_Vref* = x_Mref ^ c_l ^ einf``, reported from ``c_l`` to ``x_Mref``."""
    L_v = cga.up(mass) ^ cga.e0 ^ cga.einf
    d, _m = cga.line_plucker(L_v)
    return -d


def interpretation_normals(point: np.ndarray, direction: np.ndarray, R: np.ndarray,
                           T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eqs. (30)-(31) as perspective projections: the normals, in each camera's own frame, of the
    planes through the camera centre and ``L_Mref`` (= the image lines on ``z = 1``)."""
    M = camera_motor(R, T)
    L = cga.line_from_points(point, point + direction)  # L_Mref*, OPNS
    pl = (cga.e0 ^ L).undual()
    pr = ~M * (M(cga.e0) ^ L).undual() * M  # the plane in the right camera's frame
    nl, _dl = cga.plane_normal_distance(pl)
    nr, _dr = cga.plane_normal_distance(pr)
    return nl, nr
