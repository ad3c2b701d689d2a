"""The single-run fast path: the whole control step as generated straight-line Python.

For one simulation (``B = 1``) numpy's per-call overhead (about 1 us per tiny operation)
dominates: the batched evaluator and the law cost some 50 numpy calls per evaluation. Here
the law of :mod:`cgavs.control.laws` and the limits of :mod:`cgavs.control.loop` are
emitted, for one robot and one controller, as straight-line code on Python floats (the
gains, limits and damping are literals), and the kinematics is the robot package's
generated scalar kernel (``cgavs.robot.kernel``). No numpy call happens inside the time
loop. The maths is exactly that of the batched path (tests compare the two to 1e-9):

    s = x - x_ref_eff                          (eq. 33, x_ref_eff: nearer of +-d_ref)
    v = K tanh(eps s) | K sign(s) | K s | k1 sqrt|s| sign(s) + w      (eqs. 35, 39-40)
    v <- v - xdot_ref_eff (feed-forward)   v <- v + J z,  z = k0 (q_posture - q)
    u = z - J^T (J J^T + mu^2 I)^-1 v   (Cholesky, m <= n)   or   z - (J^T J + mu^2 I)^-1 J^T v
    position limits (block outward motion), speed limits (scale or clip)
    qdot = u + J^+ lambda
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from cgavs.control.laws import ControllerParams


def _lit(x: float) -> str:
    return repr(float(x))


def generate_step_source(n: int, ctrl: ControllerParams, q_lower: np.ndarray,
                         q_upper: np.ndarray, qd_max: np.ndarray, position_limits: bool,
                         velocity_mode: str, disturbance: bool, kin_offset: int = 16) -> str:
    """Python source of ``step(o, y, xr, xd, lam) -> (qdot, w_dot, u, x_ref_eff, hv, hp)``.

    ``o`` is the kinematics kernel's output tuple (``p`` at ``kin_offset``, ``d`` after it,
    then ``J`` row-major 6 x n); ``y`` the state list (q, then w for super-twisting);
    ``xr``, ``xd``, ``lam`` 6-lists. ``hv`` is the joint whose speed limit bound (-1: none);
    ``hp`` a tuple of the joints whose position limit bound.
    """
    rows = list(ctrl.rows)
    m = len(rows)
    law = ctrl.law
    L: list[str] = []
    a = L.append
    a("def step(o, y, xr, xd, lam):")
    po, jo = kin_offset, kin_offset + 6
    # unpack once into locals (a tuple subscript per use costs more than the arithmetic)
    a("    " + ", ".join(f"q{j}" for j in range(n)) + (", = " if n == 1 else " = ")
      + f"y[:{n}]")
    a("    " + ", ".join(f"P{i}" for i in range(3)) + ", " + ", ".join(f"D{i}" for i in range(3))
      + f" = o[{po}:{po + 6}]")
    a("    " + ", ".join(f"J{i}_{j}" for i in range(6) for j in range(n))
      + f" = o[{jo}:{jo + 6 * n}]")
    a("    xr0, xr1, xr2, xr3, xr4, xr5 = xr")
    look_at = ctrl.task == "look_at"
    if ctrl.oriented or look_at:
        a("    sg = 1.0")
    else:
        a("    sg = 1.0 if (D0*xr3 + D1*xr4 + D2*xr5) >= 0.0 else -1.0")
    if look_at:  # viewing direction u = (m - p) / r from the end-effector point to m
        for i in range(3):
            a(f"    w{i} = xr{i} - P{i}")
        a("    ir = 1.0/sqrt(w0*w0 + w1*w1 + w2*w2)")
        for i in range(3):
            a(f"    r{i} = xr{i}")
            a(f"    r{i + 3} = w{i}*ir")
    for i in range(6):
        src = f"P{i}" if i < 3 else f"D{i - 3}"
        if not look_at:
            ref = f"xr{i}" if i < 3 else f"sg*xr{i}"
            a(f"    r{i} = {ref}")
        a(f"    s{i} = {src} - r{i}")
    for k, i in enumerate(rows):
        Ki = _lit(ctrl.K[i])
        if law == "tanh":
            a(f"    v{k} = {Ki}*tanh({_lit(ctrl.epsilon)}*s{i})")
        elif law == "sign":
            a(f"    v{k} = {Ki}*(1.0 if s{i} > 0.0 else (-1.0 if s{i} < 0.0 else 0.0))")
        elif law == "proportional":
            a(f"    v{k} = {Ki}*s{i}")
        else:
            a(f"    g{k} = (1.0 if s{i} > 0.0 else (-1.0 if s{i} < 0.0 else 0.0))")
            a(f"    v{k} = {_lit(ctrl.sta_k1)}*sqrt(abs(s{i}))*g{k} + y[{n + k}]")
        if ctrl.feedforward and look_at:   # (I - u u^T) mdot / r
            a(f"    v{k} -= ir*(xd[{i - 3}] - r{i}*(r3*xd[0] + r4*xd[1] + r5*xd[2]))")
        elif ctrl.feedforward:
            a(f"    v{k} -= {'sg*' if i >= 3 else ''}xd[{i}]")
    J = [[f"J{i}_{j}" for j in range(n)] for i in rows]
    if look_at:  # J_d + (I - u u^T) J_p / r
        for j in range(n):
            a(f"    t{j} = r3*J0_{j} + r4*J1_{j} + r5*J2_{j}")
            for i in range(3):
                a(f"    L{i}_{j} = J{3 + i}_{j} + ir*(J{i}_{j} - r{3 + i}*t{j})")
        J = [[f"L{i}_{j}" for j in range(n)] for i in range(3)]
    use_null = ctrl.nullspace_gain != 0
    if use_null:
        bounded = np.isfinite(q_lower) & np.isfinite(q_upper)
        mid = np.zeros(n)
        mid[bounded] = (q_lower[bounded] + q_upper[bounded]) / 2
        post = mid if ctrl.posture is None else np.asarray(ctrl.posture, float)
        for j in range(n):
            a(f"    z{j} = {_lit(ctrl.nullspace_gain)}*({_lit(post[j])} - q{j})")
        for k in range(m):
            a(f"    v{k} += " + " + ".join(f"{J[k][j]}*z{j}" for j in range(n)))
    mu2 = _lit(ctrl.damping ** 2)
    rhs = [[f"v{k}" for k in range(m)]]
    if disturbance:
        rhs.append([f"lam[{i}]" for i in rows])
    small = min(m, n)
    # A = J J^T + mu^2 I (m <= n) or J^T J + mu^2 I; Cholesky A = C C^T.
    for r in range(small):
        for c in range(r + 1):
            if m <= n:
                terms = " + ".join(f"{J[r][j]}*{J[c][j]}" for j in range(n))
            else:
                terms = " + ".join(f"{J[k][r]}*{J[k][c]}" for k in range(m))
            a(f"    A{r}_{c} = {terms}" + (f" + {mu2}" if r == c else ""))
    for c in range(small):
        acc = " - ".join([f"A{c}_{c}"] + [f"C{c}_{k}*C{c}_{k}" for k in range(c)])
        a(f"    C{c}_{c} = sqrt({acc})")
        a(f"    i{c} = 1.0/C{c}_{c}")
        for r in range(c + 1, small):
            acc = " - ".join([f"A{r}_{c}"] + [f"C{r}_{k}*C{c}_{k}" for k in range(c)])
            a(f"    C{r}_{c} = ({acc})*i{c}")
    outs = []
    for h, b in enumerate(rhs):
        if m > n:  # b <- J^T b
            for j in range(n):
                a(f"    b{h}_{j} = " + " + ".join(f"{J[k][j]}*{b[k]}" for k in range(m)))
            b = [f"b{h}_{j}" for j in range(n)]
        for r in range(small):  # forward: C z = b
            acc = " - ".join([b[r]] + [f"C{r}_{k}*f{h}_{k}" for k in range(r)])
            a(f"    f{h}_{r} = ({acc})*i{r}")
        for r in reversed(range(small)):  # backward: C^T x = z
            acc = " - ".join([f"f{h}_{r}"] + [f"C{k}_{r}*x{h}_{k}" for k in range(r + 1, small)])
            a(f"    x{h}_{r} = ({acc})*i{r}")
        if m <= n:  # J^T x
            for j in range(n):
                a(f"    p{h}_{j} = " + " + ".join(f"{J[k][j]}*x{h}_{k}" for k in range(m)))
            outs.append([f"p{h}_{j}" for j in range(n)])
        else:
            outs.append([f"x{h}_{j}" for j in range(n)])
    for j in range(n):
        a(f"    u{j} = " + (f"z{j} - " if use_null else "-") + outs[0][j])
    a("    hp = ()")
    if position_limits:
        blocks = []
        for j in range(n):
            cond = []
            if math.isfinite(q_lower[j]):
                cond.append(f"(q{j} <= {_lit(q_lower[j] + 1e-12)} and u{j} < 0.0)")
            if math.isfinite(q_upper[j]):
                cond.append(f"(q{j} >= {_lit(q_upper[j] - 1e-12)} and u{j} > 0.0)")
            if cond:
                blocks.append((j, " or ".join(cond)))
        for j, cond in blocks:
            a(f"    if {cond}:")
            a(f"        u{j} = 0.0")
            a(f"        hp = hp + ({j},)")
    a("    hv = -1")
    a("    dm = 0.0")
    finite = [j for j in range(n) if math.isfinite(qd_max[j])]
    for j in finite:  # the demand ratio, also with the limits off (nothing then enforces it)
        a(f"    e{j} = abs(u{j})*{_lit(1.0 / qd_max[j])}")
        a(f"    if e{j} > dm:")
        a(f"        dm = e{j}")
        if velocity_mode == "scale":
            a(f"        hv = {j}")
    if velocity_mode != "off" and finite:
        if velocity_mode == "scale":
            a("    if dm > 1.0:")
            a("        sc = 1.0/dm")
            for j in range(n):
                a(f"        u{j} *= sc")
            a("    else:")
            a("        hv = -1")
        else:
            a("    hv = []")
            for j in finite:
                lim = _lit(qd_max[j])
                a(f"    if u{j} > {lim}:")
                a(f"        u{j} = {lim}")
                a(f"        hv.append({j})")
                a(f"    elif u{j} < -{lim}:")
                a(f"        u{j} = -{lim}")
                a(f"        hv.append({j})")
    u_list = "[" + ", ".join(f"u{j}" for j in range(n)) + "]"
    if disturbance:
        qd = "[" + ", ".join(f"u{j} + {outs[1][j]}" for j in range(n)) + "]"
    else:
        qd = u_list
    if law == "super_twisting":
        wd = "[" + ", ".join(f"{_lit(ctrl.sta_k2)}*g{k}" for k in range(m)) + "]"
    else:
        wd = "None"
    a(f"    return {qd}, {wd}, {u_list}, [r0, r1, r2, r3, r4, r5], hv, hp, dm")
    return "\n".join(L) + "\n"


def compile_step(source: str) -> Callable[..., tuple]:
    """Compile generated step source (our own text, never user input) into a function."""
    namespace = {"tanh": math.tanh, "sqrt": math.sqrt, "abs": abs}
    exec(compile(source, "<cgavs.control.scalar step>", "exec"), namespace)  # noqa: S102
    return namespace["step"]
