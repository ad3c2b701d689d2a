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

Batching: both cameras' lines and planes, and ``L_Vref*`` with ``L_Mref*``, go through the
product engine as one batch each (it computes every item by the same float operations whatever
it is batched with), and the per-calibration constants (``M``, ``~M``, ``c_r``) are built once
(:func:`camera_pair`).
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


@dataclass(frozen=True)
class CameraPair:
    """The per-calibration constants of eqs. (22)-(25), built once per rig (read-only values).

    ``M`` maps right-camera coordinates to the left frame, ``M_rev = ~M``, ``c_r = M e0 M~`` the
    right camera centre (``c_l = e0``), and ``centres`` the stacked ``(c_l, c_r)`` (2, 32): both
    cameras' planes are built in one batch of ``2N`` items, left frames first (the product
    engine computes every item by the same float operations whatever it is batched with).
    """

    M: cga.Multivector
    M_rev: cga.Multivector
    c_r: cga.Multivector
    centres: np.ndarray

    def centres_for(self, n: int) -> cga.Multivector:
        """``(c_l, ..., c_l, c_r, ..., c_r)``: ``n`` of each, the batch of :meth:`planes`."""
        return cga.Multivector(np.repeat(self.centres.T, n, axis=1).T)

    def planes(self, lines_opns: cga.Multivector) -> cga.Multivector:
        """Eqs. (26)-(27) for ``2N`` OPNS lines (``N`` left, then ``N`` right, all in the left
        frame): ``[pi_l; pi_r] = undual(c ^ L*)``, not normalised."""
        return (self.centres_for(lines_opns.shape[0] // 2) ^ lines_opns).undual()


_PAIRS: dict[bytes, CameraPair] = {}


def camera_pair(R: np.ndarray, T: np.ndarray) -> CameraPair:
    """The :class:`CameraPair` of OpenCV extrinsics ``R``, ``T``, cached per calibration (a run
    triangulates many chunks with the same rig)."""
    R = np.ascontiguousarray(R, dtype=float)
    T = np.ascontiguousarray(T, dtype=float).reshape(3)
    key = R.tobytes() + T.tobytes()
    pair = _PAIRS.get(key)
    if pair is None:
        if len(_PAIRS) > 16:
            _PAIRS.clear()
        M = cga.motor_from_rt(R.T, -R.T @ T)
        M_rev = ~M
        c_r = M * cga.e0 * M_rev
        centres = np.stack([cga.e0.values, c_r.values])
        for a in (M.values, M_rev.values, c_r.values, centres):
            a.setflags(write=False)
        pair = _PAIRS[key] = CameraPair(M, M_rev, c_r, centres)
    return pair


def camera_motor(R: np.ndarray, T: np.ndarray) -> cga.Multivector:
    """``M`` with ``M(up(X_r)) = up(R^T (X_r - T))``: right-camera coordinates to the left frame.

    ``R``, ``T``: OpenCV stereo extrinsics (``X_r = R X_l + T``); eqs. (22)-(25). The one place
    this motor is built (``cgavs.vision.stereo.camera_motor``; the calibration file's ``motor``
    is written from it). Cached per calibration (:func:`camera_pair`), so the result is read-only.
    """
    return camera_pair(R, T).M


def _cat(*values: np.ndarray) -> cga.Multivector:
    """The multivectors of the coefficient arrays ``values`` (each (n_i, 32)) as one batch,
    component-major like the big-batch products' results (whose kernels read component rows)."""
    return cga.Multivector(np.concatenate([v.T for v in values], axis=1).T)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a x b`` of (N, 3) rows: the products and differences of ``np.cross``, without its
    axis handling (same floats)."""
    a0, a1, a2 = a[:, 0], a[:, 1], a[:, 2]
    b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


#: Up to this many frames both cameras (and L_Vref* with L_Mref*) go through the product engine
#: as one batch of 2N: small batches cost per call, not per item. Bigger ones run the generated
#: kernels, whose cost grows with the union of the stacked items' blade patterns (the left
#: camera's entities are sparser), so they are computed per camera (same floats either way).
STACK_MAX_FRAMES = 63


def _two_planes(cam: CameraPair, L_l: cga.Multivector, L_r: cga.Multivector,
                normalise: bool) -> tuple[cga.Multivector, cga.Multivector]:
    """Eqs. (26)-(27) for both cameras: ``pi_l = undual(c_l ^ L_l)``, ``pi_r = undual(c_r ^ L_r)``
    (OPNS lines in the left frame), normalised to unit normals if ``normalise``."""
    n = L_l.shape[0]
    if n <= STACK_MAX_FRAMES:
        pi = cam.planes(_cat(L_l.values, L_r.values))
        pi = pi.normalized() if normalise else pi
        return pi[:n], pi[n:]
    pl, pr = (cga.e0 ^ L_l).undual(), (cam.c_r ^ L_r).undual()
    return (pl.normalized(), pr.normalized()) if normalise else (pl, pr)


def meet_interpretation_planes(nl: np.ndarray, nr: np.ndarray, R: np.ndarray, T: np.ndarray) -> MeetResult:
    """Eqs. (21)-(28): ``L_Mref`` from the normalised image lines ``nl`` (left) and ``nr`` (right,
    in the right camera's frame), arrays (N, 3).

    ``L`` of ``[nl; nr]`` (eq. 21, one batch), the right half carried to the left frame
    (``L_r = M L M~``), then ``pi_l``, ``pi_r`` (:func:`_two_planes`) and their meet.
    """
    cam = camera_pair(R, T)
    n = nl.shape[0]
    L = image_line_opns(np.concatenate([nl, nr]))  # eq. (21), both cameras
    L_r = cam.M * L[n:] * cam.M_rev  # eqs. (24)-(25); L_l = L (eq. 22)
    pi_l, pi_r = _two_planes(cam, L[:n], L_r, normalise=True)  # eqs. (26)-(27)
    L = pi_l ^ pi_r  # eq. (28), the meet of IPNS planes (cga.meet_planes)
    sin_angle = np.sqrt(np.abs(L.norm2()))  # |d| of d Ie + m ^ einf, unit planes
    d, m = cga.line_plucker(L)
    point = _cross(d, m)  # closest point to c_l = origin, d x m
    return MeetResult(L, point, d, np.arcsin(np.clip(sin_angle, 0.0, 1.0)))


def view_and_image_lines(mass: np.ndarray, point: np.ndarray, direction: np.ndarray, R: np.ndarray,
                         T: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eqs. (29)-(31): the direction of ``L_Vref``, and the image lines of ``L_Mref``.

    - Eq. (29): ``L_Vref* = x_Mref ^ c_l ^ einf``; reported from ``c_l`` to ``x_Mref`` (the
      negative of its Plücker direction).
    - Eqs. (30)-(31) as perspective projections: the normals, in each camera's own frame, of the
      planes through the camera centre and ``L_Mref* = up(p) ^ up(p + d) ^ einf`` (= the image
      lines on ``z = 1``): ``pi = undual(c ^ L_Mref*)`` (:func:`_two_planes`), ``pi_r`` carried
      into the right camera's frame by ``M~ pi_r M``.

    Up to ``STACK_MAX_FRAMES`` frames ``L_Vref*`` and ``L_Mref*`` are one batch of outer
    products. Returns ``(view (N, 3), n_l (N, 3), n_r (N, 3))``.
    """
    cam = camera_pair(R, T)
    n = point.shape[0]
    P = cga.up(np.concatenate([mass, point, point + direction]))
    if n <= STACK_MAX_FRAMES:
        second = _cat(np.broadcast_to(cga.e0.values, (n, cga.e0.values.shape[0])), P.values[2 * n:])
        lines = P[:2 * n] ^ second ^ cga.einf  # [L_Vref*; L_Mref*], OPNS
        L_v, L = lines[:n], lines[n:]
    else:
        L_v, L = P[:n] ^ cga.e0 ^ cga.einf, P[n:2 * n] ^ P[2 * n:] ^ cga.einf
    d, _m = cga.line_plucker(L_v)
    pl, pr = _two_planes(cam, L, L, normalise=False)
    pr = cam.M_rev * pr * cam.M  # the plane in the right camera's frame
    normals, _d = cga.plane_normal_distance(_cat(pl.values, pr.values))
    return -d, normals[:n], normals[n:]
