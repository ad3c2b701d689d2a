"""Entities and versors against plain Euclidean geometry (closed forms, not the printed formulas)."""

from __future__ import annotations

import numpy as np
import pytest

import cgavs.cga as cga
from cgavs.cga import (
    Multivector,
    circle,
    circle_center_normal_radius,
    down,
    einf,
    line,
    line_from_points,
    line_plucker,
    line_point,
    line_through,
    meet_planes,
    motor_from_line,
    motor_from_rt,
    motor_to_rt,
    plane,
    plane_from_points,
    plane_normal_distance,
    point_pair,
    point_pair_points,
    project_line_onto_plane,
    rotor,
    sphere,
    sphere_center_radius,
    sphere_from_points,
    translator,
    up,
)

RNG = np.random.default_rng(12345)


def random_rotations(n: int, rng=RNG) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(n, 3, 3)))
    q = q * np.sign(np.diagonal(r, axis1=1, axis2=2))[:, None, :]
    q[np.linalg.det(q) < 0, :, 0] *= -1
    return q


def rodrigues(axis: np.ndarray, angle: float) -> np.ndarray:
    k = axis / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


# ------------------------------------------------------------------ points
@pytest.mark.parametrize("scale", [1e-12, 1e-6, 1.0, 1e3, 1e6, 1e8])
def test_down_up_roundtrip_large_and_tiny(scale):
    x = RNG.normal(size=(50, 3)) * scale
    assert np.allclose(down(up(x)), x, rtol=1e-12, atol=0)


def test_down_of_scaled_point():
    x = RNG.normal(size=(10, 3)) * 100
    w = RNG.uniform(0.1, 10, size=10)
    assert np.allclose(down(up(x) * w), x, rtol=1e-12)


def test_point_distance_metric_batched():
    x, y = RNG.normal(size=(2, 100, 3))
    d = (up(x) | up(y)).scalar()
    assert np.allclose(d, -0.5 * np.sum((x - y) ** 2, -1))


# ------------------------------------------------------------------ versors
def test_translator_moves_by_plus_t():
    t = np.array([1.0, -2.0, 0.5])
    x = RNG.normal(size=(20, 3))
    T = translator(t)
    assert np.allclose(down(T(up(x))), x + t)
    # T = 1 - t einf / 2 literally
    assert T.allclose(1.0 - (cga.e1 * t[0] + cga.e2 * t[1] + cga.e3 * t[2]) * einf * 0.5)


def test_rotor_is_right_handed():
    R = rotor([0, 0, 1], np.pi / 2)
    assert np.allclose(down(R(up([1.0, 0, 0]))), [0, 1, 0])
    axis = RNG.normal(size=3)
    x = RNG.normal(size=(10, 3))
    R = rotor(axis, 0.7)
    assert np.allclose(down(R(up(x))), x @ rodrigues(axis, 0.7).T)


def test_motor_from_rt_maps_points_lines_planes():
    n = 64
    Rm = random_rotations(n)
    t = RNG.normal(size=(n, 3)) * 3
    M = motor_from_rt(Rm, t)
    x = RNG.normal(size=(n, 3))
    assert np.allclose(down(M(up(x))), np.einsum("nij,nj->ni", Rm, x) + t)
    # lines: through p along d -> through R p + t along R d
    p, d = RNG.normal(size=(2, n, 3))
    d = unit(d)
    Lp = M(line(d, np.cross(p, d)))
    d2, m2 = line_plucker(Lp)
    Rd = np.einsum("nij,nj->ni", Rm, d)
    Rp = np.einsum("nij,nj->ni", Rm, p) + t
    assert np.allclose(d2, Rd)
    assert np.allclose(m2, np.cross(Rp, Rd))
    # planes n·x = delta -> (R n)·x = delta + (R n)·t
    nn = unit(RNG.normal(size=(n, 3)))
    delta = RNG.normal(size=n)
    n2, delta2 = plane_normal_distance(M(plane(nn, delta)))
    Rn = np.einsum("nij,nj->ni", Rm, nn)
    assert np.allclose(n2, Rn)
    assert np.allclose(delta2, delta + np.sum(Rn * t, -1))
    # spheres
    c = RNG.normal(size=(n, 3))
    c2, r2 = sphere_center_radius(M(sphere(c, 2.0)))
    assert np.allclose(c2, np.einsum("nij,nj->ni", Rm, c) + t) and np.allclose(r2, 2.0)


