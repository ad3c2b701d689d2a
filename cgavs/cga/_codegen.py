"""Generator of the straight-line numpy kernels in ``_generated.py``.

Run ``python -m cgavs.cga._codegen > cgavs/cga/_generated.py`` after changing a table or a
compact layout. The kernels are derived symbolically from the sparse Cayley table
(``_tables.PRODUCT_INDEX/PRODUCT_SIGN``): each input is a polynomial vector over named
coefficients, products are expanded monomial by monomial, and the result is emitted as plain
numpy arithmetic on component views. Sandwiches ``M X ~M`` are collected by the entity's
coefficients so the quadratic forms in the motor (a rotation matrix / Plücker matrix in
disguise) are computed once per motor and shared across outputs (common subexpressions).

``tests/test_cga_generated.py`` regenerates the source and checks it equals the committed file.
"""

from __future__ import annotations

from collections import defaultdict
from fractions import Fraction

from . import _tables as t

Poly = dict[tuple[str, ...], Fraction]
SymMV = dict[int, Poly]

# ----------------------------------------------------------------------------- compact layouts
# each layout: list of (name, {blade: coefficient}) giving the 32-vector of each compact basis el.


def _bl(*pairs: tuple[str, float]) -> dict[str, Fraction]:
    return {k: Fraction(v) for k, v in pairs}


#: motor  M = s + b12 e12 + b13 e13 + b23 e23 + t1 e1∞ + t2 e2∞ + t3 e3∞ + p e123∞  (e_i∞ = e_i ∧ einf)
MOTOR_LAYOUT = [
    _bl(("1", 1)),
    _bl(("e12", 1)),
    _bl(("e13", 1)),
    _bl(("e23", 1)),
    _bl(("e14", 1), ("e15", 1)),
    _bl(("e24", 1), ("e25", 1)),
    _bl(("e34", 1), ("e35", 1)),
    _bl(("e1234", 1), ("e1235", 1)),
]
#: line (Plücker d, m)  L = d Ie + m ∧ einf = d1 e23 - d2 e13 + d3 e12 + m_i e_i∞
LINE_LAYOUT = [
    _bl(("e23", 1)),
    _bl(("e13", -1)),
    _bl(("e12", 1)),
    _bl(("e14", 1), ("e15", 1)),
    _bl(("e24", 1), ("e25", 1)),
    _bl(("e34", 1), ("e35", 1)),
]
#: plane (n, delta)  P = n + delta einf
PLANE_LAYOUT = [
    _bl(("e1", 1)),
    _bl(("e2", 1)),
    _bl(("e3", 1)),
    _bl(("e4", 1), ("e5", 1)),
]
#: point  X = x + h einf + w e0, e0 = (e5 - e4)/2 (h = x²/2, w = 1 for up(x))
POINT_LAYOUT = [
    _bl(("e1", 1)),
    _bl(("e2", 1)),
    _bl(("e3", 1)),
    _bl(("e4", 1), ("e5", 1)),
    _bl(("e4", Fraction(-1, 2)), ("e5", Fraction(1, 2))),
]

# extraction functionals: compact coefficient = sum_k c_k * value[blade_k]
MOTOR_EXTRACT = [
    _bl(("1", 1)),
    _bl(("e12", 1)),
    _bl(("e13", 1)),
    _bl(("e23", 1)),
    _bl(("e14", Fraction(1, 2)), ("e15", Fraction(1, 2))),
    _bl(("e24", Fraction(1, 2)), ("e25", Fraction(1, 2))),
    _bl(("e34", Fraction(1, 2)), ("e35", Fraction(1, 2))),
    _bl(("e1234", Fraction(1, 2)), ("e1235", Fraction(1, 2))),
]
LINE_EXTRACT = [
    _bl(("e23", 1)),
    _bl(("e13", -1)),
    _bl(("e12", 1)),
    _bl(("e14", Fraction(1, 2)), ("e15", Fraction(1, 2))),
    _bl(("e24", Fraction(1, 2)), ("e25", Fraction(1, 2))),
    _bl(("e34", Fraction(1, 2)), ("e35", Fraction(1, 2))),
]
PLANE_EXTRACT = [
    _bl(("e1", 1)),
    _bl(("e2", 1)),
    _bl(("e3", 1)),
    _bl(("e4", Fraction(1, 2)), ("e5", Fraction(1, 2))),
]
POINT_EXTRACT = [  # x (3) and the weight w = e0 coefficient = v5 - v4
    _bl(("e1", 1)),
    _bl(("e2", 1)),
    _bl(("e3", 1)),
    _bl(("e4", -1), ("e5", 1)),
]


