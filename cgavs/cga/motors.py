"""Fast path: rigid motors as compact ``(..., 8)`` coefficient arrays.

A Euclidean motor lives in an 8-dimensional subalgebra; its compact coefficients are, in order
(``MOTOR_BLADES``)::

    M = s + b12 e12 + b13 e13 + b23 e23 + t1 e1∞ + t2 e2∞ + t3 e3∞ + p e123∞,   e_i∞ = e_i ∧ einf

The rotor part ``(s, b12, b13, b23)`` is the quaternion ``(w, x, y, z) = (s, -b23, b13, -b12)``
of the rotation. Compact lines are Plücker ``(d, m)`` (..., 6), ``L = d Ie + m ∧ einf``
(moment ``m = p x d``); compact planes ``(n, delta)`` (..., 4), ``P = n + delta einf``
(the plane ``n·x = delta``); points are Euclidean ``(..., 3)``.

Kernels (``_generated.py``) are straight-line numpy derived from the Cayley table, batched over
leading axes with broadcasting (one motor and 100k points, or 100k of each). Sandwiches divide by
the rotor norm ``M ~M`` so unnormalised motors act as rigid motions too.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from . import _generated as g
from . import _tables as t
from .multivector import Multivector

MOTOR_BLADES: tuple[str, ...] = ("1", "e12", "e13", "e23", "e1inf", "e2inf", "e3inf", "e123inf")

# 32 <-> 8 conversion matrices
_TO32 = np.zeros((8, 32))
_FROM32 = np.zeros((32, 8))
for _k, _names in enumerate(
    [("1",), ("e12",), ("e13",), ("e23",), ("e14", "e15"), ("e24", "e25"), ("e34", "e35"),
     ("e1234", "e1235")]
):  # import-time table construction
    for _n in _names:
        _TO32[_k, t.BLADE_INDEX[_n]] = 1.0
        _FROM32[t.BLADE_INDEX[_n], _k] = 1.0 / len(_names)

_EYE8 = np.eye(8)
_REV8 = np.array([1.0, -1, -1, -1, -1, -1, -1, 1])
IDENTITY_MOTOR = _EYE8[0].copy()
for _a in (_TO32, _FROM32, _EYE8, _REV8, IDENTITY_MOTOR):  # module constants are read-only
    _a.setflags(write=False)


def _split(a: np.ndarray, k: int, name: str) -> list:
    """Components of a trailing-axis array as contiguous rows (floats for a single item)."""
    a = np.asarray(a, dtype=np.float64)
    if a.ndim == 0 or a.shape[-1] != k:
        raise ValueError(f"{name} needs a trailing axis of {k}, got shape {a.shape}")
    if a.ndim == 1:
        return a.tolist()
    return list(np.ascontiguousarray(np.moveaxis(a, -1, 0)))


def _join(cols: tuple) -> np.ndarray:
    return np.stack(np.broadcast_arrays(*cols), axis=-1)


def _single(a: np.ndarray, b: np.ndarray, ka: int, kb: int) -> bool:
    return a.shape == (ka,) and b.shape == (kb,)


def _join_cm(cols: tuple) -> np.ndarray:
    return np.stack(np.broadcast_arrays(*cols), axis=0)


class RigidTransform(NamedTuple):
    """``x -> R x + t``: ``R`` (..., 3, 3), ``t`` (..., 3)."""

    R: np.ndarray
    t: np.ndarray


def motor_array(M: Multivector) -> np.ndarray:
    """Compact ``(..., 8)`` coefficients of a motor multivector (other blades are dropped;
    ``e_i∞`` coefficients are read as the mean of the ``e_i4`` and ``e_i5`` ones)."""
    return M.values @ _FROM32


def motor_multivector(m: np.ndarray) -> Multivector:
    """``Multivector`` of compact motor coefficients ``(..., 8)``."""
    return Multivector(np.asarray(m, dtype=np.float64) @ _TO32)


def motor_product(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Geometric product ``a * b`` of compact motors ``(..., 8)`` (batch axes broadcast).

    ``M = motor_product(M1, M2)`` applies ``M2`` first, then ``M1`` (``M X ~M``).
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if _single(a, b, 8, 8):  # per-call path: plain float arithmetic
        return np.array(g.motor_product(*a.tolist(), *b.tolist()))
    return _join(g.motor_product(*_split(a, 8, "a"), *_split(b, 8, "b")))


def motor_reverse(m: np.ndarray) -> np.ndarray:
    """Reverse ``~M`` of compact motors (the inverse of a normalised motor)."""
    return np.asarray(m, dtype=np.float64) * _REV8


def motor_normalize(m: np.ndarray) -> np.ndarray:
    """Normalised motor with ``M ~M = 1`` exactly (also the e123∞ part).

    ``M ~M = a + b e123∞`` (a dual number: e123∞ squares to 0 and commutes with every motor),
    so ``M (a + b e123∞)^(-1/2) = M (a^(-1/2) - b/2 a^(-3/2) e123∞)``.
    """
    m = np.asarray(m, dtype=np.float64)
    mm = motor_product(m[None] if m.ndim == 1 else m, motor_reverse(m))
    a, b = mm[..., 0], mm[..., 7]
    f = np.zeros(mm.shape)
    f[..., 0] = a**-0.5
    f[..., 7] = -0.5 * b * a**-1.5
    out = motor_product(m[None] if m.ndim == 1 else m, f)
    return out[0] if m.ndim == 1 else out


def motor_cumprod(m: np.ndarray) -> np.ndarray:
    """Prefix products along axis -2: ``out[..., j, :] = m[..., 0, :] * ... * m[..., j, :]``.

    For a serial chain ``(..., n_joints, 8)`` (eq. 16: ``M_1 M_2 ... M_j``). Works component-
    major inside (one transpose in, one out); loops over the joint axis only.
    """
    m = np.asarray(m, dtype=np.float64)
    if m.ndim < 2 or m.shape[-1] != 8:
        raise ValueError(f"motor_cumprod needs (..., n, 8), got shape {m.shape}")
    cm = np.ascontiguousarray(np.moveaxis(m, (-1, -2), (0, 1)))  # (8, n, ...)
    out = np.empty_like(cm)
    acc = tuple(cm[:, 0])
    out[:, 0] = cm[:, 0]
    for j in range(1, cm.shape[1]):
        acc = g.motor_product(*acc, *cm[:, j])
        out[:, j] = np.stack(np.broadcast_arrays(*acc))
    return np.ascontiguousarray(np.moveaxis(out, (0, 1), (-1, -2)))


def apply_motor_to_points(m: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Euclidean points ``down(M up(x) ~M)`` = ``R x + t``: motors (..., 8), points (..., 3)."""
    m = np.asarray(m, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    if _single(m, x, 8, 3):
        return np.array(g.sandwich_points(*m.tolist(), *x.tolist()))
    return _join(g.sandwich_points(*_split(m, 8, "motor"), *_split(x, 3, "points")))


def apply_motor_to_lines(m: np.ndarray, lines: np.ndarray) -> np.ndarray:
    """Plücker lines ``(d, m)`` (..., 6) moved by ``M L ~M``: ``(R d, R m + t x R d)``."""
    m = np.asarray(m, dtype=np.float64)
    lines = np.asarray(lines, dtype=np.float64)
    if _single(m, lines, 8, 6):
        return np.array(g.sandwich_lines(*m.tolist(), *lines.tolist()))
    return _join(g.sandwich_lines(*_split(m, 8, "motor"), *_split(lines, 6, "lines")))


def apply_motor_to_planes(m: np.ndarray, planes: np.ndarray) -> np.ndarray:
    """Planes ``(n, delta)`` (..., 4) moved by ``M P ~M``: ``(R n, delta + (R n)·t)``."""
    m = np.asarray(m, dtype=np.float64)
    planes = np.asarray(planes, dtype=np.float64)
    if _single(m, planes, 8, 4):
        return np.array(g.sandwich_planes(*m.tolist(), *planes.tolist()))
    return _join(g.sandwich_planes(*_split(m, 8, "motor"), *_split(planes, 4, "planes")))


def motor_array_to_rt(m: np.ndarray) -> RigidTransform:
    """Rotation matrices ``(..., 3, 3)`` and translations ``(..., 3)`` with ``x -> R x + t``."""
    m = np.asarray(m, dtype=np.float64)
    w, x, y, z = m[..., 0], -m[..., 3], m[..., 2], -m[..., 1]
    n2 = w * w + x * x + y * y + z * z
    R = np.stack(
        [
            w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z,
        ],
        axis=-1,
    ).reshape(*m.shape[:-1], 3, 3) / n2[..., None, None]
    tvec = apply_motor_to_points(m, np.zeros(3))
    return RigidTransform(R, tvec)


def motor_array_from_rt(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Compact motor ``M = T R`` (translator after rotor) with ``M(x) = R x + t``.

    ``R`` (..., 3, 3) must be a rotation (it is not re-orthogonalised; the quaternion is
    normalised). The scalar part is made >= 0.
    """
    R = np.asarray(R, dtype=np.float64)
    tv = np.asarray(t, dtype=np.float64)
    q = _quat_from_matrix(R)  # (..., 4) w x y z
    rot = np.zeros((*q.shape[:-1], 8))
    rot[..., 0] = q[..., 0]
    rot[..., 1] = -q[..., 3]
    rot[..., 2] = q[..., 2]
    rot[..., 3] = -q[..., 1]
    trans = np.zeros((*tv.shape[:-1], 8))
    trans[..., 0] = 1.0
    trans[..., 4:7] = -0.5 * tv
    return motor_product(trans, rot)


def _quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """Unit quaternions (w, x, y, z), w >= 0, of rotation matrices (Shepperd's method)."""
    r00, r01, r02 = R[..., 0, 0], R[..., 0, 1], R[..., 0, 2]
    r10, r11, r12 = R[..., 1, 0], R[..., 1, 1], R[..., 1, 2]
    r20, r21, r22 = R[..., 2, 0], R[..., 2, 1], R[..., 2, 2]
    cand = np.stack(
        [
            np.stack([1 + r00 + r11 + r22, r21 - r12, r02 - r20, r10 - r01], axis=-1),
            np.stack([r21 - r12, 1 + r00 - r11 - r22, r01 + r10, r02 + r20], axis=-1),
            np.stack([r02 - r20, r01 + r10, 1 - r00 + r11 - r22, r12 + r21], axis=-1),
            np.stack([r10 - r01, r02 + r20, r12 + r21, 1 - r00 - r11 + r22], axis=-1),
        ],
        axis=-2,
    )  # row k = 4 q_k q
    diag = np.stack([cand[..., 0, 0], cand[..., 1, 1], cand[..., 2, 2], cand[..., 3, 3]], -1)
    k = np.argmax(diag, axis=-1)
    q = np.take_along_axis(cand, k[..., None, None], axis=-2)[..., 0, :]
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0, -q, q)


def bivector_exp(B: np.ndarray) -> np.ndarray:
    """``exp(B)`` of compact line bivectors ``B = [b12, b13, b23, c1, c2, c3]`` (..., 6),
    ``B = b12 e12 + b13 e13 + b23 e23 + c ∧ einf``, as compact motors (..., 8).

    Closed form (``b² = -phi²``, ``c ∧ einf`` nilpotent): split ``c = c_par + c_perp`` along the
    rotation axis ``a = (b23, -b13, b12)`` (``b = a Ie``); ``c_par`` commutes with ``b``,
    ``c_perp`` anticommutes, so

        exp(B) = R + R c_par∞ + sinc(phi) c_perp∞,   R = cos(phi) + sinc(phi) b.

    Exact for pure translations (``b = 0`` gives ``1 + c ∧ einf``) and for tiny angles
    (``sinc`` via ``np.sinc``, no division by ``phi``).
    """
    B = np.asarray(B, dtype=np.float64)
    b = B[..., :3]
    v = B[..., 3:]
    phi = np.sqrt(np.sum(b * b, axis=-1))
    sinc = np.sinc(phi / np.pi)
    a = np.stack([b[..., 2], -b[..., 1], b[..., 0]], axis=-1)
    aa = np.sum(a * a, axis=-1)
    va = np.sum(v * a, axis=-1)
    k = np.divide(va, aa, out=np.zeros_like(va), where=aa > 0)
    v_par = k[..., None] * a
    v_perp = v - v_par
    rot = np.zeros((*B.shape[:-1], 8))
    rot[..., 0] = np.cos(phi)
    rot[..., 1:4] = sinc[..., None] * b
    cpar = np.zeros_like(rot)
    cpar[..., 4:7] = v_par
    out = rot + motor_product(rot, cpar)
    out[..., 4:7] += sinc[..., None] * v_perp
    return out


def motor_log(m: np.ndarray) -> np.ndarray:
    """Compact bivector ``B`` (..., 6) with ``exp(B) = M`` for motors (..., 8).

    ``M`` is normalised first. Rotor part ``cos(phi) + sin(phi) b̂`` with ``phi = atan2(|b|,
    s)`` in ``[0, pi]`` (``phi`` is half the rotation angle); inverting ``bivector_exp``:
    ``alpha = cos(phi) (â·t) + sin(phi) p`` (translation along the axis), ``c_perp = t_perp /
    sinc(phi)``. Pure translations (``b = 0``) give ``B = t ∧ einf``. At ``phi = pi`` exactly
    (``M = -1 + ...``, rotation by 2 pi) the axis is taken along the translation.
    """
    m = motor_normalize(np.asarray(m, dtype=np.float64))
    s = m[..., 0]
    bv = m[..., 1:4]
    tv = m[..., 4:7]
    p = m[..., 7]
    sb = np.sqrt(np.sum(bv * bv, axis=-1))
    phi = np.arctan2(sb, s)
    a = np.stack([bv[..., 2], -bv[..., 1], bv[..., 0]], axis=-1)
    safe = sb > 0
    a_hat = np.divide(a, sb[..., None], out=np.zeros_like(a), where=safe[..., None])
    # degenerate M = -1 + ...: axis along the translation (or e3)
    tn = np.sqrt(np.sum(tv * tv, axis=-1))
    t_hat = np.divide(tv, tn[..., None], out=np.zeros_like(tv), where=(tn > 0)[..., None])
    t_hat[..., 2] = np.where(tn > 0, t_hat[..., 2], 1.0)
    flip = ~safe & (s < 0)
    a_hat = np.where(flip[..., None], t_hat, a_hat)
    cphi, sphi = np.cos(phi), np.sin(phi)
    at = np.sum(a_hat * tv, axis=-1)
    alpha = cphi * at + sphi * p
    t_perp = tv - at[..., None] * a_hat
    sinc = np.sinc(phi / np.pi)
    c_perp = np.divide(t_perp, sinc[..., None], out=np.zeros_like(t_perp),
                       where=(sinc != 0)[..., None])
    b_hat = np.stack([a_hat[..., 2], -a_hat[..., 1], a_hat[..., 0]], axis=-1)  # (b12,b13,b23)
    out = np.empty((*m.shape[:-1], 6))
    out[..., :3] = phi[..., None] * b_hat
    out[..., 3:] = alpha[..., None] * a_hat + c_perp
    return out


def line_motor(lines: np.ndarray, angle: np.ndarray | float) -> np.ndarray:
    """Compact motor ``exp(-angle/2 L̂)`` (eq. 15) about Plücker lines ``(d, m)`` (..., 6).

    ``L̂ = (d Ie + m ∧ einf)/|d|``: a right-handed rotation by ``angle`` about the directed line
    (a screw with zero pitch). Batched over ``lines`` and ``angle`` (broadcast).
    """
    lines = np.asarray(lines, dtype=np.float64)
    ang = np.asarray(angle, dtype=np.float64)
    d = lines[..., :3]
    mo = lines[..., 3:]
    nd = np.sqrt(np.sum(d * d, axis=-1))
    f = (-0.5 * ang / nd)[..., None]
    B = np.concatenate([f * np.stack([d[..., 2], -d[..., 1], d[..., 0]], axis=-1), f * mo], -1)
    return bivector_exp(B)


# ---------------------------------------------------------------------- component-major API
def motor_product_cm(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``motor_product`` on component-major arrays: ``a``, ``b`` (8, ...) -> (8, ...).

    The fastest layout for big batches (each component a contiguous row, no transposes).
    """
    return _join_cm(g.motor_product(*a, *b))


def apply_motor_to_points_cm(m: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``apply_motor_to_points`` on component-major arrays: m (8, ...), x (3, ...) -> (3, ...)."""
    return _join_cm(g.sandwich_points(*m, *x))


def apply_motor_to_lines_cm(m: np.ndarray, lines: np.ndarray) -> np.ndarray:
    """``apply_motor_to_lines`` component-major: m (8, ...), lines (6, ...) -> (6, ...)."""
    return _join_cm(g.sandwich_lines(*m, *lines))


def apply_motor_to_planes_cm(m: np.ndarray, planes: np.ndarray) -> np.ndarray:
    """``apply_motor_to_planes`` component-major: m (8, ...), planes (4, ...) -> (4, ...)."""
    return _join_cm(g.sandwich_planes(*m, *planes))