def test_motor_to_rt_roundtrip_and_scale_invariance():
    Rm = random_rotations(30)
    t = RNG.normal(size=(30, 3))
    M = motor_from_rt(Rm, t)
    R2, t2 = motor_to_rt(M * 3.7)
    assert np.allclose(R2, Rm) and np.allclose(t2, t)
    # rotations by ~pi and identity
    for ang in (np.pi, np.pi - 1e-9, 1e-12, 0.0):
        Rx = rodrigues(np.array([1.0, 2.0, -0.5]), ang)
        R3, _ = motor_to_rt(motor_from_rt(Rx, np.zeros(3)))
        assert np.allclose(R3, Rx, atol=1e-12)


def test_motor_is_T_R_reverse_T_and_exp_form():
    """eqs. 13 and 15: M = T R ~T = cos(θ/2) - sin(θ/2) L = exp(-θ/2 L)."""
    p = np.array([0.3, -1.0, 2.0])
    d = unit(np.array([1.0, 1.0, 0.5]))
    th = 1.1
    T = translator(p)
    R = rotor(d, th)
    L = line(d, np.cross(p, d))
    M = motor_from_line(L, th)
    assert M.allclose(T * R * ~T)
    assert M.allclose(np.cos(th / 2) - L * np.sin(th / 2))
    x = RNG.normal(size=(20, 3))
    want = (x - p) @ rodrigues(d, th).T + p  # rotation about the line, Rodrigues
    assert np.allclose(down(M(up(x))), want)
    # OPNS input works too and gives the same motor
    assert motor_from_line(line_from_points(p, p + 3 * d), th).allclose(M)


def _exp_series(B: Multivector, terms: int = 40) -> Multivector:
    out = Multivector.scalar_mv(1.0)
    term = Multivector.scalar_mv(1.0)
    for k in range(1, terms):
        term = term * B * (1.0 / k)
        out = out + term
    return out


@pytest.mark.parametrize("phi", [0.0, 1e-12, 1e-7, 0.3, 1.5, np.pi / 2, 3.0])
def test_exp_bivector_against_series(phi):
    b = unit(RNG.normal(size=3)) * phi
    c = RNG.normal(size=3)
    cv = cga.e1 * c[0] + cga.e2 * c[1] + cga.e3 * c[2]
    B = Multivector.from_blades({"e12": b[0], "e13": b[1], "e23": b[2]}) + (cv ^ einf)
    assert cga.exp_bivector(B).allclose(_exp_series(B), atol=1e-12)


def test_exp_pure_translation_is_exact():
    t = np.array([1e5, -3.0, 2e-9])
    B = (cga.e1 * t[0] + cga.e2 * t[1] + cga.e3 * t[2]) ^ einf * -0.5
    assert np.array_equal(cga.exp_bivector(B).values, translator(t).values)


def _random_motors(n, angles):
    axes = unit(RNG.normal(size=(n, 3)))
    pts = RNG.normal(size=(n, 3))
    pitch = RNG.normal(size=n)
    M = motor_from_line(line_through(pts, axes), angles)
    return translator(axes * pitch[:, None]) * M  # screws


@pytest.mark.parametrize(
    "angles",
    [
        np.zeros(20),
        np.full(20, 1e-10),
        np.full(20, 1e-6),
        RNG.uniform(-np.pi, np.pi, 20),
        np.full(20, np.pi),
        np.full(20, np.pi - 1e-9),
        np.full(20, np.pi + 1e-9),
        np.full(20, 2 * np.pi - 1e-3),
    ],
    ids=["zero", "1e-10", "1e-6", "random", "pi", "pi-1e-9", "pi+1e-9", "2pi-1e-3"],
)
def test_exp_log_roundtrip(angles):
    M = _random_motors(len(angles), angles)
    B = cga.log_motor(M)
    assert B.grades() == (2,)
    assert cga.exp_bivector(B).allclose(M, atol=1e-9)


