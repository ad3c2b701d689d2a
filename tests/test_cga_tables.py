"""G(4,1) multiplication tables against independent truth.

Truth 1: a faithful 4x4 complex matrix representation of Cl(4,1) built here from Pauli
matrices (no code shared with cgavs). Truth 2: kingdon (test-only oracle). Every one of the
32x32 basis products is compared, for the geometric product and each derived product, so a sign
error in any single blade product fails these tests.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from cgavs.cga import BLADES, Multivector
from cgavs.cga import _tables as t
from cgavs.cga._engine import product

# ---------------------------------------------------------------- independent matrix algebra
_sx = np.array([[0, 1], [1, 0]], dtype=complex)
_sy = np.array([[0, -1j], [1j, 0]], dtype=complex)
_sz = np.array([[1, 0], [0, -1]], dtype=complex)
_i2 = np.eye(2, dtype=complex)
GAMMA = [
    np.kron(_sx, _sx),  # e1² = +1
    np.kron(_sy, _sx),  # e2² = +1
    np.kron(_sz, _sx),  # e3² = +1
    np.kron(_i2, _sy),  # e4² = +1
    np.kron(_i2, 1j * _sz),  # e5² = -1
]


def _names_independent() -> list[tuple[int, ...]]:
    out = []
    for g in range(6):
        out.extend(itertools.combinations(range(5), g))
    return out


NAMES = _names_independent()
MATS = []
for _idx in NAMES:
    _m = np.eye(4, dtype=complex)
    for _i in _idx:
        _m = _m @ GAMMA[_i]
    MATS.append(_m)
MATS = np.array(MATS)  # (32, 4, 4)
# real-linear basis: flatten real and imaginary parts
_BASIS = np.concatenate([MATS.real.reshape(32, 16), MATS.imag.reshape(32, 16)], axis=1).T


def mv_to_matrix(v: np.ndarray) -> np.ndarray:
    return np.tensordot(v, MATS, axes=(-1, 0))


def matrix_to_mv(m: np.ndarray) -> np.ndarray:
    flat = np.concatenate([m.real.reshape(*m.shape[:-2], 16), m.imag.reshape(*m.shape[:-2], 16)],
                          axis=-1)
    return np.linalg.solve(_BASIS.T @ _BASIS, (flat @ _BASIS).T).T


def _grade(idx: tuple[int, ...]) -> int:
    return len(idx)


def test_representation_is_faithful_and_metric():
    assert np.linalg.matrix_rank(_BASIS) == 32
    for i, g in enumerate(GAMMA):
        expect = -1 if i == 4 else 1
        assert np.allclose(g @ g, expect * np.eye(4))
        for j in range(i):
            assert np.allclose(g @ GAMMA[j] + GAMMA[j] @ g, 0)


def test_blade_names_and_order():
    names = ["1" if not n else "e" + "".join(str(i + 1) for i in n) for n in NAMES]
    assert list(BLADES) == names
    assert BLADES[0] == "1" and BLADES[6] == "e12" and BLADES[-1] == "e12345"
    assert len(BLADES) == 32


def test_all_basis_products_against_matrix_representation():
    table = np.zeros((32, 32, 32))
    for i in range(32):
        for j in range(32):
            table[i, j] = matrix_to_mv(MATS[i] @ MATS[j])
    assert np.allclose(table, np.round(table), atol=1e-9)
    expect = np.round(table)
    dense = t.dense_table("gp")
    mismatch = np.argwhere(np.any(dense != expect, axis=-1))
    assert mismatch.size == 0, [(BLADES[i], BLADES[j]) for i, j in mismatch[:10]]
    # and the engine path (sparse sub-tables) with single blades
    eye = np.eye(32)
    got = product(eye[:, None, :], eye[None, :, :], "gp")
    assert np.array_equal(got, expect)


@pytest.mark.parametrize("kind", ["op", "ip", "lc", "rc", "sp"])
def test_derived_products_of_basis_blades(kind):
    """Outer/inner/contractions from the grade rule applied to the independent product."""
    gp = np.array([[matrix_to_mv(MATS[i] @ MATS[j]) for j in range(32)] for i in range(32)])
    gp = np.round(gp)
    ga = np.array([_grade(n) for n in NAMES])
    keep_grade = {
        "op": lambda r, s: r + s,
        "ip": lambda r, s: abs(r - s),
        "lc": lambda r, s: s - r,
        "rc": lambda r, s: r - s,
        "sp": lambda r, s: 0,
    }[kind]
    eye = np.eye(32)
    got = product(eye[:, None, :], eye[None, :, :], kind)
    for i in range(32):
        for j in range(32):
            want = gp[i, j] * (ga == keep_grade(ga[i], ga[j]))
            assert np.array_equal(got[i, j], want), (kind, BLADES[i], BLADES[j])


def test_random_products_against_matrix_representation():
    rng = np.random.default_rng(1)
    a = rng.normal(size=(20, 32))
    b = rng.normal(size=(20, 32))
    # sparse inputs exercise different cached sub-tables
    a[:, rng.random(32) < 0.5] = 0
    got = (Multivector(a) * Multivector(b)).values
    want = matrix_to_mv(mv_to_matrix(a) @ mv_to_matrix(b))
    assert np.allclose(got, want, atol=1e-10)


@pytest.fixture(scope="module")
def kalg():
    """kingdon as a second, test-only oracle (in the test extra); the matrix-representation
    tests above do not depend on it."""
    import kingdon  # the test extra installs it: a missing oracle fails, it does not skip
    return kingdon.Algebra(4, 1)


def _k(alg, v):
    keys = tuple(int(m) for m in t.MASKS)
    return alg.multivector(values=list(v), keys=keys)


def _from_k(x) -> np.ndarray:
    out = np.zeros(32)
    for k, val in zip(x.keys(), x.values(), strict=True):
        out[t.INDEX_OF_MASK[k]] = float(val)
    return out


@pytest.mark.parametrize("op", ["gp", "op", "ip", "lc", "rc"])
def test_basis_products_against_kingdon(kalg, op):
    eye = np.eye(32)
    got = product(eye[:, None, :], eye[None, :, :], op)
    for i in range(32):
        ki = _k(kalg, eye[i])
        for j in range(32):
            want = _from_k(getattr(ki, op)(_k(kalg, eye[j])))
            assert np.array_equal(got[i, j], want), (op, BLADES[i], BLADES[j])


def test_involutions_against_kingdon(kalg):
    rng = np.random.default_rng(3)
    v = rng.normal(size=32)
    a, ka = Multivector(v), _k(kalg, v)
    assert np.allclose((~a).values, _from_k(ka.reverse()))
    assert np.allclose(a.involute().values, _from_k(ka.involute()))
    assert np.allclose(a.conjugate().values, _from_k(ka.conjugate()))


@pytest.mark.parametrize("kind", ["gp", "op", "ip", "lc", "rc"])
def test_generated_kernel_path_against_matrix_representation(kind, monkeypatch):
    """Batches >= KERNEL_MIN_BATCH run exec-generated straight-line kernels: check them too."""
    from cgavs.cga import _engine

    rng = np.random.default_rng(5)
    n = max(_engine.KERNEL_MIN_BATCH, 1) + 3
    a = rng.normal(size=(n, 32))
    b = rng.normal(size=(n, 32))
    a[:, rng.random(32) < 0.4] = 0
    b[:, rng.random(32) < 0.4] = 0
    got = product(a, b, kind)
    monkeypatch.setattr(_engine, "KERNEL_MIN_BATCH", 10**9)
    assert np.allclose(product(a, b, kind), got, atol=1e-12)
    if kind == "gp":
        want = matrix_to_mv(mv_to_matrix(a) @ mv_to_matrix(b))
        assert np.allclose(got, want, atol=1e-10)
    # broadcasting through the kernel path: (n, 1) x (1, 3) batches
    bc = product(a[:, None, :], b[None, :3, :], kind)
    assert bc.shape == (n, 3, 32)
    assert np.allclose(bc[:, 1], product(a, np.broadcast_to(b[1], a.shape), kind), atol=1e-12)
