"""Sparse product engine: products of coefficient arrays from precomputed sub-tables.

For a product ``a (op) b`` the engine looks at which of the 32 blades are non-zero anywhere in
``a`` and in ``b`` (one vectorised ``any`` over the batch) and fetches (or builds once and
caches) the contributing blade pairs ``(i, j)`` for that pair of blade sets. Each output
coefficient is then ONE fixed sum, the same for every batch size:

    o[k] = s_0 a_i0 b_j0 + s_1 a_i1 b_j1 + ...     (signs s = +-1; positive terms first,
                                                    then the negative ones, added left to right)

evaluated by three paths that perform exactly the same IEEE operations per item (products
``a_i * b_j``, negation, additions in that order; no matmul, no FMA, no pairwise summation),
so an item's result does not depend on what it is batched with (bit-identical whether alone
or at any position of a batch of any size; zero blades that are non-zero elsewhere in the
batch only add exact zeros):

* single items (also a batch of one): a straight-line kernel generated from the sparse Cayley
  table (``o[k] = a0 * b3 - a1 * b2 + ...``), run on plain Python floats;
* small batches (< ``KERNEL_MIN_BATCH``): the same sums vectorised over the terms — one
  gather-multiply for all pair products, then one in-place addition per term position
  (outputs sorted by their number of terms, so every step is a contiguous slice);
* big batches: the generated kernel run on component-major numpy rows (the result's
  ``values`` is a trailing-axis view of a ``(32, *batch)`` array, so chained products stay
  component-major without transposes).

A point times a motor costs 5 x 12 pairs instead of 32 x 32. No Python loop over batch items
runs at call time.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from . import _tables as t


class _Plan(NamedTuple):
    """Everything one (kind, blades of a, blades of b) pattern needs, built once and cached."""

    kernel: object  # generated straight-line kernel(A rows, B rows, o) for numpy rows
    floats: object  # the same expressions on two lists of 32 floats -> list of 32 floats
    ia0: np.ndarray  # non-zero blades of a (kernel argument rows)
    ib0: np.ndarray  # non-zero blades of b
    ia: np.ndarray  # small-batch path: pair (i, j) of every term, step-major order
    ib: np.ndarray
    signs: np.ndarray | None  # +-1 per term (None: all +1)
    out: np.ndarray  # output blades, sorted by decreasing number of terms
    steps: tuple  # ((offset, count), ...): term position p of the first `count` outputs
    width: int  # most terms of an output; the padded layout below has `width` slots per output
    pia: np.ndarray  # padded path: output-major (len(out), width) slots, pair (i, j) per slot
    pib: np.ndarray
    psigns: np.ndarray | None  # +-1 per slot (None: all +1)
    ppad: np.ndarray | None  # the padding slots (set to -0.0; None: no padding)


_CACHE: dict[tuple[str, bytes, bytes], _Plan] = {}
_MAX_CACHE = 4096
#: batches at least this big run the generated kernels on numpy rows (smaller ones the
#: vectorised per-term sums; both compute each item by the same float operations)
KERNEL_MIN_BATCH = 128
#: small batches whose outputs have at least this many terms add them with one sequential
#: ``np.add.accumulate`` over a padded (outputs, width) layout instead of one addition per term
#: position (same additions in the same order; the padding adds -0.0, which changes nothing)
ACCUMULATE_MIN_TERMS = 4


def nonzero_blades(v: np.ndarray) -> np.ndarray:
    """Boolean (32,) mask of the blades that are non-zero anywhere in the batch ``v``."""
    if v.ndim == 1:
        return v != 0
    if v.size <= 4096:  # small: one reduce over the floats themselves (non-zero, NaN included, is true)
        return np.logical_or.reduce(v if v.ndim == 2 else v.reshape(-1, v.shape[-1]), axis=0)
    return np.logical_or.reduce(v != 0, axis=0 if v.ndim == 2 else tuple(range(v.ndim - 1)))


def _terms(kind: str, ia0: np.ndarray, ib0: np.ndarray) -> dict[int, list[tuple[int, int, float]]]:
    """Per output blade ``k``: its terms ``(i, j, sign)`` in summation order (positive first)."""
    s = t.SIGNS[kind][np.ix_(ia0, ib0)]
    k = t.PRODUCT_INDEX[np.ix_(ia0, ib0)]
    pa, pb = np.nonzero(s)  # row-major: ordered by (i, j)
    terms: dict[int, list[tuple[int, int, float]]] = {}
    for x, y in zip(pa.tolist(), pb.tolist(), strict=True):  # build time only
        terms.setdefault(int(k[x, y]), []).append((int(ia0[x]), int(ib0[y]), float(s[x, y])))
    return {kk: sorted(v, key=lambda term: term[2] < 0) for kk, v in terms.items()}


def _plan(kind: str, ma: np.ndarray, mb: np.ndarray) -> _Plan:
    key = (kind, ma.tobytes(), mb.tobytes())
    hit = _CACHE.get(key)
    if hit is not None:
        return hit
    ia0 = np.flatnonzero(ma)
    ib0 = np.flatnonzero(mb)
    terms = _terms(kind, ia0, ib0)
    # the kernel: o[k] = p0 + p1 - p2 ... (or -p0 - p1 ... when all are negative), left to right
    exprs = {}
    for k in sorted(terms):
        ts = terms[k]
        expr = " ".join(("+ " if sg > 0 else "- ") + f"a{i} * b{j}" for i, j, sg in ts)
        exprs[k] = expr[2:] if ts[0][2] > 0 else "-" + expr[2:]  # "-a0 * b3" is (-a0) * b3
    # rows kernel (numpy rows of the non-zero blades) and float kernel (two lists of 32 floats):
    # the same expressions, so the same operations per item
    rows = ["def kernel(A, B, o):"]
    if len(ia0):
        rows.append("    " + ", ".join(f"a{i}" for i in ia0.tolist()) + ", = A")
    if len(ib0):
        rows.append("    " + ", ".join(f"b{j}" for j in ib0.tolist()) + ", = B")
    rows += [f"    o[{k}] = {e}" for k, e in exprs.items()] + ["    return o"]
    flt = ["def floats(A, B):",
           "    " + ", ".join(f"a{i}" for i in range(t.N_BLADES)) + ", = A",
           "    " + ", ".join(f"b{j}" for j in range(t.N_BLADES)) + ", = B",
           "    return [" + ", ".join(exprs.get(k, "0.0") for k in range(t.N_BLADES)) + "]"]
    ns: dict = {}
    src = "\n".join(rows) + "\n\n" + "\n".join(flt)
    exec(compile(src, f"<cga {kind} kernel>", "exec"), ns)  # noqa: S102
    # the same sums, step-major: step p adds term p of every output that has more than p terms
    out = sorted(terms, key=lambda kk: -len(terms[kk]))
    counts = [len(terms[kk]) for kk in out]
    order: list[tuple[int, int, float]] = []
    steps = []
    for p in range(counts[0] if counts else 0):
        c = sum(1 for n in counts if n > p)
        steps.append((len(order), c))
        order.extend(terms[kk][p] for kk in out[:c])
    signs = np.array([sg for _, _, sg in order])
    width = counts[0] if counts else 0
    # a padding slot repeats its output's first term (so it computes no product that is not
    # computed anyway: no new floating-point warnings), then gets overwritten with -0.0
    slots = [terms[kk][q if q < len(terms[kk]) else 0] for kk in out for q in range(width)]
    pad = np.array([o * width + q for o, kk in enumerate(out) for q in range(len(terms[kk]), width)],
                   dtype=np.intp)
    psigns = np.array([s[2] for s in slots])
    plan = _Plan(
        ns["kernel"], ns["floats"], ia0, ib0,
        np.array([i for i, _, _ in order], dtype=np.intp),
        np.array([j for _, j, _ in order], dtype=np.intp),
        None if np.all(signs > 0) else signs,
        np.array(out, dtype=np.intp), tuple(steps), width,
        np.array([s[0] for s in slots], dtype=np.intp), np.array([s[1] for s in slots], dtype=np.intp),
        None if np.all(psigns > 0) else psigns, pad if pad.size else None,
    )
    if len(_CACHE) >= _MAX_CACHE:
        _CACHE.clear()
    _CACHE[key] = plan
    return plan


def product(a: np.ndarray, b: np.ndarray, kind: str = "gp") -> np.ndarray:
    """Product of coefficient arrays ``a (..., 32)`` and ``b (..., 32)`` (batch broadcast).

    ``kind``: ``gp`` geometric, ``op`` outer, ``ip`` symmetric inner, ``lc``/``rc`` left/right
    contraction, ``sp`` scalar product. Each item's result is bit-identical whatever the batch
    it comes in (see the module docstring).
    """
    if a.ndim == 1 and b.ndim == 1:  # single items: the kernel on Python floats
        return np.array(_plan(kind, a != 0, b != 0).floats(a.tolist(), b.tolist()))
    if a.size == t.N_BLADES and b.size == t.N_BLADES:  # a batch of one item: the same kernel
        a1, b1 = a.reshape(t.N_BLADES), b.reshape(t.N_BLADES)
        res = np.array(_plan(kind, a1 != 0, b1 != 0).floats(a1.tolist(), b1.tolist()))
        return res.reshape(*(a.shape if a.ndim >= b.ndim else b.shape)[:-1], t.N_BLADES)
    if a.ndim == 1:  # a constant times a batch (the common case): no broadcasting to work out
        shape = b.shape[:-1]
    elif b.ndim == 1:
        shape = a.shape[:-1]
    else:
        shape = a.shape[:-1]
        if b.shape[:-1] != shape:
            shape = np.broadcast_shapes(shape, b.shape[:-1])
    plan = _plan(kind, nonzero_blades(a), nonzero_blades(b))
    if math.prod(shape) >= KERNEL_MIN_BATCH:
        o = np.zeros((t.N_BLADES, *shape), dtype=np.float64)
        plan.kernel(np.moveaxis(a, -1, 0)[plan.ia0], np.moveaxis(b, -1, 0)[plan.ib0], o)
        return np.moveaxis(o, 0, -1)
    res = np.zeros((*shape, t.N_BLADES), dtype=np.float64)
    if plan.width >= ACCUMULATE_MIN_TERMS:
        p = a.take(plan.pia, axis=-1) * b.take(plan.pib, axis=-1)
        if plan.psigns is not None:
            p *= plan.psigns
        if plan.ppad is not None:
            p[..., plan.ppad] = -0.0  # x + (-0.0) == x for every x, signed zeros included
        # term 0, then + term 1, + term 2, ... of every output: accumulate is sequential
        acc = np.add.accumulate(p.reshape(*shape, plan.out.size, plan.width), axis=-1)
        res[..., plan.out] = acc[..., -1]
    elif plan.steps:
        p = a.take(plan.ia, axis=-1) * b.take(plan.ib, axis=-1)  # take: the same gather, cheaper
        if plan.signs is not None:
            p *= plan.signs  # exact: -(a_i b_j)
        off, c = plan.steps[0]
        acc = p[..., :c]  # term 0 of every output (step 0 covers all of them)
        for off, c in plan.steps[1:]:  # loop over term positions, not over items
            acc[..., :c] += p[..., off:off + c]
        res[..., plan.out] = acc
    return res


def left_matrix(a: np.ndarray) -> np.ndarray:
    """Matrix ``(..., 32, 32)`` of ``x -> a * x`` (column j = a * blade_j)."""
    m = np.zeros((*a.shape[:-1], t.N_BLADES, t.N_BLADES), dtype=np.float64)
    i = np.arange(t.N_BLADES)[:, None]
    j = np.arange(t.N_BLADES)[None, :]
    m[..., t.PRODUCT_INDEX[i, j], np.broadcast_to(j, (32, 32))] = (
        a[..., :, None] * t.PRODUCT_SIGN[i, j]
    )
    return m
