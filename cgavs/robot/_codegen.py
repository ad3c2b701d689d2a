"""A tiny straight-line code generator with constant folding and dead-code elimination.

The kinematics kernels of :mod:`cgavs.robot.kernel` are written once, symbolically, in terms
of scalar *values*; a value is either a Python ``float`` (a constant known when the model is
built: an axis direction, a moment, an end-effector offset) or a :class:`Mono`, a constant
times a named variable of the generated code. Multiplying by zero removes a term, by one
costs nothing, and scalings are folded into the linear combination that consumes them, so a
robot whose axes are aligned with the base axes at q = 0 (most DH-derived models) pays only
for the terms that are not zero. The same generated source runs on Python floats (the lean
single-configuration path, ``math.sin``) and on numpy arrays (the batched path, component-major
coefficient arrays of shape ``(N,)``, ``numpy.sin``): only the arithmetic operators are used.

This is the approach that ARCHITECTURE.md measured as the fastest pure-numpy option
(straight-line code from a sparse product table); kingdon does the same for whole algebras.
"""

from __future__ import annotations

import ast
import re
from dataclasses import dataclass


@dataclass(frozen=True)
class Mono:
    """``coef * name + off``: a named variable of the generated code, scaled and shifted by
    constants (folded into whatever consumes it, so they rarely cost an operation)."""

    coef: float
    name: str
    off: float = 0.0


_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


class Emitter:
    """Collects assignments ``name = expression`` and turns them into a Python function."""

    def __init__(self, prefix: str = "t") -> None:
        self.lines: list[tuple[str, str]] = []
        self._count = 0
        self._prefix = prefix
        self._memo: dict[str, str] = {}
        self._lin: dict[str, tuple[dict[str, float], float]] = {}  # name -> (terms, constant)

    # -- variables ---------------------------------------------------------------------
    def _new(self, expr: str) -> Mono:
        known = self._memo.get(expr)
        if known is not None:  # common-subexpression elimination of identical lines
            return Mono(1.0, known)
        name = f"{self._prefix}{self._count}"
        self._count += 1
        self._memo[expr] = name
        self.lines.append((name, expr))
        return Mono(1.0, name)

    def input(self, name: str) -> Mono:
        """A function argument."""
        return Mono(1.0, name)

    def call(self, func: str, arg: float | Mono) -> float | Mono:
        """``func(arg)`` for a unary function known to the generated module (sin, cos)."""
        if isinstance(arg, float):
            import math

            return float(getattr(math, func)(arg))
        return self._new(f"{func}({_fmt_sum([arg], arg.off)})")

    # -- arithmetic --------------------------------------------------------------------
    def mul(self, a: float | Mono, b: float | Mono) -> float | Mono:
        """``a * b`` with constants folded (a variable times a variable emits a line)."""
        if isinstance(a, float) and isinstance(b, float):
            return a * b
        if isinstance(a, float) or isinstance(b, float):
            k, m = (a, b) if isinstance(a, float) else (b, a)
            assert isinstance(m, Mono)
            return 0.0 if k == 0.0 else Mono(k * m.coef, m.name, k * m.off)
        assert isinstance(a, Mono) and isinstance(b, Mono)
        if a.off != 0.0:  # an affine factor is computed once (memoised), not expanded
            a = Mono(1.0, self.materialise(a))
        if b.off != 0.0:
            b = Mono(1.0, self.materialise(b))
        x, y = sorted((a.name, b.name))
        prod = self._new(f"{x}*{y}")
        return Mono(a.coef * b.coef, prod.name)

    def lin(self, *terms: float | Mono) -> float | Mono:
        """The sum of ``terms``. One variable left stays a :class:`Mono` (no line); several
        with coefficients of one magnitude ``g`` emit ``+-x +- y ...`` and return ``g`` times
        it, so scalings travel on to the consumer."""
        const = 0.0
        coefs: dict[str, float] = {}
        for t in terms:
            if isinstance(t, float):
                const += t
            else:
                coefs[t.name] = coefs.get(t.name, 0.0) + t.coef
                const += t.off
        monos = [Mono(c, n) for n, c in coefs.items() if c != 0.0]
        if not monos:
            return const
        if len(monos) == 1:
            return Mono(monos[0].coef, monos[0].name, const)
        g = abs(monos[0].coef)
        if all(abs(m.coef) == g for m in monos):
            monos = [Mono(m.coef / g, m.name) for m in monos]
            if monos[0].coef < 0:  # lead with a plus sign
                g = -g
                monos = [Mono(-m.coef, m.name) for m in monos]
            return Mono(g, self._new_lin(monos, 0.0).name, const)
        return Mono(1.0, self._new_lin(monos, 0.0).name, const)

    def _new_lin(self, monos: list[Mono], const: float) -> Mono:
        """Emit a linear combination and remember its terms (for :func:`_merge_linear`)."""
        out = self._new(_fmt_sum(monos, const))
        self._lin.setdefault(out.name, ({m.name: m.coef for m in monos}, const))
        return out

    def sub(self, a: float | Mono, b: float | Mono) -> float | Mono:
        return self.lin(a, self.neg(b))

    @staticmethod
    def neg(a: float | Mono) -> float | Mono:
        return -a if isinstance(a, float) else Mono(-a.coef, a.name, -a.off)

    def materialise(self, a: float | Mono) -> float | str:
        """An output: a constant, or the name of a variable holding exactly ``a``."""
        if isinstance(a, float):
            return a
        if a.coef == 1.0 and a.off == 0.0:
            return a.name
        return self._new_lin([Mono(a.coef, a.name)], a.off).name

    # -- compilation -------------------------------------------------------------------
    def source(self, func_name: str, args: list[str], outputs: list[float | Mono],
               header: str = "", inline: bool = False, into: bool = False) -> str:
        """Python source of ``def func_name(*args): ...; return (outputs...)`` with every
        assignment that no output depends on removed; with ``inline`` single-use temporaries
        are folded into their reader (faster on floats, measured slower on numpy rows).

        With ``into`` the function is ``func_name(OUT, *args)`` for numpy rows: output ``i``
        is computed straight into the row ``OUT[i]`` by the ufunc that makes it (``out=``),
        constants are broadcast into their rows, and nothing is returned (no copying)."""
        outs = [self.materialise(o) for o in outputs]
        needed = {o for o in outs if isinstance(o, str)}
        kept: list[tuple[str, str]] = []
        for name, expr in reversed(self.lines):
            if name in needed:
                kept.append((name, expr))
                needed.update(_IDENT.findall(expr))
        kept.reverse()
        kept = _merge_linear(kept, self._lin, {o for o in outs if isinstance(o, str)})
        if inline:
            kept = _inline(kept, {o for o in outs if isinstance(o, str)})
        tail: list[tuple[int, float | str]] = []
        if into:
            row: dict[str, int] = {}
            for i, o in enumerate(outs):
                if isinstance(o, str) and o not in row and o not in args:
                    row[o] = i
                else:
                    tail.append((i, o))
            kept = [(n, _into(e, row[n]) if n in row else e) for n, e in kept]
        kept, outs = _allocate(kept, outs, set(args))
        body = [f"    {n} = {e}" for n, e in kept]
        if into:
            body += [f"    OUT[{i}] = {outs[i] if isinstance(o, str) else repr(o)}"
                     for i, o in tail]
            return (f"{header}def {func_name}(OUT, {', '.join(args)}):\n" + "\n".join(body)
                    + "\n")
        ret = ", ".join(repr(o) if isinstance(o, float) else o for o in outs)
        return (f"{header}def {func_name}({', '.join(args)}):\n" + "\n".join(body)
                + f"\n    return ({ret},)\n")

    def count(self, func_args: list[str], outputs: list[float | Mono]) -> int:
        """Number of emitted lines that the outputs need (a cost measure for tests/bench)."""
        src = self.source("_f", func_args, outputs)
        return src.count("\n") - 2


