"""An item's result does not depend on the batch it is computed in (bit-identical).

The engine has three paths (single item on Python floats, small batches, big batches on
generated kernels); each must perform the same float operations per item. A matmul/BLAS path
rounds differently with the batch size (up to ~1e-14 here), which these tests catch.
"""

from __future__ import annotations

import numpy as np
import pytest

from cgavs import cga
from cgavs.cga import _engine

SIZES = range(1, 301)


def _bits(x: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=np.float64).view(np.uint64)


def _random_motors(rng: np.random.Generator, n: int) -> cga.Multivector:
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    R = np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], -2)
    return cga.motor_from_rt(R, rng.normal(size=(n, 3)) * 3.0)


def _positions(n: int) -> list[int]:
    return sorted({0, n // 2, n - 1})


@pytest.mark.parametrize("kind", ["gp", "op", "ip", "lc", "rc", "sp"])
def test_product_alone_equals_product_in_any_batch(kind):
    rng = np.random.default_rng(11)
    a = rng.normal(size=(300, 32)) * rng.uniform(0.1, 10, size=(300, 1))
    b = rng.normal(size=(300, 32))
    a[:, rng.random(32) < 0.3] = 0  # a sparse pattern shared by the whole batch
    item_a, item_b = a[7].copy(), b[7].copy()
    alone = _engine.product(item_a, item_b, kind)
    sizes = SIZES if kind == "gp" else (1, 2, 3, 5, 31, 64, 127, 128, 129, 300)
    for n in sizes:
        for pos in _positions(n):
            ba, bb = a[:n].copy(), b[:n].copy()
            ba[pos], bb[pos] = item_a, item_b
            got = _engine.product(ba, bb, kind)[pos]
            # same blade sets alone and in the batch: identical bits, signed zeros included
            assert np.array_equal(_bits(got), _bits(alone)), (kind, n, pos)


def test_sparse_item_in_denser_batch_is_identical():
    """Blades non-zero elsewhere in the batch only add exact zeros to the item's sums."""
    rng = np.random.default_rng(12)
    a = rng.normal(size=(300, 32))
    b = rng.normal(size=(300, 32))
    item_a = a[0] * (rng.random(32) < 0.5)
    item_b = b[0] * (rng.random(32) < 0.5)
    alone = _engine.product(item_a, item_b, "gp")
    for n in (1, 2, 5, 127, 128, 300):
        for pos in _positions(n):
            ba, bb = a[:n].copy(), b[:n].copy()
            ba[pos], bb[pos] = item_a, item_b
            assert np.array_equal(_engine.product(ba, bb, "gp")[pos], alone), (n, pos)


def test_sandwich_alone_equals_sandwich_in_any_batch():
    rng = np.random.default_rng(13)
    M = _random_motors(rng, 300)
    X = cga.up(rng.normal(size=(300, 3)) * 4.0)
    L = cga.line_from_points(rng.normal(size=(300, 3)), rng.normal(size=(300, 3)))
    P = cga.plane(rng.normal(size=(300, 3)), rng.normal(size=300))
    m, alone = {}, {}
    for name, E in (("point", X), ("line", L), ("plane", P)):
        m[name] = E
        alone[name] = M[5](E[5]).values
    for n in SIZES:
        for pos in _positions(n):
            idx = np.arange(n)
            idx[pos] = 5
            for name, E in m.items():
                if name != "point" and n % 7 and n not in (1, 2, 127, 128, 300):
                    continue  # points at every size, lines and planes at every 7th
                got = M[idx](E[idx]).values[pos]
                assert np.array_equal(_bits(got), _bits(alone[name])), (name, n, pos)


def test_one_motor_broadcast_over_a_batch_equals_alone():
    rng = np.random.default_rng(14)
    M = _random_motors(rng, 1)[0]
    X = cga.up(rng.normal(size=(300, 3)))
    alone = M(X[3]).values
    for n in (4, 5, 50, 127, 128, 300):
        assert np.array_equal(_bits(M(X[:n]).values[3]), _bits(alone)), n


def test_compact_motor_kernels_alone_equal_batched():
    rng = np.random.default_rng(15)
    m = cga.motor_array(_random_motors(rng, 300))
    x = rng.normal(size=(300, 3))
    mp, pts = cga.motor_product(m[2], m[3]), cga.apply_motor_to_points(m[2], x[2])
    for n in (4, 5, 127, 128, 300):
        other = m[:n].copy()
        other[2] = m[3]
        assert np.array_equal(cga.motor_product(m[:n], other)[2], mp), n
        assert np.array_equal(cga.apply_motor_to_points(m[:n], x[:n])[2], pts), n


@pytest.mark.parametrize("kind", ["gp", "op", "ip", "sp"])
def test_accumulate_path_equals_per_term_additions(kind, monkeypatch):
    """Small batches sum the terms with one np.add.accumulate over a -0.0-padded layout; the
    one-addition-per-term-position path (the oracle) gives the same bits, signed zeros and
    items with a zero (or -0.0) blade in a denser batch included."""
    rng = np.random.default_rng(16)
    a = rng.normal(size=(40, 32))
    b = rng.normal(size=(40, 32))
    a[:, rng.random(32) < 0.3] = 0
    a[3] = 0.0
    a[4] = -0.0  # all-zero items: every sum is +-0
    b[5, ::2] = -0.0
    got = _engine.product(a, b, kind)
    monkeypatch.setattr(_engine, "ACCUMULATE_MIN_TERMS", 10**6)
    want = _engine.product(a, b, kind)
    assert np.array_equal(_bits(got), _bits(want))


def test_a_batch_of_one_equals_the_single_item():
    """A (1, 32) batch (or (1, 1, 32)) runs the single-item float kernel: same bits as the
    1-D call and as the same item inside a bigger batch."""
    rng = np.random.default_rng(17)
    a = rng.normal(size=(9, 32))
    b = rng.normal(size=(9, 32))
    a[:, rng.random(32) < 0.4] = 0
    for kind in ("gp", "op", "ip", "lc", "rc", "sp"):
        big = _engine.product(a, b, kind)
        one = _engine.product(a[4:5], b[4:5], kind)
        assert one.shape == (1, 32)
        assert np.array_equal(_bits(one[0]), _bits(_engine.product(a[4], b[4], kind)))
        assert np.array_equal(_bits(one[0]), _bits(big[4]))
        assert _engine.product(a[4:5, None], b[4], kind).shape == (1, 1, 32)