def test_log_of_pure_translation_and_minus_one():
    t = RNG.normal(size=(5, 3))
    B = cga.log_motor(translator(t))
    assert B.allclose((cga.e1 * t[:, 0] + cga.e2 * t[:, 1] + cga.e3 * t[:, 2]) ^ einf * -0.5)
    # M = -1 (rotation by 2 pi) and -T
    for M in (Multivector.scalar_mv(-1.0), -translator([0.0, 0.0, 2.0])):
        assert cga.exp_bivector(cga.log_motor(M)).allclose(M)


def test_log_gives_rotation_angle_and_axis():
    d = unit(np.array([1.0, -2.0, 0.5]))
    L = line_through([1.0, 2.0, 3.0], d)
    B = cga.log_motor(motor_from_line(L, 0.8))
    assert B.allclose(L * -0.4)


# ------------------------------------------------------------------ lines, planes, meets
def test_line_from_points_is_dual_of_plucker_line():
    a, b = RNG.normal(size=(2, 10, 3))
    Lo = line_from_points(a, b)
    assert Lo.grades() == (3,)
    d = b - a
    dist = np.linalg.norm(d, axis=-1)
    assert Lo.undual().allclose(line(d / dist[:, None], np.cross(a, d / dist[:, None])) * dist)
    assert Lo.allclose(Lo.undual().dual())
    # points on the line satisfy X ^ L* = 0 and X | L = 0
    s = RNG.normal(size=(10, 1))
    X = up(a + s * d)
    assert np.allclose((X ^ Lo).values, 0, atol=1e-9)
    assert np.allclose((X | Lo.undual()).values, 0, atol=1e-9)
    dd, mm = line_plucker(Lo)
    assert np.allclose(dd, d / dist[:, None]) and np.allclose(mm, np.cross(a, dd))
    assert np.allclose(np.cross(line_point(Lo) - a, dd), 0)


def test_meet_of_planes_is_cross_product_line():
    n1, n2 = unit(RNG.normal(size=(2, 30, 3)))
    d1, d2 = RNG.normal(size=(2, 30))
    L = meet_planes(plane(n1, d1), plane(n2, d2))
    d, m = line_plucker(L)
    u = unit(np.cross(n1, n2))
    assert np.allclose(d, u)
    # a point on both planes (least-norm solution) lies on the line
    A = np.stack([n1, n2], axis=1)
    lam = np.linalg.solve(A @ A.transpose(0, 2, 1), np.stack([d1, d2], -1)[..., None])[..., 0]
    p = np.einsum("nji,nj->ni", A, lam)
    assert np.allclose(m, np.cross(p, u))
    # OPNS planes give the same line (up to scale)
    P1 = plane_from_points([0, 0, 1.0], [1, 0, 1.0], [0, 1, 1.0])
    P2 = plane_from_points([2.0, 0, 0], [2.0, 1, 0], [2.0, 0, 1])
    dd, mm = line_plucker(meet_planes(P1, P2))
    assert np.allclose(np.abs(dd), [0, 1, 0]) and np.allclose(np.cross([2, 0, 1.0], dd), mm)


def test_parallel_planes_meet_is_degenerate():
    d, m = line_plucker(meet_planes(plane([0, 0, 1], 1.0), plane([0, 0, 1], 2.0)))
    assert np.isnan(d).all()


def test_project_line_onto_plane_euclidean():
    p = RNG.normal(size=(20, 3))
    d = unit(RNG.normal(size=(20, 3)))
    n = unit(RNG.normal(size=(20, 3)))
    delta = RNG.normal(size=20)
    Lp = project_line_onto_plane(line(d, np.cross(p, d)), plane(n, delta))
    dp, mp = line_plucker(Lp)
    # Euclidean projection: direction d - (d·n) n, point p - (p·n - delta) n
    want_d = unit(d - np.sum(d * n, -1, keepdims=True) * n)
    q = p - (np.sum(p * n, -1) - delta)[:, None] * n
    assert np.allclose(dp, want_d)
    assert np.allclose(mp, np.cross(q, want_d))


