"""Basis blades and multiplication tables of G(4,1), built once at import.

Basis vectors ``e1 e2 e3 e4 e5`` with ``e1² = e2² = e3² = e4² = +1`` and ``e5² = -1``.
A basis blade is stored as a bitmask (bit ``i`` set = contains ``e(i+1)``). Coefficient order
(``BLADES``) is by grade, then lexicographic: ``1, e1..e5, e12, e13, e14, e15, e23, ...,
e12345`` — the order of ``clifford`` and ``kingdon``.

Product of two basis blades ``e_A e_B = sign(A, B) e_(A xor B)`` where ``sign`` is the
parity of the swaps that bring the concatenation into canonical order times the metric
factor of every shared basis vector (only ``e5`` contributes ``-1``).

All tables are small numpy arrays computed with vectorised numpy (no per-blade loop except
over the 5 basis vectors); nothing here is called per product.
"""

from __future__ import annotations

import numpy as np

N_VECTORS = 5
METRIC = (1.0, 1.0, 1.0, 1.0, -1.0)
N_BLADES = 32

_POP = np.array([bin(m).count("1") for m in range(N_BLADES)], dtype=np.int64)

#: bitmask of each blade, in coefficient order
MASKS = np.array(
    sorted(range(N_BLADES), key=lambda m: (_POP[m], [i for i in range(N_VECTORS) if m >> i & 1])),
    dtype=np.int64,
)
#: coefficient index of each bitmask
INDEX_OF_MASK = np.empty(N_BLADES, dtype=np.int64)
INDEX_OF_MASK[MASKS] = np.arange(N_BLADES)
#: grade of each blade (coefficient order)
GRADES = _POP[MASKS]
#: blade names in coefficient order: "1", "e1", ..., "e12", ..., "e12345"
BLADES: tuple[str, ...] = tuple(
    "1" if m == 0 else "e" + "".join(str(i + 1) for i in range(N_VECTORS) if m >> i & 1)
    for m in MASKS.tolist()
)
BLADE_INDEX: dict[str, int] = {name: i for i, name in enumerate(BLADES)}


def _product_tables() -> tuple[np.ndarray, np.ndarray]:
    a = MASKS[:, None]
    b = MASKS[None, :]
    swaps = np.zeros((N_BLADES, N_BLADES), dtype=np.int64)
    for k in range(N_VECTORS):  # import-time loop over the 5 basis vectors only
        swaps += ((b >> k) & 1) * _POP[a >> (k + 1)]
    sign = np.where(swaps % 2 == 0, 1.0, -1.0)
    for k, g in enumerate(METRIC):
        if g < 0:
            sign = np.where((a & b) >> k & 1, -sign, sign)
    return INDEX_OF_MASK[a ^ b], sign


#: PRODUCT_INDEX[i, j] = index k of blade_i * blade_j; PRODUCT_SIGN[i, j] = its sign (+-1)
PRODUCT_INDEX, PRODUCT_SIGN = _product_tables()
_GI = GRADES[:, None]
_GJ = GRADES[None, :]
_GK = GRADES[PRODUCT_INDEX]

#: which blade pairs contribute to each product kind
KIND_MASKS: dict[str, np.ndarray] = {
    "gp": np.ones((N_BLADES, N_BLADES), dtype=bool),
    "op": _GK == _GI + _GJ,
    "ip": _GK == np.abs(_GI - _GJ),  # symmetric ("fat dot") inner product, incl. scalars
    "lc": _GK == _GJ - _GI,
    "rc": _GK == _GI - _GJ,
    "sp": _GK == 0,
}
#: signed tables per kind: SIGNS[kind][i, j] in {-1, 0, +1}
SIGNS: dict[str, np.ndarray] = {k: np.where(m, PRODUCT_SIGN, 0.0) for k, m in KIND_MASKS.items()}

#: per-blade signs of the involutions
REVERSE_SIGN = np.where((GRADES * (GRADES - 1) // 2) % 2 == 0, 1.0, -1.0)
INVOLUTION_SIGN = np.where(GRADES % 2 == 0, 1.0, -1.0)
CONJUGATE_SIGN = REVERSE_SIGN * INVOLUTION_SIGN


def dense_table(kind: str = "gp") -> np.ndarray:
    """Dense ``(32, 32, 32)`` table ``T[i, j, k]`` with ``(a*b)_k = sum_ij a_i b_j T[i,j,k]``.

    Used as a reference / einsum baseline only; products use sparse sub-tables.
    """
    t = np.zeros((N_BLADES, N_BLADES, N_BLADES))
    i, j = np.meshgrid(np.arange(N_BLADES), np.arange(N_BLADES), indexing="ij")
    t[i, j, PRODUCT_INDEX] = SIGNS[kind]
    return t


# the tables are shared by every product: read-only
for _a in (_POP, MASKS, INDEX_OF_MASK, GRADES, PRODUCT_INDEX, PRODUCT_SIGN, REVERSE_SIGN,
           INVOLUTION_SIGN, CONJUGATE_SIGN, *SIGNS.values(), *KIND_MASKS.values()):
    _a.setflags(write=False)
