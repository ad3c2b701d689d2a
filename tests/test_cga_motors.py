"""Compact (..., 8) motor fast path against the general Multivector algebra and Euclidean truth."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import cgavs.cga as cga
from cgavs.cga import _codegen
from cgavs.cga import motors as mo

RNG = np.random.default_rng(7)


def random_rotations(n: int) -> np.ndarray:
    q, r = np.linalg.qr(RNG.normal(size=(n, 3, 3)))
    q = q * np.sign(np.diagonal(r, axis1=1, axis2=2))[:, None, :]
    q[np.linalg.det(q) < 0, :, 0] *= -1
    return q


def random_motors(n: int) -> np.ndarray:
    return mo.motor_array_from_rt(random_rotations(n), RNG.normal(size=(n, 3)) * 2)


def test_generated_source_is_up_to_date():
    committed = (Path(_codegen.__file__).parent / "_generated.py").read_text()
    assert committed == _codegen.generate()


def test_compact_layout_matches_blades():
    m = RNG.normal(size=8)
    M = cga.motor_multivector(m)
    want = (
        m[0]
        + cga.e1 * cga.e2 * m[1] + cga.e1 * cga.e3 * m[2] + cga.e2 * cga.e3 * m[3]
        + ((cga.e1 * m[4] + cga.e2 * m[5] + cga.e3 * m[6]) ^ cga.einf)
        + (cga.Ie ^ cga.einf) * m[7]
    )
    assert M.allclose(want)
    assert np.allclose(cga.motor_array(M), m)


@pytest.mark.parametrize("shape", [(), (5,), (3, 4)])
def test_motor_product_equals_geometric_product(shape):
    a = RNG.normal(size=(*shape, 8))  # arbitrary elements of the subalgebra, not only unit motors
    b = RNG.normal(size=(*shape, 8))
    want = (cga.motor_multivector(a) * cga.motor_multivector(b)).values
    got = cga.motor_multivector(cga.motor_product(a, b)).values
    assert np.allclose(got, want, atol=1e-12)


def test_motor_product_broadcasts():
    a = RNG.normal(size=(4, 1, 8))
    b = RNG.normal(size=(1, 6, 8))
    c = cga.motor_product(a, b)
    assert c.shape == (4, 6, 8)
    assert np.allclose(c[2, 3], cga.motor_product(a[2, 0], b[0, 3]))


def test_reverse_normalize_and_cumprod():
    m = RNG.normal(size=(10, 8))
    assert np.allclose(cga.motor_multivector(cga.motor_reverse(m)).values,
                       (~cga.motor_multivector(m)).values)
    n = cga.motor_normalize(m)
    assert np.allclose(cga.motor_product(n, cga.motor_reverse(n)),
                       np.broadcast_to(cga.IDENTITY_MOTOR, (10, 8)), atol=1e-12)
    # normalising keeps the rigid motion
    x = RNG.normal(size=(10, 3))
    assert np.allclose(cga.apply_motor_to_points(n, x), cga.apply_motor_to_points(m, x))
    chain = random_motors(12).reshape(3, 4, 8)
    cp = cga.motor_cumprod(chain)
    acc = chain[:, 0]
    for j in range(4):
        if j:
            acc = cga.motor_product(acc, chain[:, j])
        assert np.allclose(cp[:, j], acc)


def test_points_lines_planes_against_euclidean():
    n = 50
    R = random_rotations(n)
    t = RNG.normal(size=(n, 3))
    m = cga.motor_array_from_rt(R, t) * RNG.uniform(0.2, 5, (n, 1))  # unnormalised on purpose
    x = RNG.normal(size=(n, 3))
    assert np.allclose(cga.apply_motor_to_points(m, x), np.einsum("nij,nj->ni", R, x) + t)
    p = RNG.normal(size=(n, 3))
    d = RNG.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    out = cga.apply_motor_to_lines(m, np.concatenate([d, np.cross(p, d)], -1))
    Rd = np.einsum("nij,nj->ni", R, d)
    assert np.allclose(out[:, :3], Rd)
    assert np.allclose(out[:, 3:], np.cross(np.einsum("nij,nj->ni", R, p) + t, Rd))
    nn = RNG.normal(size=(n, 3))
    nn /= np.linalg.norm(nn, axis=-1, keepdims=True)
    delta = RNG.normal(size=n)
    out = cga.apply_motor_to_planes(m, np.concatenate([nn, delta[:, None]], -1))
    Rn = np.einsum("nij,nj->ni", R, nn)
    assert np.allclose(out[:, :3], Rn)
    assert np.allclose(out[:, 3], delta + np.sum(Rn * t, -1))


def test_sandwich_kernels_equal_multivector_sandwich():
    m = random_motors(20)
    M = cga.motor_multivector(m)
    x = RNG.normal(size=(20, 3))
    assert np.allclose(cga.apply_motor_to_points(m, x), cga.down(M(cga.up(x))))
    L = cga.line_through(RNG.normal(size=(20, 3)), RNG.normal(size=(20, 3)))
    d, mm = cga.line_plucker(M(L))
    d0, m0 = cga.line_plucker(L)
    out = cga.apply_motor_to_lines(m, np.concatenate([d0, m0], -1))
    assert np.allclose(out, np.concatenate([d, mm], -1))


def test_one_motor_many_points_broadcast():
    m = random_motors(1)[0]
    x = RNG.normal(size=(2, 1000, 3))
    R, t = cga.motor_array_to_rt(m)
    assert np.allclose(cga.apply_motor_to_points(m, x), x @ R.T + t)
    mm = random_motors(4).reshape(4, 1, 8)
    out = cga.apply_motor_to_points(mm, x[0, :5][None])
    assert out.shape == (4, 5, 3)


def test_line_motor_matches_motor_from_line():
    p = RNG.normal(size=(6, 3))
    d = RNG.normal(size=(6, 3)) * 3  # not unit: normalised inside
    ang = RNG.uniform(-3, 3, 6)
    lm = cga.line_motor(np.concatenate([d, np.cross(p, d)], -1), ang)
    M = cga.motor_from_line(cga.line(d, np.cross(p, d)), ang)
    assert np.allclose(cga.motor_multivector(lm).values, M.values)


def test_rt_roundtrip_compact():
    R = random_rotations(40)
    t = RNG.normal(size=(40, 3))
    R2, t2 = cga.motor_array_to_rt(cga.motor_array_from_rt(R, t))
    assert np.allclose(R2, R) and np.allclose(t2, t)
    # Shepperd branches: rotations by pi about each axis
    for axis in np.eye(3):
        Rp = 2 * np.outer(axis, axis) - np.eye(3)
        assert np.allclose(cga.motor_array_to_rt(cga.motor_array_from_rt(Rp, np.zeros(3)))[0], Rp)


def test_component_major_variants():
    m = random_motors(30)
    b = random_motors(30)
    x = RNG.normal(size=(30, 3))
    lines = RNG.normal(size=(30, 6))
    planes = RNG.normal(size=(30, 4))
    assert np.allclose(cga.motor_product_cm(m.T.copy(), b.T.copy()).T, cga.motor_product(m, b))
    assert np.allclose(cga.apply_motor_to_points_cm(m.T.copy(), x.T.copy()).T,
                       cga.apply_motor_to_points(m, x))
    assert np.allclose(cga.apply_motor_to_lines_cm(m.T.copy(), lines.T.copy()).T,
                       cga.apply_motor_to_lines(m, lines))
    assert np.allclose(cga.apply_motor_to_planes_cm(m.T.copy(), planes.T.copy()).T,
                       cga.apply_motor_to_planes(m, planes))


def test_single_item_paths_match_batched():
    m = random_motors(2)
    x = RNG.normal(size=3)
    assert np.allclose(cga.apply_motor_to_points(m[0], x), cga.apply_motor_to_points(m[:1], x)[0])
    assert np.allclose(cga.motor_product(m[0], m[1]), cga.motor_product(m[:1], m[1:])[0])
    with pytest.raises(ValueError):
        cga.apply_motor_to_points(m[0], np.zeros(4))


def test_tune_allocator_in_subprocess():
    """Process-wide setting: exercised in a child process; results must not change."""
    import subprocess
    import sys

    code = (
        "import numpy as np, cgavs.cga as c; m = np.random.default_rng(0).normal(size=(300, 8)); "
        "x = np.ones((300, 3)); a = c.apply_motor_to_points(m, x); ok = c.tune_allocator(); "
        "b = c.apply_motor_to_points(m, x); assert np.array_equal(a, b); print(ok)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() in ("True", "False")