def symbolic(layout: list[dict[str, Fraction]], names: list[str]) -> SymMV:
    """Symbolic multivector sum_i names[i] * layout[i]."""
    out: SymMV = defaultdict(lambda: defaultdict(Fraction))
    for name, el in zip(names, layout, strict=True):
        for blade, c in el.items():
            out[t.BLADE_INDEX[blade]][(name,)] += c
    return _clean(out)


def _clean(mv: SymMV) -> SymMV:
    res: SymMV = {}
    for k, poly in mv.items():
        p = {m: c for m, c in poly.items() if c != 0}
        if p:
            res[k] = p
    return res


def sym_product(a: SymMV, b: SymMV) -> SymMV:
    out: SymMV = defaultdict(lambda: defaultdict(Fraction))
    for i, pa in a.items():
        for j, pb in b.items():
            k = int(t.PRODUCT_INDEX[i, j])
            s = int(t.PRODUCT_SIGN[i, j])
            for ma, ca in pa.items():
                for mb, cb in pb.items():
                    out[k][tuple(sorted(ma + mb))] += s * ca * cb
    return _clean(out)


def sym_reverse(a: SymMV) -> SymMV:
    return {k: {m: c * int(t.REVERSE_SIGN[k]) for m, c in p.items()} for k, p in a.items()}


def extract(a: SymMV, functionals: list[dict[str, Fraction]]) -> list[Poly]:
    res = []
    for f in functionals:
        acc: Poly = defaultdict(Fraction)
        for blade, c in f.items():
            for m, cm in a.get(t.BLADE_INDEX[blade], {}).items():
                acc[m] += c * cm
        res.append({m: c for m, c in acc.items() if c != 0})
    return res


def check_closed(a: SymMV, layout_extract: list[dict[str, Fraction]],
                 layout: list[dict[str, Fraction]]) -> None:
    """Assert that ``a`` lies in the span of ``layout`` (so extraction loses nothing)."""
    polys = extract(a, layout_extract)
    back: SymMV = defaultdict(lambda: defaultdict(Fraction))
    for p, el in zip(polys, layout, strict=True):
        for blade, c in el.items():
            for m, cm in p.items():
                back[t.BLADE_INDEX[blade]][m] += c * cm
    diff = {k: {m: a.get(k, {}).get(m, 0) - back.get(k, {}).get(m, 0)
                for m in set(a.get(k, {})) | set(back.get(k, {}))} for k in set(a) | set(back)}
    bad = {k: p for k, p in diff.items() if any(c != 0 for c in p.values())}
    assert not bad, f"result leaves the compact layout: {sorted(bad)}"


# ----------------------------------------------------------------------------- emission
def _num(c: Fraction) -> str:
    return repr(float(c))


