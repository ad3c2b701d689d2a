"""The ``Multivector`` type of G(4,1): a numpy array with a trailing axis of 32 coefficients.

Conventions (see docs/cga.md):

* ``A * B`` geometric product, ``A ^ B`` outer product, ``A | B`` the symmetric ("fat dot")
  inner product ``sum_rs <A_r B_s>_|r-s|`` (scalars included; same as kingdon's ``|``) — the
  paper's "·". ``A.lc(B)`` / ``A.rc(B)`` left / right contractions.
* ``~A`` reverse ``sum_r (-1)^(r(r-1)/2) <A>_r`` (eq. 8), ``A.involute()`` grade involution,
  ``A.conjugate()`` Clifford conjugate.
* ``A.dual() = A I^-1 = -A I`` (``I = e12345``, ``I² = -1``), ``A.undual() = A I``.
  OPNS = dual(IPNS), IPNS = undual(OPNS).
* ``M(X) = M X ~M`` sandwich (for normalised versors ``~M = M^-1``).

Batch axes broadcast in every binary operation. Multiplying by a Python/numpy scalar or by an
array of shape ``batch`` scales per item.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np

from . import _engine
from . import _tables as t


class Multivector:
    """Multivector(s) of G(4,1); ``values`` has shape ``(*batch, 32)`` in ``BLADES`` order."""

    __slots__ = ("values",)
    __array_ufunc__ = None  # make numpy defer to our reflected operators

    values: np.ndarray

    def __init__(self, values: Any) -> None:
        v = np.asarray(values, dtype=np.float64)
        if v.ndim == 0 or v.shape[-1] != t.N_BLADES:
            raise ValueError(f"Multivector needs a trailing axis of 32 coefficients, got {v.shape}")
        object.__setattr__(self, "values", v)

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError("Multivector is immutable")

    def __reduce__(self) -> tuple:
        return (Multivector, (np.ascontiguousarray(self.values),))

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_blades(cls, coeffs: dict[str, Any], shape: tuple[int, ...] = ()) -> Multivector:
        """Build from ``{"e12": c, ...}``; coefficients may be arrays of the batch shape."""
        arrays = {k: np.asarray(v, dtype=np.float64) for k, v in coeffs.items()}
        shape = np.broadcast_shapes(shape, *(a.shape for a in arrays.values()))
        v = np.zeros((*shape, t.N_BLADES))
        for name, a in arrays.items():  # loop over the given names, not at product time
            v[..., t.BLADE_INDEX[_canon(name)]] += a * _name_sign(name)
        return cls(v)

    @classmethod
    def scalar_mv(cls, s: Any) -> Multivector:
        """Scalar multivector(s) ``s`` (any shape)."""
        s = np.asarray(s, dtype=np.float64)
        v = np.zeros((*s.shape, t.N_BLADES))
        v[..., 0] = s
        return cls(v)

    # ------------------------------------------------------------------ array protocol
    @property
    def shape(self) -> tuple[int, ...]:
        """Batch shape (without the trailing 32)."""
        return self.values.shape[:-1]

    def __len__(self) -> int:
        if not self.shape:
            raise TypeError("len() of a single multivector")
        return self.shape[0]

    def __getitem__(self, key: Any) -> Any:
        """``mv["e12"]`` -> coefficient array; ``mv[i]`` / ``mv[mask]`` -> batch item(s)."""
        if isinstance(key, str):
            return self.values[..., t.BLADE_INDEX[_canon(key)]] * _name_sign(key)
        if not isinstance(key, tuple):
            key = (key,)
        return Multivector(self.values[(*key, slice(None))])

    def __iter__(self):
        for i in range(len(self)):
            yield self[i]

    # ------------------------------------------------------------------ products
    def _bin(self, other: Any, kind: str) -> Multivector:
        o = other if type(other) is Multivector else _coerce(other)
        if o is None:
            return NotImplemented
        return _wrap(_engine.product(self.values, o.values, kind))

    def _rbin(self, other: Any, kind: str) -> Multivector:
        o = _coerce(other)
        if o is None:
            return NotImplemented
        return _wrap(_engine.product(o.values, self.values, kind))

    def __mul__(self, other: Any) -> Multivector:
        if type(other) is Multivector:
            return _wrap(_engine.product(self.values, other.values, "gp"))
        if _is_scalar_like(other):
            return Multivector(self.values * np.asarray(other, dtype=np.float64)[..., None])
        return self._bin(other, "gp")

    def __rmul__(self, other: Any) -> Multivector:
        if _is_scalar_like(other):
            return Multivector(self.values * np.asarray(other, dtype=np.float64)[..., None])
        return self._rbin(other, "gp")

    def __truediv__(self, other: Any) -> Multivector:
        if _is_scalar_like(other):
            return Multivector(self.values / np.asarray(other, dtype=np.float64)[..., None])
        if isinstance(other, Multivector):
            return self * other.inverse()
        return NotImplemented

    def __xor__(self, other: Any) -> Multivector:
        return self._bin(other, "op")

    def __rxor__(self, other: Any) -> Multivector:
        return self._rbin(other, "op")

    def __or__(self, other: Any) -> Multivector:
        return self._bin(other, "ip")

    def __ror__(self, other: Any) -> Multivector:
        return self._rbin(other, "ip")

    def lc(self, other: Multivector) -> Multivector:
        """Left contraction ``A ⌋ B = sum_rs <A_r B_s>_(s-r)``."""
        return self._bin(other, "lc")

    def rc(self, other: Multivector) -> Multivector:
        """Right contraction ``A ⌊ B = sum_rs <A_r B_s>_(r-s)``."""
        return self._bin(other, "rc")

    def sp(self, other: Multivector) -> np.ndarray:
        """Scalar product ``<A B>_0`` as an array of the batch shape."""
        return _engine.product(self.values, _coerce(other).values, "sp")[..., 0]

    def __call__(self, x: Multivector) -> Multivector:
        """Sandwich ``M X ~M`` (eq. 14); for a motor use a normalised ``M``."""
        return self * x * ~self

    # ------------------------------------------------------------------ linear
    def __add__(self, other: Any) -> Multivector:
        o = _coerce(other)
        if o is None:
            return NotImplemented
        return Multivector(self.values + o.values)

    __radd__ = __add__

    def __sub__(self, other: Any) -> Multivector:
        o = _coerce(other)
        if o is None:
            return NotImplemented
        return Multivector(self.values - o.values)

    def __rsub__(self, other: Any) -> Multivector:
        o = _coerce(other)
        if o is None:
            return NotImplemented
        return Multivector(o.values - self.values)

    def __neg__(self) -> Multivector:
        return Multivector(-self.values)

    def __pos__(self) -> Multivector:
        return self

    # ------------------------------------------------------------------ involutions
    def __invert__(self) -> Multivector:
        """Reverse ``~A`` (eq. 8)."""
        return _wrap(self.values * t.REVERSE_SIGN)

    def reverse(self) -> Multivector:
        """Reverse ``~A = sum_r (-1)^(r(r-1)/2) <A>_r`` (eq. 8)."""
        return ~self

    def involute(self) -> Multivector:
        """Grade involution ``sum_r (-1)^r <A>_r``."""
        return Multivector(self.values * t.INVOLUTION_SIGN)

    def conjugate(self) -> Multivector:
        """Clifford conjugate ``sum_r (-1)^(r(r+1)/2) <A>_r``."""
        return Multivector(self.values * t.CONJUGATE_SIGN)

    def grade(self, *grades: int | Iterable[int]) -> Multivector:
        """Grade projection ``<A>_k`` (several grades: their sum)."""
        gs: list[int] = []
        for g in grades:
            gs.extend([g] if isinstance(g, int | np.integer) else list(g))
        keep = np.isin(t.GRADES, gs)
        return Multivector(self.values * keep)

    def even(self) -> Multivector:
        """Even part ``<A>_0 + <A>_2 + <A>_4``."""
        return self.grade(0, 2, 4)

    def odd(self) -> Multivector:
        """Odd part ``<A>_1 + <A>_3 + <A>_5``."""
        return self.grade(1, 3, 5)

    def grades(self, tol: float = 0.0) -> tuple[int, ...]:
        """Grades with a coefficient above ``tol`` anywhere in the batch."""
        nz = np.abs(self.values.reshape(-1, t.N_BLADES)).max(axis=0, initial=0.0) > tol
        return tuple(sorted(set(t.GRADES[nz].tolist())))

    # ------------------------------------------------------------------ duality
    def dual(self) -> Multivector:
        """``A* = A I^-1 = -A I`` (OPNS from IPNS)."""
        return -(self * I)

    def undual(self) -> Multivector:
        """``A I`` (IPNS from OPNS); ``A.dual().undual() == A``."""
        return self * I

    # ------------------------------------------------------------------ norms, inverse
    def scalar(self) -> np.ndarray:
        """Scalar part ``<A>_0`` as an array of the batch shape."""
        return self.values[..., 0]

    def norm2(self) -> np.ndarray:
        """``<A ~A>_0`` (may be negative in this Minkowski algebra)."""
        return _engine.product(self.values, (~self).values, "sp")[..., 0]

    def norm(self) -> np.ndarray:
        """``sqrt(|<A ~A>_0|)``; for a motor the norm of its rotor part."""
        return np.sqrt(np.abs(self.norm2()))

    def normalized(self) -> Multivector:
        """``A / norm(A)`` (items with zero norm are returned unchanged)."""
        n = self.norm()
        n = np.where(n == 0, 1.0, n)
        return self / n

    def inverse(self) -> Multivector:
        """``A^-1`` with ``A A^-1 = 1``.

        Versors and blades: ``~A / <A ~A>_0`` (used when ``A ~A`` is a scalar). Anything else:
        solve the 32x32 left-multiplication system (batched). Raises ``ZeroDivisionError`` for
        a non-invertible element.
        """
        rev = ~self
        aar = _engine.product(self.values, rev.values, "gp")
        s = aar[..., 0]
        rest = np.abs(aar[..., 1:]).max(axis=-1, initial=0.0)
        scale = np.abs(self.values).max(axis=-1, initial=0.0) ** 2
        if np.all(rest <= 1e-12 * np.maximum(scale, 1e-300)) and np.all(s != 0):
            return Multivector(rev.values / s[..., None])
        m = _engine.left_matrix(self.values)
        one = np.zeros(self.values.shape)
        one[..., 0] = 1.0
        try:
            x = np.linalg.solve(m, one[..., None])[..., 0]
        except np.linalg.LinAlgError as exc:
            raise ZeroDivisionError("multivector is not invertible") from exc
        return Multivector(x)

    # ------------------------------------------------------------------ misc
    def allclose(self, other: Any, rtol: float = 1e-9, atol: float = 1e-9) -> bool:
        """``np.allclose`` of the coefficients (batch shapes broadcast)."""
        return bool(np.allclose(self.values, _coerce(other).values, rtol=rtol, atol=atol))

    def __repr__(self) -> str:
        if self.shape:
            return f"Multivector(shape={self.shape}, grades={self.grades()})"
        terms = [
            f"{c:+.6g}" + ("" if n == "1" else f"*{n}")
            for c, n in zip(self.values.tolist(), BLADES, strict=True)
            if c != 0
        ]
        return "Multivector(" + (" ".join(terms) if terms else "0") + ")"


BLADES = t.BLADES


def _wrap(v: np.ndarray) -> Multivector:
    """Internal constructor for arrays already known to be float64 (..., 32)."""
    obj = object.__new__(Multivector)
    object.__setattr__(obj, "values", v)
    return obj


def _canon(name: str) -> str:
    if name in t.BLADE_INDEX:
        return name
    if name in ("", "e", "1"):
        return "1"
    digits = name[1:]
    return "e" + "".join(sorted(digits))


def _name_sign(name: str) -> float:
    """Sign of a blade name like ``e31`` relative to the canonical ``e13``."""
    if name in t.BLADE_INDEX or name in ("", "e", "1"):
        return 1.0
    d = [int(c) for c in name[1:]]
    inv = sum(1 for i in range(len(d)) for j in range(i + 1, len(d)) if d[i] > d[j])
    return -1.0 if inv % 2 else 1.0


def _is_scalar_like(x: Any) -> bool:
    return isinstance(x, int | float | np.ndarray | np.number) and not isinstance(x, bool)


def _coerce(x: Any) -> Multivector | None:
    if isinstance(x, Multivector):
        return x
    if _is_scalar_like(x):
        a = np.asarray(x, dtype=np.float64)
        v = np.zeros((*a.shape, t.N_BLADES))
        v[..., 0] = a
        return Multivector(v)
    return None


def basis_blade(name: str) -> Multivector:
    """Unit basis blade by name (``"e12"``, ``"e31"`` = ``-e13``); read-only ``values``."""
    v = np.zeros(t.N_BLADES)
    v[t.BLADE_INDEX[_canon(name)]] = _name_sign(name)
    return frozen(Multivector(v))


def frozen(mv: Multivector) -> Multivector:
    """``mv`` with read-only ``values`` (module constants: an in-place edit would change the
    algebra for every user; ``Multivector(arr)`` keeps a view of ``arr``, so only freeze
    arrays nobody else holds)."""
    mv.values.setflags(write=False)
    return mv


I = basis_blade("e12345")
