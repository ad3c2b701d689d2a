"""Algebraic laws on random multivectors (hypothesis), and the conformal point metric."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from cgavs.cga import I, Ie, Multivector, _engine, e0, e1, e2, e3, e4, e5, einf, up
from cgavs.cga._engine import left_matrix


@pytest.fixture(autouse=True, params=["default", "kernels"])
def engine_path(request, monkeypatch):
    """Run every law through the small-batch per-term sums and through the generated kernels."""
    if request.param == "kernels":
        monkeypatch.setattr(_engine, "KERNEL_MIN_BATCH", 1)


# zero or of moderate size (sub-normal coefficients only test IEEE underflow, not the algebra)
FLOATS = st.one_of(st.just(0.0), st.floats(1e-3, 10), st.floats(-10, -1e-3))
MV = arrays(np.float64, (3, 32), elements=FLOATS).map(Multivector)  # batch of 3
VEC3 = arrays(np.float64, 3, elements=st.floats(-1e3, 1e3, allow_nan=False, width=64))
SET = settings(max_examples=25, deadline=None)


def _sparse(v: Multivector, mask: int) -> Multivector:
    keep = np.array([(mask >> i) & 1 for i in range(32)], dtype=float)
    return Multivector(v.values * keep)


def close(a: Multivector, b: Multivector, scale: float = 1.0) -> bool:
    scale = float(np.max(scale))
    return np.allclose(a.values, b.values, rtol=1e-9, atol=1e-9 * scale)


@SET
@given(MV, MV, MV)
def test_associativity(a, b, c):
    s = (1 + np.abs(a.values).sum()) * (1 + np.abs(b.values).sum()) * (1 + np.abs(c.values).sum())
    assert close((a * b) * c, a * (b * c), s)
    assert close((a ^ b) ^ c, a ^ (b ^ c), s)


@SET
@given(MV, MV, MV, st.integers(0, 2**32 - 1))
def test_distributivity(a, b, c, mask):
    b = _sparse(b, mask)  # different sparsity patterns hit different sub-tables
    s = (1 + np.abs(a.values).sum()) * (1 + np.abs(b.values).sum() + np.abs(c.values).sum())
    assert close(a * (b + c), a * b + a * c, s)
    assert close((b + c) * a, b * a + c * a, s)
    assert close(a ^ (b + c), (a ^ b) + (a ^ c), s)
    assert close(a | (b + c), (a | b) + (a | c), s)


@SET
@given(MV, MV)
def test_reverse_of_product(a, b):
    s = (1 + np.abs(a.values).sum()) * (1 + np.abs(b.values).sum())
    assert close(~(a * b), ~b * ~a, s)
    assert close((a * b).involute(), a.involute() * b.involute(), s)
    assert close((a * b).conjugate(), b.conjugate() * a.conjugate(), s)


@SET
@given(MV)
def test_grade_projection_sums_to_whole(a):
    total = sum((a.grade(k) for k in range(6)), Multivector(np.zeros(32)))
    assert close(total, a)
    assert close(a.even() + a.odd(), a)


@SET
@given(MV)
def test_dual_undual_roundtrip(a):
    assert close(a.dual().undual(), a)
    assert close(a.dual(), a * I.inverse())


@SET
@given(VEC3, VEC3)
def test_conformal_points_null_and_distance(x, y):
    X, Y = up(x), up(y)
    # e4/e5 coefficients are x²/2 -+ 1/2, so rounding errors grow like eps |x|^4
    s = (1 + x @ x + y @ y) ** 2
    assert abs((X | X).scalar()) <= 1e-14 * s
    assert np.isclose((X | Y).scalar(), -0.5 * np.sum((x - y) ** 2), rtol=1e-9, atol=1e-14 * s)
    assert np.isclose((X | einf).scalar(), -1.0)


@SET
@given(MV, MV)
def test_vector_products_decompose(a, b):
    """a b = a·b + a^b for vectors (eq. 2); inner part symmetric, outer antisymmetric."""
    u, v = a.grade(1), b.grade(1)
    s = (1 + np.abs(a.values).sum()) * (1 + np.abs(b.values).sum())
    assert close(u * v, (u | v) + (u ^ v), s)
    assert close(u | v, v | u, s)
    assert close(u ^ v, -(v ^ u), s)


def test_null_basis_and_pseudoscalars():
    assert close(up(np.zeros(3)), e0)  # the origin is e0 = (e5 - e4)/2
    assert close(einf, e4 + e5) and close(e0, (e5 - e4) * 0.5)
    assert np.isclose((einf * einf).values, 0).all()
    assert np.isclose((e0 * e0).values, 0).all()
    assert (einf | e0).scalar() == -1.0
    assert (I * I).scalar() == -1.0 and np.count_nonzero((I * I).values) == 1
    assert (Ie * Ie).scalar() == -1.0
    assert (e5 * e5).scalar() == -1.0 and (e4 * e4).scalar() == 1.0
    assert close(e1 * e2 * e3, Ie)
    assert close(Multivector.from_blades({"e31": 1.0}), -(e1 * e3))
    assert close(e3 * e1, Multivector.from_blades({"e31": 1.0}))


@SET
@given(MV)
def test_inverse_general_and_versor(a):
    assume(np.all(np.linalg.cond(left_matrix(a.values)) < 1e8))
    one = Multivector.scalar_mv(1.0)
    inv = a.inverse()  # random multivectors are invertible almost surely
    scale = 1 + np.abs(a.values).sum() * np.abs(inv.values).sum()
    assert close(a * inv, one, scale)
    v = a.grade(1)
    if np.all(np.abs(v.norm2()) > 1e-3):
        assert close(v * v.inverse(), one, 1 + np.max(np.abs(v.values).sum(-1) ** 2 / abs(v.norm2())))


def test_batched_broadcasting_and_indexing():
    rng = np.random.default_rng(0)
    a = Multivector(rng.normal(size=(4, 1, 32)))
    b = Multivector(rng.normal(size=(1, 5, 32)))
    c = a * b
    assert c.shape == (4, 5)
    assert close(c[2, 3], a[2, 0] * b[0, 3])
    assert np.allclose((2.0 * a).values, 2 * a.values)
    w = rng.normal(size=(4, 1))
    assert np.allclose((a * w).values, a.values * w[..., None])
    assert np.allclose(a["e12"], a.values[..., 6])
    assert np.allclose(a["e21"], -a.values[..., 6])


def test_norm_and_normalized():
    x = e1 * 3.0 + e2 * 4.0
    assert np.isclose(x.norm(), 5.0)
    assert np.isclose(x.normalized().norm(), 1.0)
    assert np.isclose(x.scalar(), 0.0)
    assert np.isclose((e1 * e2 + 2.0).norm(), np.sqrt(5.0))


def test_pickle_and_copy_roundtrip():
    import copy
    import pickle

    a = Multivector(np.random.default_rng(2).normal(size=(4, 32)))
    b = pickle.loads(pickle.dumps(a * a))
    assert np.array_equal(b.values, (a * a).values)
    assert np.array_equal(copy.deepcopy(a).values, a.values)