def _poly_expr(p: Poly) -> str:
    """Sum of terms; a common absolute coefficient is factored out (``2.0 * (a - b)``)."""
    if not p:
        return "0.0"
    mags = {abs(c) for c in p.values()}
    common = mags.pop() if len(mags) == 1 else Fraction(1)
    if any(not m for m in p):  # constant term present: do not factor
        common = Fraction(1)
    if all(c < 0 for c in p.values()):
        common = -common  # -2.0 * (a + b) instead of 2.0 * (-a - b)
    terms = []
    # positive terms first, so no expression starts with a unary minus unless it must
    for m, c in sorted(p.items(), key=lambda mc: (mc[1] / common < 0, mc[0])):
        c = c / common
        prod = " * ".join(m)
        if not m:
            terms.append(_num(c))
        elif c == 1:
            terms.append(prod)
        elif c == -1:
            terms.append(f"-{prod}")
        else:
            terms.append(f"{_num(c)} * {prod}")
    s = " + ".join(terms).replace("+ -", "- ")
    if common == -1:
        s = f"-({s})"
    elif common != 1:
        s = f"{_num(common)} * ({s})"
    return s


def _sig(fname: str, *groups: list[str]) -> str:
    args = ", ".join(v for g in groups for v in g)
    return f"def {fname}({args}):"


def emit_bilinear(fname: str, doc: str, a_names: list[str], b_names: list[str],
                  polys: list[Poly]) -> str:
    lines = [_sig(fname, a_names, b_names), f'    """{doc}"""']
    outs = []
    for i, p in enumerate(polys):
        lines.append(f"    r{i} = {_poly_expr(p)}")
        outs.append(f"r{i}")
    lines.append(f"    return ({', '.join(outs)},)")
    return "\n".join(lines) + "\n"


def emit_sandwich(fname: str, doc: str, m_names: list[str], x_names: list[str],
                  polys: list[Poly], weight: Poly, divide: bool) -> str:
    """Collect each output polynomial by the x-variables: out_k = sum_j x_j Q_kj(m) + Q_k0(m).

    The quadratic forms ``Q`` only depend on the motor, so with one motor and many entities they
    cost nothing per entity; pair products ``m_i m_j`` are computed once and shared, identical
    forms are computed once.
    """
    xs = set(x_names)
    pairs: dict[tuple[str, ...], str] = {}
    forms: dict[str, Poly] = {}
    seen: dict[frozenset, str] = {}
    body: list[str] = []
    out_exprs = []
    for k, p in enumerate(polys):
        by_x: dict[str, Poly] = defaultdict(lambda: defaultdict(Fraction))
        for m, c in p.items():
            xv = [v for v in m if v in xs]
            assert len(xv) <= 1, "sandwich output must be linear in the entity"
            mm = tuple(v for v in m if v not in xs)
            by_x[xv[0] if xv else ""][mm] += c
        terms = []
        for xv in [*x_names, ""]:
            q = {mm: c for mm, c in by_x.get(xv, {}).items() if c != 0}
            if not q:
                continue
            key = frozenset(q.items())
            qname = seen.get(key)
            if qname is None:
                qname = f"q{k}_{xv or 'c'}"
                seen[key] = qname
                forms[qname] = q
            terms.append(f"{qname} * {xv}" if xv else qname)
        out_exprs.append(" + ".join(terms) if terms else "0.0")
    # pair products; an off-diagonal pair whose coefficients are all even is computed as
    # (2 m_i) m_j, so the forms need no "2.0 *" (the doubled factors are computed once)
    used = sorted({mm for q in [*forms.values(), weight] for mm in q})
    even = {mm: all(q[mm].denominator == 1 and q[mm].numerator % 2 == 0
                    for q in [*forms.values(), weight] if mm in q) for mm in used}
    doubled = sorted({mm[0] for mm in used if len(mm) == 2 and even[mm]})
    for v in doubled:
        body.append(f"    {v}x2 = {v} + {v}")
    scale: dict[tuple[str, ...], Fraction] = {}
    for m in used:
        if len(m) == 2:
            pairs[m] = f"{m[0]}{m[1]}"
            if even[m]:
                body.append(f"    {m[0]}{m[1]} = {m[0]}x2 * {m[1]}")
                scale[m] = Fraction(2)
            else:
                body.append(f"    {m[0]}{m[1]} = {m[0]} * {m[1]}")

    def qexpr(q: Poly) -> str:
        return _poly_expr({(pairs[mm],) if mm in pairs else mm: c / scale.get(mm, 1)
                           for mm, c in q.items()})

    for name, q in forms.items():
        body.append(f"    {name} = {qexpr(q)}")
    lines = [_sig(fname, m_names, x_names), f'    """{doc}"""', *body]
    if divide:
        lines.append(f"    iw = 1.0 / ({qexpr(weight)})")
        outs = [f"({e}) * iw" for e in out_exprs]
    else:
        outs = out_exprs
    lines.append(f"    return ({', '.join(outs)},)")
    return "\n".join(lines) + "\n"


