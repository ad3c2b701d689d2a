"""Generated straight-line kernels for the motor chain of a model (eqs. 15, 16, 18-20).

Motor representation (component-major, 8 coefficients). A CGA motor is an even multivector
with the blades ``1, e12, e13, e23, e1inf, e2inf, e3inf, e123inf`` (basis and metric of
ARCHITECTURE.md). The even subalgebra spanned by them is isomorphic to the dual quaternions,
and the kernels compute with that isomorphism, ``M = r + eps p`` with quaternions
``r = (w, x, y, z)``, ``p = (pw, px, py, pz)``:

    1 <-> 1,   e23 <-> -i,   e13 <-> j,   e12 <-> -k,
    e1inf <-> -eps i,  e2inf <-> -eps j,  e3inf <-> -eps k,  e123inf <-> -eps.

Under it the reverse ``~M`` is the quaternion conjugate of both parts, the geometric product
is the dual-quaternion product ``(r1 + eps p1)(r2 + eps p2) = r1 r2 + eps (r1 p2 + p1 r2)``,
the translator ``T = 1 - t einf / 2`` (moves points by ``+t``) is ``1 + eps t / 2`` and the
rotor ``R = exp(-theta/2 n I3)`` (right-handed turn by ``theta`` about the unit ``n``,
``I3 = e123``) is ``cos(theta/2) + sin(theta/2) n``. :func:`motor_blades` converts to
blade coefficients. A unit motor ``M`` acts on points as ``x -> R x + t`` with ``R`` the
rotation of ``r`` and ``t = 2 vec(p r*)``.

Joint motors (eq. 15). The axis line ``L_j = n_j I3 + m_j einf`` (IPNS bivector, unit
direction ``n_j``, moment ``m_j = a_j x n_j``) squares to -1, so
``M_j = exp(-q_j/2 L_j) = cos(q_j/2) - sin(q_j/2) L_j``, which is the dual quaternion
``cos(q_j/2) + sin(q_j/2) (n_j + eps m_j)``: a turn by ``+q_j`` about the line. A prismatic
joint is the translator ``1 + eps (q_j/2) n_j``.

Chain (eq. 16) ``M(q) = M_1 ... M_n``; the current joint lines (eq. 20) are the lines of the
prefix ``P_{j-1} = M_1...M_{j-1}`` applied to ``L_j``: direction ``n'_j = R_{j-1} n_j``, point
``a'_j = R_{j-1} a_j + t_{j-1}``. The end-effector point is ``p = R p_0 + t``, its line's
direction ``d = R d_0``.

Differential kinematics (eqs. 17-19). For a conformal point ``X`` and a joint line,
``d/dq (M X ~M) = X' . L'_j`` (eq. 18, the commutator of a vector with a bivector), whose
Euclidean part is ``n'_j x (p - a'_j)`` for a revolute joint (``n'_j`` for a prismatic one);
the line derivative ``alpha_j = (L'_p L'_j - L'_j L'_p)/2`` (eq. 19) has the direction part
``n'_j x d`` (0 for a prismatic joint). The 6 x n pose Jacobian of ``[p, d]`` stacks them.

The kernels are generated per model by :mod:`cgavs.robot._codegen` (zeros folded away) and run
on floats (one configuration) or numpy rows (a batch). Two forms of the same chain:
``form="motor"`` multiplies the 8-coefficient motors and reads ``R``, ``t`` off every prefix
(needed for eq. 20's lines); ``form="rt"`` (the default) holds each prefix motor as its action
``(R, t)`` from the start, which needs about 40 % fewer operations for the Panda (115 against
192 statements on the float path, 234 against 384 batched); the tests hold the two (and
:mod:`cgavs.cga`'s motor products) equal to 1e-12.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cgavs.robot._codegen import Emitter, Mono, compile_function, ufunc_namespace
from cgavs.robot.model import RobotModel

Quat = tuple  # (w, x, y, z) of code values (float | Mono)


def _qmul(e: Emitter, a: Quat, b: Quat) -> Quat:
    """Hamilton product, one linear combination per component."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    m = e.mul
    return (
        e.lin(m(aw, bw), e.neg(m(ax, bx)), e.neg(m(ay, by)), e.neg(m(az, bz))),
        e.lin(m(aw, bx), m(ax, bw), m(ay, bz), e.neg(m(az, by))),
        e.lin(m(aw, by), e.neg(m(ax, bz)), m(ay, bw), m(az, bx)),
        e.lin(m(aw, bz), m(ax, by), e.neg(m(ay, bx)), m(az, bw)),
    )


