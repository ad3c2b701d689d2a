"""Geometric entities of CGA G(4,1): constructors and extractors, batched over leading axes.

IPNS ("standard", the paper's undualled form): ``X`` such that ``x`` lies on the entity iff
``up(x) | X = 0``. OPNS (the paper's ``*`` form): the outer product of points;
``OPNS = dual(IPNS) = IPNS I^-1`` and ``IPNS = undual(OPNS) = OPNS I``. Extractors accept either
form and tell them apart by grade.

Conventions (ARCHITECTURE.md): ``einf = e4 + e5``, ``e0 = (e5 - e4)/2``, ``einf|e0 = -1``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from . import _tables as t
from .multivector import Multivector, basis_blade, frozen

_E = [t.BLADE_INDEX[f"e{i}"] for i in (1, 2, 3)]
_E4, _E5 = t.BLADE_INDEX["e4"], t.BLADE_INDEX["e5"]
_BIV_D = [t.BLADE_INDEX[n] for n in ("e23", "e13", "e12")]
_BIV_D_SIGN = np.array([1.0, -1.0, 1.0])
_BIV_D_SIGN.setflags(write=False)
_BIV_I4 = [t.BLADE_INDEX[f"e{i}4"] for i in (1, 2, 3)]
_BIV_I5 = [t.BLADE_INDEX[f"e{i}5"] for i in (1, 2, 3)]

ArrayLike = np.ndarray | list | tuple


class Plucker(NamedTuple):
    """Normalised Plücker coordinates of a directed line: ``|direction| = 1``,
    ``moment = p x direction`` for any point ``p`` on the line."""

    direction: np.ndarray
    moment: np.ndarray


class PlaneHesse(NamedTuple):
    """Hesse form ``normal·x = distance`` with a unit ``normal``."""

    normal: np.ndarray
    distance: np.ndarray


class SphereParams(NamedTuple):
    center: np.ndarray
    radius: np.ndarray


class CircleParams(NamedTuple):
    center: np.ndarray
    normal: np.ndarray
    radius: np.ndarray


class PointPairPoints(NamedTuple):
    """The two points of a pair ``A ^ B``: ``first = a``, ``second = b``."""

    first: np.ndarray
    second: np.ndarray


einf = frozen(basis_blade("e4") + basis_blade("e5"))
e0 = frozen((basis_blade("e5") - basis_blade("e4")) * 0.5)


def _vec3(x: ArrayLike, name: str = "x") -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 0 or a.shape[-1] != 3:
        raise ValueError(f"{name} needs a trailing axis of 3, got shape {a.shape}")
    return a


def _ipns(X: Multivector, grade: int) -> Multivector:
    """``X`` if it has grade ``grade`` parts, else ``undual(X)`` (OPNS of grade 5 - grade)."""
    gs = X.grades()
    if grade in gs or (5 - grade) not in gs:
        return X
    return X.undual()


def up(x: ArrayLike) -> Multivector:
    """Conformal point ``X = x + x²/2 einf + e0`` (eq. 3), ``x`` of shape (..., 3)."""
    x = _vec3(x)
    h = 0.5 * np.sum(x * x, axis=-1)
    v = np.zeros((*x.shape[:-1], t.N_BLADES))
    v[..., _E] = x
    v[..., _E4] = h - 0.5
    v[..., _E5] = h + 0.5
    return Multivector(v)


def point_weight(X: Multivector) -> np.ndarray:
    """``w = -X|einf`` (the e0 coefficient) of conformal points, robust for far points.

    For a null vector ``X = w (x + x²/2 einf + e0)``: ``w = v5 - v4`` suffers cancellation when
    ``x²`` is large, so there ``w = |x_E|² / (2 h)`` with ``h = (v4 + v5)/2`` is used instead.
    """
    v = X.values
    h = 0.5 * (v[..., _E4] + v[..., _E5])
    w_direct = v[..., _E5] - v[..., _E4]
    xe2 = np.sum(v[..., _E] ** 2, axis=-1)
    far = np.abs(h) > np.abs(w_direct)
    w_far = np.divide(xe2, 2 * h, out=np.zeros_like(h), where=far)
    return np.where(far, w_far, w_direct)


def down(X: Multivector) -> np.ndarray:
    """Euclidean point ``x = X_E / w`` (..., 3) of conformal points (inverse of eq. 3).

    ``w`` from :func:`point_weight` (exact for ``up(x)`` with large and tiny ``x``).
    """
    return X.values[..., _E] / point_weight(X)[..., None]


def sphere(center: ArrayLike, radius: np.ndarray | float) -> Multivector:
    """IPNS sphere ``S = up(c) - r²/2 einf``; ``up(x)|S = (r² - |x - c|²)/2``."""
    c = _vec3(center, "center")
    r = np.asarray(radius, dtype=np.float64)
    return up(c) - einf * (0.5 * r * r)


def sphere_from_points(a: ArrayLike, b: ArrayLike, c: ArrayLike, d: ArrayLike) -> Multivector:
    """OPNS sphere through four points ``A ^ B ^ C ^ D``."""
    return up(a) ^ up(b) ^ up(c) ^ up(d)


def sphere_center_radius(S: Multivector) -> SphereParams:
    """Centre (..., 3) and radius of IPNS (grade 1) or OPNS (grade 4) spheres.

    ``S`` normalised by ``w = -S|einf``: ``c = S_E / w``, ``r² = S·S / w²``; an imaginary sphere
    (``r² < 0``) gets a NaN radius.
    """
    S = _ipns(S, 1)
    v = S.values
    w = v[..., _E5] - v[..., _E4]
    c = v[..., _E] / w[..., None]
    r2 = (S | S).scalar() / (w * w)
    with np.errstate(invalid="ignore"):
        return SphereParams(c, np.sqrt(r2))


def plane(normal: ArrayLike, distance: np.ndarray | float) -> Multivector:
    """IPNS plane ``P = n + delta einf`` of the points with ``n·x = delta`` (Hesse form).

    ``normal`` is normalised (``distance`` stays the Hesse distance along the unit normal).
    ``up(x)|P = n·x - delta``.
    """
    n = _vec3(normal, "normal")
    n = n / np.linalg.norm(n, axis=-1, keepdims=True)
    d = np.asarray(distance, dtype=np.float64)
    v = np.zeros((*np.broadcast_shapes(n.shape[:-1], d.shape), t.N_BLADES))
    v[..., _E] = n
    v[..., _E4] = d
    v[..., _E5] = d
    return Multivector(v)


def plane_from_points(a: ArrayLike, b: ArrayLike, c: ArrayLike) -> Multivector:
    """OPNS plane ``A ^ B ^ C ^ einf`` through three points."""
    return up(a) ^ up(b) ^ up(c) ^ einf


def plane_normal_distance(P: Multivector) -> PlaneHesse:
    """Unit normal (..., 3) and Hesse distance of IPNS (grade 1) or OPNS (grade 4) planes.

    ``P = s (n + delta einf)`` -> ``(n, delta)``, orientation kept (``s > 0`` along ``P_E``).
    """
    P = _ipns(P, 1)
    v = P.values
    nn = np.linalg.norm(v[..., _E], axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        n = v[..., _E] / nn[..., None]
        d = 0.5 * (v[..., _E4] + v[..., _E5]) / nn
    return PlaneHesse(n, d)


def line(direction: ArrayLike, moment: ArrayLike) -> Multivector:
    """IPNS (standard form) line from Plücker coordinates (eq. 5, corrected).

    ``L = d Ie + m ^ einf = d Ie - einf m`` with ``d`` the direction and ``m = p x d`` the
    moment (a vector; the paper's ``- einf m Ie`` mixes grades). ``d`` is used as given.
    """
    d = _vec3(direction, "direction")
    m = _vec3(moment, "moment")
    shape = np.broadcast_shapes(d.shape, m.shape)[:-1]
    v = np.zeros((*shape, t.N_BLADES))
    v[..., _BIV_D] = d * _BIV_D_SIGN
    v[..., _BIV_I4] = m
    v[..., _BIV_I5] = m
    return Multivector(v)


def line_through(point: ArrayLike, direction: ArrayLike) -> Multivector:
    """IPNS line through ``point`` along unit ``direction``: ``line(d, p x d)``."""
    p = _vec3(point, "point")
    d = _vec3(direction, "direction")
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    return line(d, np.cross(p, d))


def line_from_points(a: ArrayLike, b: ArrayLike) -> Multivector:
    """OPNS line ``L* = A ^ B ^ einf`` (eq. 4), directed from ``a`` to ``b``.

    ``undual(L*) = |b - a| line(d, p x d)`` with ``d = (b - a)/|b - a|``.
    """
    return up(a) ^ up(b) ^ einf


def line_plucker(L: Multivector) -> Plucker:
    """Normalised Plücker ``(d, m)``, ``|d| = 1``, ``m = p x d``, of IPNS or OPNS lines.

    A degenerate line (``d = 0``) gives NaNs.
    """
    L = _ipns(L, 2)
    v = L.values
    d = v[..., _BIV_D] * _BIV_D_SIGN
    m = 0.5 * (v[..., _BIV_I4] + v[..., _BIV_I5])
    nd = np.linalg.norm(d, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return Plucker(d / nd, m / nd)


def line_point(L: Multivector) -> np.ndarray:
    """The point of a line closest to the origin, ``d x m`` (..., 3)."""
    d, m = line_plucker(L)
    return np.cross(d, m)


def point_pair(a: ArrayLike, b: ArrayLike) -> Multivector:
    """OPNS point pair ``P* = A ^ B`` (eq. 6)."""
    return up(a) ^ up(b)


def point_pair_points(P: Multivector) -> PointPairPoints:
    """The two points of OPNS point pairs (eq. 7, with this basis' signs).

    ``p± = (P ± sqrt(P·P)) (-einf⌋P)^-1``, then ``down``; for ``P = A ^ B`` the ``+`` root is
    ``b`` and the ``-`` root is ``a``, so this returns ``(a, b)``. An IPNS pair (grade 3) is
    undualled first. Imaginary pairs (``P·P < 0``) give NaNs.
    """
    if 3 in P.grades() and 2 not in P.grades():
        P = P.dual()
    s2 = (P | P).scalar()
    with np.errstate(invalid="ignore"):
        s = np.sqrt(s2)
    f = -(einf.lc(P))
    finv = f * (1.0 / (f | f).scalar())
    plus = ((P + Multivector.scalar_mv(s)) * finv).grade(1)
    minus = ((P - Multivector.scalar_mv(s)) * finv).grade(1)
    return PointPairPoints(down(minus), down(plus))


def circle(a: ArrayLike, b: ArrayLike, c: ArrayLike) -> Multivector:
    """OPNS circle ``C* = A ^ B ^ C`` through three points."""
    return up(a) ^ up(b) ^ up(c)


def circle_center_normal_radius(C: Multivector) -> CircleParams:
    """Centre, unit normal of the carrier plane and radius of OPNS circles (grade 3).

    Carrier plane ``C* ^ einf`` (OPNS) gives the normal; the centre is ``C einf C`` (a point,
    up to weight); ``r² = -(C·C)/((einf⌋C)·(einf⌋C))`` — checked against geometry in the tests.
    """
    if 2 in C.grades() and 3 not in C.grades():
        C = C.dual()
    n, _ = plane_normal_distance(C ^ einf)
    centre = down((C * einf * C).grade(1))
    ec = einf.lc(C)
    r2 = -(C | C).scalar() / (ec | ec).scalar()
    with np.errstate(invalid="ignore"):
        return CircleParams(centre, n, np.sqrt(r2))


def meet_planes(p1: Multivector, p2: Multivector) -> Multivector:
    """IPNS line where two planes meet, ``L = P1 ^ P2`` (eq. 28).

    For IPNS planes ``n1 + d1 einf`` and ``n2 + d2 einf`` the direction is ``n1 x n2``. Parallel
    planes give a line with ``d = 0`` (``line_plucker`` -> NaN). OPNS planes are undualled first.
    """
    return _ipns(p1, 1) ^ _ipns(p2, 1)


def project_line_onto_plane(L: Multivector, P: Multivector) -> Multivector:
    """Orthogonal projection of IPNS line ``L`` onto IPNS plane ``P``: ``<(L|P) P^-1>_2``
    (eqs. 30-31). Accepts OPNS forms too. The result keeps the direction sense of ``L``.
    """
    L = _ipns(L, 2)
    P = _ipns(P, 1)
    Pinv = P * (1.0 / (P | P).scalar())
    return ((L | P) * Pinv).grade(2)