def _merge_linear(lines: list[tuple[str, str]], lin: dict[str, tuple[dict[str, float], float]],
                  keep: set[str]) -> list[tuple[str, str]]:
    """Flatten a linear combination read only once into the linear combination that reads it,
    collecting equal terms: ``u = 0.5*a + b; v = u - 0.5*a`` -> ``v = b``. Exact up to the
    rounding of the collected coefficients (tests compare to 1e-12)."""
    uses: dict[str, int] = {}
    for _, expr in lines:
        for ident in _IDENT.findall(expr):
            uses[ident] = uses.get(ident, 0) + 1
    for k in keep:
        uses[k] = uses.get(k, 0) + 1
    merged: dict[str, tuple[dict[str, float], float]] = {}
    absorbed: set[str] = set()
    out: list[tuple[str, str]] = []
    for name, expr in lines:
        if name not in lin:
            out.append((name, expr))
            continue
        terms, const = lin[name]
        coefs: dict[str, float] = {}
        for t, c in terms.items():
            if t in merged and uses.get(t, 0) == 1 and t not in keep:
                inner, k0 = merged[t]
                absorbed.add(t)
                const += c * k0
                for u, cu in inner.items():
                    coefs[u] = coefs.get(u, 0.0) + c * cu
            else:
                coefs[t] = coefs.get(t, 0.0) + c
        coefs = {t: c for t, c in coefs.items() if c != 0.0}
        merged[name] = (coefs, const)
        monos = [Mono(c, t) for t, c in coefs.items()]
        out.append((name, _fmt_sum(monos, const) if monos else repr(const)))
    return [(n, e) for n, e in out if n not in absorbed]


_UFUNCS = {ast.Add: "_np_add", ast.Sub: "_np_subtract", ast.Mult: "_np_multiply"}