def _qmul_terms(e: Emitter, a: Quat, b: Quat) -> list[list]:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    m = e.mul
    return [
        [m(aw, bw), e.neg(m(ax, bx)), e.neg(m(ay, by)), e.neg(m(az, bz))],
        [m(aw, bx), m(ax, bw), m(ay, bz), e.neg(m(az, by))],
        [m(aw, by), e.neg(m(ax, bz)), m(ay, bw), m(az, bx)],
        [m(aw, bz), m(ax, by), e.neg(m(ay, bx)), m(az, bw)],
    ]


def _dqmul(e: Emitter, a: tuple[Quat, Quat], b: tuple[Quat, Quat]) -> tuple[Quat, Quat]:
    """Motor (dual-quaternion) product ``(r1 + eps p1)(r2 + eps p2)``."""
    (ra, pa), (rb, pb) = a, b
    r = _qmul(e, ra, rb)
    t1 = _qmul_terms(e, ra, pb)
    t2 = _qmul_terms(e, pa, rb)
    p = tuple(e.lin(*t1[k], *t2[k]) for k in range(4))
    return r, p


def _rotation(e: Emitter, r: Quat) -> list[list]:
    """Rotation matrix of the unit quaternion ``r`` (entries emitted lazily: unused ones are
    removed by dead-code elimination)."""
    w, x, y, z = r
    m = e.mul
    xx, yy, zz = m(x, x), m(y, y), m(z, z)
    xy, xz, yz = m(x, y), m(x, z), m(y, z)
    wx, wy, wz = m(w, x), m(w, y), m(w, z)

    def s2(*t: float | Mono) -> float | Mono:
        return e.lin(*(e.mul(2.0, v) for v in t))

    return [
        [e.lin(1.0, e.mul(-2.0, yy), e.mul(-2.0, zz)), s2(xy, e.neg(wz)), s2(xz, wy)],
        [s2(xy, wz), e.lin(1.0, e.mul(-2.0, xx), e.mul(-2.0, zz)), s2(yz, e.neg(wx))],
        [s2(xz, e.neg(wy)), s2(yz, wx), e.lin(1.0, e.mul(-2.0, xx), e.mul(-2.0, yy))],
    ]


def _translation(e: Emitter, r: Quat, p: Quat) -> list:
    """``t = 2 vec(p r*) = 2 (w pv - pw v + v x pv)`` of a unit motor."""
    w, x, y, z = r
    pw, px, py, pz = p
    m = e.mul
    return [
        e.lin(m(2.0, m(w, px)), m(-2.0, m(pw, x)), m(2.0, m(y, pz)), m(-2.0, m(z, py))),
        e.lin(m(2.0, m(w, py)), m(-2.0, m(pw, y)), m(2.0, m(z, px)), m(-2.0, m(x, pz))),
        e.lin(m(2.0, m(w, pz)), m(-2.0, m(pw, z)), m(2.0, m(x, py)), m(-2.0, m(y, px))),
    ]


def _matvec(e: Emitter, R: list[list], v: np.ndarray) -> list:
    return [e.lin(*(e.mul(R[i][k], float(v[k])) for k in range(3))) for i in range(3)]


def _matvec_values(e: Emitter, R: list[list], v: list) -> list:
    return [e.lin(*(e.mul(R[i][k], v[k]) for k in range(3))) for i in range(3)]


def _cross(e: Emitter, a: list, b: list) -> list:
    m = e.mul
    return [
        e.lin(m(a[1], b[2]), e.neg(m(a[2], b[1]))),
        e.lin(m(a[2], b[0]), e.neg(m(a[0], b[2]))),
        e.lin(m(a[0], b[1]), e.neg(m(a[1], b[0]))),
    ]


def kernel_args(model: RobotModel) -> list[str]:
    """Arguments of the generated batch kernels: ``c{j}, s{j}`` = cos, sin of ``f q_j`` for a
    revolute joint, ``h{j}`` = ``f q_j`` for a prismatic one, with ``f = 1/2`` for the motor
    form (half angles) and ``f = 1`` for the rt form (:attr:`Kernel.angle_factor`)."""
    args: list[str] = []
    for j, joint in enumerate(model.joints):
        args += [f"c{j}", f"s{j}"] if joint.type == "revolute" else [f"h{j}"]
    return args


@dataclass(frozen=True)
class KernelSource:
    """Generated source of one kernel, its arguments and its output layout."""

    source: str
    args: list[str]
    n_out: int
    lines: int


