"""Sparse product engine: products of coefficient arrays from precomputed sub-tables.

Two paths, both driven by the set of blades that are non-zero anywhere in each operand:

* big batches: a straight-line kernel generated (once per kind and blade-set pair, cached)
  from the sparse Cayley table, ``o[k] = a0 * b3 - a1 * b2 + ...``, run on component-major
  rows (the result's ``values`` is a trailing-axis view of a ``(32, *batch)`` array, so chained
  products stay component-major without transposes);
* single items and small batches: the matmul form below.


For a product ``a (op) b`` the engine looks at which of the 32 blades are non-zero anywhere in
``a`` and in ``b`` (one vectorised ``any`` over the batch), and fetches (or builds once and
caches) the sub-table for that pair of blade sets: the list of contributing blade pairs
``(i, j)`` and a ``(pairs, outputs)`` matrix of signs. The product is then

    out[..., K] = (a[..., I] * b[..., J]) @ S

— one gather, one multiply and one small matmul, whatever the batch shape. A point times a
motor costs 5 x 12 pairs instead of 32 x 32. No Python loop over blades or batch items runs at
call time.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from . import _tables as t


class _SubTable(NamedTuple):
    ia: np.ndarray
    ib: np.ndarray
    out: np.ndarray
    signs: np.ndarray  # (pairs, len(out))
    ia0: np.ndarray  # non-zero blades of a
    ib0: np.ndarray  # non-zero blades of b
    full: np.ndarray  # (pairs, 32): (a[ia] * b[ib]) @ full, single-item path


_CACHE: dict[tuple[str, bytes, bytes], _SubTable] = {}
_KERNELS: dict[tuple[str, bytes, bytes], tuple] = {}
_MAX_CACHE = 4096
#: batches at least this big use the generated straight-line kernels
KERNEL_MIN_BATCH = 128


def nonzero_blades(v: np.ndarray) -> np.ndarray:
    """Boolean (32,) mask of the blades that are non-zero anywhere in the batch ``v``."""
    if v.ndim == 1:
        return v != 0
    return np.any(v != 0, axis=tuple(range(v.ndim - 1)))


def _subtable(kind: str, ma: np.ndarray, mb: np.ndarray) -> _SubTable:
    key = (kind, ma.tobytes(), mb.tobytes())
    sub = _CACHE.get(key)
    if sub is not None:
        return sub
    ia0 = np.flatnonzero(ma)
    ib0 = np.flatnonzero(mb)
    s = t.SIGNS[kind][np.ix_(ia0, ib0)]
    k = t.PRODUCT_INDEX[np.ix_(ia0, ib0)]
    pa, pb = np.nonzero(s)
    out = np.unique(k[pa, pb])
    signs = np.zeros((len(pa), len(out)))
    signs[np.arange(len(pa)), np.searchsorted(out, k[pa, pb])] = s[pa, pb]
    full = np.zeros((len(pa), t.N_BLADES))
    full[np.arange(len(pa)), k[pa, pb]] = s[pa, pb]
    sub = _SubTable(ia0[pa], ib0[pb], out, signs, ia0, ib0, full)
    if len(_CACHE) >= _MAX_CACHE:
        _CACHE.clear()
    _CACHE[key] = sub
    return sub


def _kernel(kind: str, ma: np.ndarray, mb: np.ndarray) -> tuple:
    key = (kind, ma.tobytes(), mb.tobytes())
    hit = _KERNELS.get(key)
    if hit is not None:
        return hit
    sub = _subtable(kind, ma, mb)
    ia0, ib0 = sub.ia0, sub.ib0
    la = {int(g): i for i, g in enumerate(ia0)}
    lb = {int(g): i for i, g in enumerate(ib0)}
    s = t.SIGNS[kind]
    lines = ["def kernel(A, B, o):"]
    if len(ia0):
        lines.append("    " + ", ".join(f"a{i}" for i in range(len(ia0))) + ", = A")
    if len(ib0):
        lines.append("    " + ", ".join(f"b{i}" for i in range(len(ib0))) + ", = B")
    terms: dict[int, list[tuple[float, str]]] = {}
    for i, j in zip(sub.ia.tolist(), sub.ib.tolist(), strict=True):  # build time only
        k = int(t.PRODUCT_INDEX[i, j])
        terms.setdefault(k, []).append((float(s[i, j]), f"a{la[i]} * b{lb[j]}"))
    for k in sorted(terms):
        ts = sorted(terms[k], key=lambda st: st[0] < 0)
        if ts[0][0] < 0:
            expr = "-(" + " + ".join(p for _, p in ts) + ")"
        else:
            expr = " ".join(("+ " if sg > 0 else "- ") + p for sg, p in ts)[2:]
        lines.append(f"    o[{k}] = {expr}")
    lines.append("    return o")
    ns: dict = {}
    exec(compile("\n".join(lines), f"<cga {kind} kernel>", "exec"), ns)  # noqa: S102
    hit = (ns["kernel"], ia0, ib0)
    if len(_KERNELS) >= _MAX_CACHE:
        _KERNELS.clear()
    _KERNELS[key] = hit
    return hit


def product(a: np.ndarray, b: np.ndarray, kind: str = "gp") -> np.ndarray:
    """Product of coefficient arrays ``a (..., 32)`` and ``b (..., 32)`` (batch broadcast).

    ``kind``: ``gp`` geometric, ``op`` outer, ``ip`` symmetric inner, ``lc``/``rc`` left/right
    contraction, ``sp`` scalar product.
    """
    if a.ndim == 1 and b.ndim == 1:  # single items: two gathers, one multiply, one matmul
        sub = _subtable(kind, a != 0, b != 0)
        return (a[sub.ia] * b[sub.ib]) @ sub.full
    shape = np.broadcast_shapes(a.shape[:-1], b.shape[:-1])
    ma, mb = nonzero_blades(a), nonzero_blades(b)
    if int(np.prod(shape)) >= KERNEL_MIN_BATCH:
        kernel, ia0, ib0 = _kernel(kind, ma, mb)
        o = np.zeros((t.N_BLADES, *shape), dtype=np.float64)
        kernel(np.moveaxis(a, -1, 0)[ia0], np.moveaxis(b, -1, 0)[ib0], o)
        return np.moveaxis(o, 0, -1)
    sub = _subtable(kind, ma, mb)
    res = np.zeros((*shape, t.N_BLADES), dtype=np.result_type(a, b, np.float64))
    if len(sub.out):
        res[..., sub.out] = (a[..., sub.ia] * b[..., sub.ib]) @ sub.signs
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