def _into(expr: str, row: int) -> str:
    """``a - b*c`` -> ``_np_subtract(a, b*c, out=OUT[row])``: the last operation writes the
    output row in place (the namespace must bind the ``_np_*`` ufuncs)."""
    node = ast.parse(expr, mode="eval").body
    out = f"out=OUT[{row}]"
    if isinstance(node, ast.BinOp) and type(node.op) in _UFUNCS:
        return (f"{_UFUNCS[type(node.op)]}({ast.unparse(node.left)}, "
                f"{ast.unparse(node.right)}, {out})")
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
        return f"_np_negative({ast.unparse(node.operand)}, {out})"
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and len(node.args) == 1:
        return f"_np_{node.func.id}({ast.unparse(node.args[0])}, {out})"
    return f"_np_copyto_row(OUT, {row}, {expr})"


def _inline(lines: list[tuple[str, str]], keep: set[str]) -> list[tuple[str, str]]:
    """Substitute every temporary read exactly once into its reader, ``t = a*b; u = c - t``
    -> ``u = c - (a*b)``: fewer Python statements on the float path, the same numpy calls."""
    uses: dict[str, int] = {}
    for _, expr in lines:
        for ident in _IDENT.findall(expr):
            uses[ident] = uses.get(ident, 0) + 1
    exprs = dict(lines)
    order = [name for name, _ in lines]
    inline = {n for n in order if uses.get(n, 0) == 1 and n not in keep}
    out: list[tuple[str, str]] = []
    for name in order:
        if name in inline:
            continue
        out.append((name, _expand(exprs[name], exprs, inline)))
    return out


def _expand(expr: str, exprs: dict[str, str], inline: set[str]) -> str:
    return _IDENT.sub(lambda m: (f"({_expand(exprs[m.group(0)], exprs, inline)})"
                                 if m.group(0) in inline else m.group(0)), expr)


def _allocate(lines: list[tuple[str, str]], outs: list, args: set[str]
              ) -> tuple[list[tuple[str, str]], list]:
    """Rename temporaries onto a few reusable slots (linear-scan register allocation).

    A temporary's slot is reused as soon as its last reader has run, so on numpy rows the
    dead arrays are freed at once and the working set stays in cache (with one name per
    temporary, hundreds of (N,) arrays would stay alive until the function returns)."""
    last: dict[str, int] = {}
    for i, (_, expr) in enumerate(lines):
        for ident in _IDENT.findall(expr):
            last[ident] = i
    for o in outs:
        if isinstance(o, str):
            last[o] = len(lines)
    free: list[str] = []
    slot: dict[str, str] = {}
    count = 0
    renamed: list[tuple[str, str]] = []
    for i, (name, expr) in enumerate(lines):
        new_expr = _IDENT.sub(lambda mt: slot.get(mt.group(0), mt.group(0)), expr)
        for ident in set(_IDENT.findall(expr)):
            if ident in slot and last.get(ident) == i and ident not in args:
                free.append(slot[ident])
        if free:
            target = free.pop()
        else:
            target = f"r{count}"
            count += 1
        slot[name] = target
        if last.get(name, -1) <= i:  # never read (cannot happen after DCE) -> free again
            free.append(target)
        renamed.append((target, new_expr))
    return renamed, [slot.get(o, o) if isinstance(o, str) else o for o in outs]


def _fmt_mono(m: Mono) -> str:
    if m.coef == 1.0:
        return m.name
    if m.coef == -1.0:
        return f"-{m.name}"
    return f"{m.coef!r}*{m.name}"


def _fmt_sum(monos: list[Mono], const: float) -> str:
    parts: list[str] = []
    for i, m in enumerate(monos):
        c = m.coef
        if i == 0:
            parts.append(_fmt_mono(m))
        elif c == 1.0:
            parts.append(f" + {m.name}")
        elif c == -1.0:
            parts.append(f" - {m.name}")
        elif c < 0:
            parts.append(f" - {-c!r}*{m.name}")
        else:
            parts.append(f" + {c!r}*{m.name}")
    if const != 0.0:
        parts.append(f" + {const!r}" if const > 0 else f" - {-const!r}")
    return "".join(parts)


def _copyto_row(out, row: int, value):  # noqa: ANN001, ANN202 - generated-code helper
    out[row] = value
    return out[row]


def ufunc_namespace() -> dict:
    """Names that ``into`` sources need (numpy ufuncs with ``out=``)."""
    import numpy as np

    return {"_np_add": np.add, "_np_subtract": np.subtract, "_np_multiply": np.multiply,
            "_np_negative": np.negative, "_np_cos": np.cos, "_np_sin": np.sin,
            "_np_copyto_row": _copyto_row, "cos": np.cos, "sin": np.sin}


def compile_function(source: str, name: str, namespace: dict) -> object:
    """``exec`` generated ``source`` in a fresh copy of ``namespace``; return ``name``.

    ``inf`` and ``nan`` are bound: a constant that overflowed while the kernel was built
    is written as ``repr(float)``, i.e. ``inf``."""
    ns = {"inf": float("inf"), "nan": float("nan"), **namespace}
    exec(compile(source, f"<cgavs.robot generated {name}>", "exec"), ns)  # noqa: S102
    return ns[name]