def generate() -> str:
    mn = [f"m{i}" for i in range(8)]
    an = [f"a{i}" for i in range(8)]
    bn = [f"b{i}" for i in range(8)]
    A = symbolic(MOTOR_LAYOUT, an)
    B = symbolic(MOTOR_LAYOUT, bn)
    AB = sym_product(A, B)
    check_closed(AB, MOTOR_EXTRACT, MOTOR_LAYOUT)
    doc = "Motor product ``a * b`` of compact motors (components a0..a7, b0..b7)."
    parts = [emit_bilinear("motor_product", doc, an, bn, extract(AB, MOTOR_EXTRACT))]
    M = symbolic(MOTOR_LAYOUT, mn)
    Mr = sym_reverse(M)
    weight = extract(sym_product(M, Mr), [_bl(("1", 1))])[0]

    # points: X = x + h einf + 1*e0, h is a free symbol that must not reach x' or w
    xn = ["x0", "x1", "x2"]
    X = symbolic(POINT_LAYOUT, [*xn, "h", "w"])
    X = {k: {tuple(v for v in m if v != "w"): c for m, c in p.items()} for k, p in X.items()}
    MX = sym_product(sym_product(M, X), Mr)
    px = extract(MX, POINT_EXTRACT)
    assert all("h" not in m for p in px for m in p), "x² term leaked into x'"
    parts.append(emit_sandwich(
        "sandwich_points", "Euclidean points ``down(M up(x) ~M)`` (motor m0..m7, point x0..x2).",
        mn, xn, px[:3], px[3], True))
    ln = [f"l{i}" for i in range(6)]
    L = symbolic(LINE_LAYOUT, ln)
    ML = sym_product(sym_product(M, L), Mr)
    check_closed(ML, LINE_EXTRACT, LINE_LAYOUT)
    parts.append(emit_sandwich(
        "sandwich_lines", "Plücker lines (d, m) of ``M L ~M / (M ~M)`` (motor m0..m7, line l0..l5).",
        mn, ln, extract(ML, LINE_EXTRACT), weight, True))
    pn = [f"p{i}" for i in range(4)]
    P = symbolic(PLANE_LAYOUT, pn)
    MP = sym_product(sym_product(M, P), Mr)
    check_closed(MP, PLANE_EXTRACT, PLANE_LAYOUT)
    parts.append(emit_sandwich(
        "sandwich_planes", "Planes (n, delta) of ``M P ~M / (M ~M)`` (motor m0..m7, plane p0..p3).",
        mn, pn, extract(MP, PLANE_EXTRACT), weight, True))
    header = (
        '"""GENERATED by ``python -m cgavs.cga._codegen`` from the sparse Cayley table. Do not\n'
        "edit by hand. Straight-line kernels over compact coefficients; layouts in ``_codegen.py``\n"
        "and docs/cga.md.\n"
        '"""\n\n'
        "# ruff: noqa: E501\n"
        "# Each kernel takes the components as separate arguments (numpy arrays of any\n"
        "# broadcastable shape, component-major, or plain floats) and returns a tuple.\n\n\n"
    )
    return header + "\n\n".join(parts)


if __name__ == "__main__":
    print(generate(), end="")