def _chain_motor(e: Emitter, model: RobotModel, trig: bool) -> tuple:
    """The motor chain ``P_j = P_{j-1} M_j`` in 8 coefficients (dual quaternions); returns the
    joint lines (n'_j, a'_j), the final ``R``, ``t`` and the chain motor ``(r, p)``."""
    P: tuple = ((1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0))
    axes: list[tuple[list, list]] = []
    for j, joint in enumerate(model.joints):
        n = joint.direction
        m = np.cross(joint.point, n)
        a = np.cross(n, m)  # the point of the axis nearest the origin: sparse for aligned axes
        R = _rotation(e, P[0])
        t = _translation(e, P[0], P[1])
        n_cur = _matvec(e, R, n)
        ra = _matvec(e, R, a)
        axes.append((n_cur, [e.lin(ra[i], t[i]) for i in range(3)]))
        if joint.type == "revolute":
            if trig:
                h = e.mul(e.input(f"q{j}"), 0.5)
                c, s = e.call("cos", h), e.call("sin", h)
            else:
                c, s = e.input(f"c{j}"), e.input(f"s{j}")
            M = ((c, e.mul(s, float(n[0])), e.mul(s, float(n[1])), e.mul(s, float(n[2]))),
                 (0.0, e.mul(s, float(m[0])), e.mul(s, float(m[1])), e.mul(s, float(m[2]))))
        else:
            h = e.mul(e.input(f"q{j}"), 0.5) if trig else e.input(f"h{j}")
            M = ((1.0, 0.0, 0.0, 0.0),
                 (0.0, e.mul(h, float(n[0])), e.mul(h, float(n[1])), e.mul(h, float(n[2]))))
        P = _dqmul(e, P, M)
    return axes, _rotation(e, P[0]), _translation(e, P[0], P[1]), P


def _chain_rt(e: Emitter, model: RobotModel, trig: bool) -> tuple:
    """The same chain with each prefix motor held as its action ``x -> R x + t``.

    ``M_j`` turns about the q = 0 line (n_j, a_j): ``x -> Rot_j x + (a_j - Rot_j a_j)`` with
    Rodrigues' ``Rot_j = I + sin(q) K + (1 - cos(q)) K^2`` (``K`` = cross-product matrix of
    n_j); a prismatic one translates by ``q n_j``. Composing ``P_j = P_{j-1} M_j`` is then
    ``R_j = R_{j-1} Rot_j``, ``t_j = R_{j-1} (a_j - Rot_j a_j) + t_{j-1} = a'_j - R_j a_j``;
    the line sandwich of eq. (20) needs exactly these: ``n'_j = R_{j-1} n_j``,
    ``a'_j = R_{j-1} a_j + t_{j-1}``. Fewer
    operations than the 8-coefficient product plus the extraction of R and t at every joint
    (measured in bench/kinematics.py), the same numbers (tests)."""
    R: list = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    t: list = [0.0, 0.0, 0.0]
    axes: list[tuple[list, list]] = []
    for j, joint in enumerate(model.joints):
        n = joint.direction
        a = np.cross(n, np.cross(joint.point, n))
        n_cur = _matvec(e, R, n)
        ra = _matvec(e, R, a)
        axes.append((n_cur, [e.lin(ra[i], t[i]) for i in range(3)]))
        if joint.type == "revolute":
            if trig:
                qj = e.input(f"q{j}")
                c, s = e.call("cos", qj), e.call("sin", qj)
            else:
                c, s = e.input(f"c{j}"), e.input(f"s{j}")
            K = np.array([[0.0, -n[2], n[1]], [n[2], 0.0, -n[0]], [-n[1], n[0], 0.0]])
            K2 = K @ K
            omc = e.lin(1.0, e.neg(c))  # 1 - cos q
            Rot = [[e.lin(float(i == k), e.mul(s, float(K[i, k])), e.mul(omc, float(K2[i, k])))
                    for k in range(3)] for i in range(3)]
            R = [[e.lin(*(e.mul(R[i][k], Rot[k][l]) for k in range(3))) for l in range(3)]
                 for i in range(3)]
            # t_j = R_{j-1} (a - Rot a) + t_{j-1} = a'_j - R_j a: reuses the joint line's point
            Ra = _matvec(e, R, a)
            t = [e.sub(axes[-1][1][i], Ra[i]) for i in range(3)]
        else:
            qj = e.input(f"q{j}") if trig else e.input(f"h{j}")  # h = q in this form
            Rt = _matvec_values(e, R, [e.mul(qj, float(n[i])) for i in range(3)])
            t = [e.lin(Rt[i], t[i]) for i in range(3)]
    return axes, R, t, None