def test_plane_extractors_and_incidence():
    n = unit(RNG.normal(size=(10, 3)))
    delta = RNG.normal(size=10)
    P = plane(n * 2.5, delta)  # normal is normalised, delta kept
    n2, d2 = plane_normal_distance(P)
    assert np.allclose(n2, n) and np.allclose(d2, delta)
    x = RNG.normal(size=(10, 3))
    assert np.allclose((up(x) | P).scalar(), np.sum(n * x, -1) - delta)
    a, b, c = RNG.normal(size=(3, 10, 3))
    nn, dd = plane_normal_distance(plane_from_points(a, b, c))
    want = unit(np.cross(b - a, c - a))
    assert np.allclose(np.abs(np.sum(nn * want, -1)), 1)
    assert np.allclose(np.sum(nn * a, -1), dd)


# ------------------------------------------------------------------ round entities
def test_point_pair_points_returns_both_points_in_order():
    a, b = RNG.normal(size=(2, 25, 3)) * 5
    pa, pb = point_pair_points(point_pair(a, b))
    assert np.allclose(pa, a) and np.allclose(pb, b)
    # IPNS form (grade 3) accepted
    qa, qb = point_pair_points(point_pair(a, b).undual())
    assert np.allclose(qa, a) and np.allclose(qb, b)


def test_point_pair_from_line_meets_sphere():
    """Line through the centre meets the sphere at c +- r d."""
    c = np.array([1.0, -2.0, 0.5])
    d = unit(np.array([0.3, 0.4, -1.0]))
    S = sphere(c, 2.0)
    L = line_through(c, d)
    pp = (S ^ L).dual()  # IPNS meet, dualised to the OPNS pair
    p1, p2 = point_pair_points(pp)
    got = np.sort(np.stack([p1, p2]), axis=0)
    want = np.sort(np.stack([c + 2 * d, c - 2 * d]), axis=0)
    assert np.allclose(got, want)


def test_sphere_constructors_and_incidence():
    c = RNG.normal(size=(10, 3))
    r = RNG.uniform(0.5, 3, 10)
    S = sphere(c, r)
    u = unit(RNG.normal(size=(10, 3)))
    assert np.allclose((up(c + r[:, None] * u) | S).scalar(), 0, atol=1e-9)
    cc, rr = sphere_center_radius(S)
    assert np.allclose(cc, c) and np.allclose(rr, r)
    pts = c[:, None, :] + r[:, None, None] * unit(RNG.normal(size=(10, 4, 3)))
    c2, r2 = sphere_center_radius(sphere_from_points(*pts.transpose(1, 0, 2)))
    assert np.allclose(c2, c) and np.allclose(r2, r)


def test_circle_center_normal_radius():
    c = RNG.normal(size=(10, 3))
    n = unit(RNG.normal(size=(10, 3)))
    r = RNG.uniform(0.5, 2, 10)
    u = unit(np.cross(n, RNG.normal(size=(10, 3))))
    v = np.cross(n, u)
    ang = RNG.uniform(0, 2 * np.pi, (3, 10, 1))
    pts = c + r[:, None] * (np.cos(ang) * u + np.sin(ang) * v)
    C = circle(*pts)
    cc, nn, rr = circle_center_normal_radius(C)
    assert np.allclose(cc, c) and np.allclose(rr, r)
    assert np.allclose(np.abs(np.sum(nn * n, -1)), 1)
    # a fourth point on the circle is incident: X ^ C = 0
    x4 = c + r[:, None] * (np.cos(0.1) * u + np.sin(0.1) * v)
    assert np.allclose((up(x4) ^ C).values, 0, atol=1e-9)


def test_results_are_immutable_named_tuples():
    res = line_plucker(line_through([1.0, 0, 0], [0, 0, 2.0]))
    assert np.allclose(res.direction, [0, 0, 1]) and np.allclose(res.moment, [0, -1, 0])
    d, m = res
    assert d is res.direction
    with pytest.raises(AttributeError):
        res.direction = d
    rt = motor_to_rt(translator([1.0, 2.0, 3.0]))
    assert np.allclose(rt.t, [1, 2, 3]) and np.allclose(rt.R, np.eye(3))
    assert np.allclose(plane_normal_distance(plane([0, 0, 1], 2.0)).distance, 2.0)
