"""Versors of CGA G(4,1): translators, rotors, motors; exp and log; sandwich application.

Sign conventions (kept everywhere, see docs/cga.md):

* Translator ``T = 1 - t einf/2 = exp(-t einf/2)``: ``T X ~T`` moves by ``+t``. (The paper's
  eq. 10 ``1 + a einf/2`` moves by ``-a`` in this basis.)
* Rotor ``R = cos(θ/2) - sin(θ/2) n Ie = exp(-θ/2 n Ie)`` (eq. 12 with ``l = n Ie``): a
  right-handed rotation by ``θ`` about the unit axis ``n``.
* Motor about a line ``M = T R ~T = cos(θ/2) - sin(θ/2) L = exp(-θ/2 L)`` (eqs. 13, 15) with the
  normalised IPNS line ``L = d Ie + m ^ einf``: right-handed rotation by ``θ`` about ``L``.
* ``motor_from_rt(R, t) = T_t R_R`` so that ``M up(x) ~M = up(R x + t)``.
* Application ``M(X) = M X ~M`` (eq. 14) for every entity.
"""

from __future__ import annotations

import numpy as np

from . import _tables as t
from . import motors as mo
from .entities import _vec3, einf, line_plucker
from .multivector import Multivector

_BIV_COMPACT = [t.BLADE_INDEX[n] for n in ("e12", "e13", "e23")]
_I4 = [t.BLADE_INDEX[f"e{i}4"] for i in (1, 2, 3)]
_I5 = [t.BLADE_INDEX[f"e{i}5"] for i in (1, 2, 3)]
_OTHER_BIV = [
    i for i in range(t.N_BLADES)
    if t.GRADES[i] == 2 and i not in _BIV_COMPACT + _I4 + _I5
]  # e45


def translator(tvec: np.ndarray | list) -> Multivector:
    """Translator ``T = 1 - t einf/2`` (eq. 10 with the sign for this basis): moves by ``+t``."""
    tv = _vec3(tvec, "t")
    m = np.zeros((*tv.shape[:-1], 8))
    m[..., 0] = 1.0
    m[..., 4:7] = -0.5 * tv
    return mo.motor_multivector(m)


def rotor(axis: np.ndarray | list, angle: np.ndarray | float) -> Multivector:
    """Rotor ``R = cos(θ/2) - sin(θ/2) n Ie`` (eq. 12), right-handed about unit ``n``.

    ``n Ie = n1 e23 - n2 e13 + n3 e12`` (``axis`` is normalised).
    """
    n = _vec3(axis, "axis")
    n = n / np.linalg.norm(n, axis=-1, keepdims=True)
    th = np.asarray(angle, dtype=np.float64)
    c, s = np.cos(th / 2), np.sin(th / 2)
    shape = np.broadcast_shapes(n.shape[:-1], th.shape)
    m = np.zeros((*shape, 8))
    m[..., 0] = c
    m[..., 1] = -s * n[..., 2]
    m[..., 2] = s * n[..., 1]
    m[..., 3] = -s * n[..., 0]
    return mo.motor_multivector(m)


def motor_from_line(L: Multivector, angle: np.ndarray | float) -> Multivector:
    """Motor ``M = exp(-angle/2 L̂)`` (eq. 15) about the (normalised) IPNS or OPNS line ``L``.

    A right-handed rotation by ``angle`` about the directed line ``L``.
    """
    d, m = line_plucker(L)
    return mo.motor_multivector(mo.line_motor(np.concatenate([d, m], axis=-1), angle))


def motor_from_rt(R: np.ndarray, tvec: np.ndarray) -> Multivector:
    """Motor ``M = T R`` with ``M(up(x)) = up(R x + t)``; ``R`` (..., 3, 3), ``t`` (..., 3)."""
    return mo.motor_multivector(mo.motor_array_from_rt(R, tvec))


def motor_to_rt(M: Multivector) -> mo.RigidTransform:
    """``(R, t)`` of a motor (any non-zero scale): ``M(up(x)) ~ up(R x + t)``."""
    return mo.motor_array_to_rt(mo.motor_array(M))


def _bivector_compact(B: Multivector) -> np.ndarray:
    v = B.values
    if np.any(np.abs(v[..., _I4] - v[..., _I5]) > 1e-12 * (1 + np.abs(v).max())) or np.any(
        v[..., _OTHER_BIV] != 0
    ):
        raise ValueError("exp_bivector supports line bivectors b + c^einf only (no e_i^e0, e45)")
    return np.concatenate([v[..., _BIV_COMPACT], 0.5 * (v[..., _I4] + v[..., _I5])], axis=-1)


def exp_bivector(B: Multivector) -> Multivector:
    """``exp(B)`` of line bivectors ``B = b + c ^ einf`` (rotations, translations, screws).

    Closed form, see :func:`cgavs.cga.motors.bivector_exp`; exact for pure translations
    (``exp(c ^ einf) = 1 + c ^ einf``) and tiny angles.
    """
    return mo.motor_multivector(mo.bivector_exp(_bivector_compact(B)))


def log_motor(M: Multivector) -> Multivector:
    """Bivector ``B`` with ``exp_bivector(B) = M / |M|`` (see :func:`cgavs.cga.motors.motor_log`).

    Handles angles near 0 and near pi and pure translations; rotation by 2 pi (``M = -1``)
    picks the axis along the translation.
    """
    b = mo.motor_log(mo.motor_array(M))
    v = np.zeros((*b.shape[:-1], t.N_BLADES))
    v[..., _BIV_COMPACT] = b[..., :3]
    v[..., _I4] = b[..., 3:]
    v[..., _I5] = b[..., 3:]
    return Multivector(v)


def apply(M: Multivector, X: Multivector) -> Multivector:
    """Sandwich ``M X ~M`` (eq. 14), batched; same as ``M(X)``."""
    return M * X * ~M


__all__ = [
    "translator", "rotor", "motor_from_line", "motor_from_rt", "motor_to_rt", "exp_bivector",
    "log_motor", "apply", "einf",
]