def build_kernel(model: RobotModel, jacobian: bool, lines: bool = False,
                 trig: bool = False, motor: bool = False, form: str = "rt",
                 transform: bool = True) -> KernelSource:
    """Straight-line source computing, for one or a batch of configurations,

    outputs ``T`` (16, row-major 4x4 base -> end effector; left out without ``transform``,
    which moves every later output 16 places up), ``p`` (3), ``d`` (3), then with
    ``jacobian`` the 6 x n pose Jacobian row-major (rows dp, dd), then with ``lines`` the
    current joint lines (eq. 20) as ``n'_j`` (3) and ``a'_j`` (3) per joint, then with
    ``motor`` the chain motor ``M(q)`` as its dual-quaternion parts ``r`` (4), ``p`` (4)
    (``form="motor"`` only).

    ``form`` chooses how the prefix motors are held: ``"motor"`` (8 coefficients, the
    dual-quaternion product) or ``"rt"`` (their action R, t; see :func:`_chain_rt`).
    With ``trig`` the arguments are the joint values ``q{j}`` and the kernel takes the cosines
    and sines itself (the single-configuration path); otherwise see :func:`kernel_args`.
    """
    e = Emitter()
    args = [f"q{j}" for j in range(model.n)] if trig else kernel_args(model)
    if motor and form != "motor":
        raise ValueError("the chain motor output needs form='motor'")
    if form == "motor":
        axes, R, t, P = _chain_motor(e, model, trig)
    elif form == "rt":
        axes, R, t, P = _chain_rt(e, model, trig)
    else:
        raise ValueError(f"unknown kernel form {form!r}")
    rp = _matvec(e, R, model.ee_point)
    p = [e.lin(rp[i], t[i]) for i in range(3)]
    d = _matvec(e, R, model.ee_direction)
    outputs: list = []
    if transform:
        R0 = model.ee_rotation
        Rot = [[e.lin(*(e.mul(R[i][k], float(R0[k, c])) for k in range(3))) for c in range(3)]
               for i in range(3)]
        for i in range(3):
            outputs += [Rot[i][0], Rot[i][1], Rot[i][2], p[i]]
        outputs += [0.0, 0.0, 0.0, 1.0]
    outputs += p + d
    if jacobian:
        cols_p, cols_d = [], []
        for joint, (n_cur, a_cur) in zip(model.joints, axes, strict=True):
            if joint.type == "revolute":
                cols_p.append(_cross(e, n_cur, [e.sub(p[i], a_cur[i]) for i in range(3)]))
                cols_d.append(_cross(e, n_cur, d))
            else:
                cols_p.append(n_cur)
                cols_d.append([0.0, 0.0, 0.0])
        for i in range(3):
            outputs += [col[i] for col in cols_p]
        for i in range(3):
            outputs += [col[i] for col in cols_d]
    if lines:
        for n_cur, a_cur in axes:
            outputs += list(n_cur) + list(a_cur)
    if motor:
        outputs += list(P[0]) + list(P[1])
    src = e.source("kernel", args, outputs, inline=trig, into=not trig)
    return KernelSource(src, args, len(outputs), src.count("\n") - 2)


@dataclass(frozen=True)
class Kernel:
    """A compiled kernel: ``scalar(q0, ..., q_{n-1})`` on floats (takes the trigonometry
    itself) returns a tuple; ``batch(OUT, *rows)`` on numpy rows of :func:`kernel_args`
    writes the outputs into the rows of ``OUT`` (k, N)."""

    scalar: object
    batch: object
    src: KernelSource
    revolute: tuple[bool, ...]
    angle_factor: float = 1.0


def get_kernel(model: RobotModel, jacobian: bool, lines: bool = False,
               motor: bool = False, form: str | None = None, transform: bool = True) -> Kernel:
    """The compiled kernel of ``model`` (generated once per model and kind, then cached).

    ``form`` defaults to ``"rt"`` (fewest operations), ``"motor"`` when the chain motor is
    wanted; ``transform=False`` leaves ``T`` out (outputs start at ``p``)."""
    form = form or ("motor" if motor else "rt")
    key = ("kernel", jacobian, lines, motor, form) + (() if transform else ("no-T",))
    k = model.cache.get(key)
    if k is None:
        src = build_kernel(model, jacobian, lines, motor=motor, form=form, transform=transform)
        src_q = build_kernel(model, jacobian, lines, trig=True, motor=motor, form=form,
                             transform=transform)
        scalar = compile_function(src_q.source, "kernel", {"cos": math.cos, "sin": math.sin})
        batch = compile_function(src.source, "kernel", ufunc_namespace())
        k = Kernel(scalar, batch, src, tuple(j.type == "revolute" for j in model.joints),
                   0.5 if form == "motor" else 1.0)
        model.cache[key] = k
    return k


def motor_blades(r: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Blade coefficients ``[1, e12, e13, e23, e1inf, e2inf, e3inf, e123inf]`` (..., 8) of the
    motor whose dual-quaternion parts are ``r`` and ``p`` (..., 4 each, ``(w, x, y, z)``)."""
    r = np.asarray(r, dtype=float)
    p = np.asarray(p, dtype=float)
    return np.stack([r[..., 0], -r[..., 3], r[..., 2], -r[..., 1],
                     -p[..., 1], -p[..., 2], -p[..., 3], -p[..., 0]], axis=-1)


