"""The paper's kinematics written literally with the CGA package (eqs. 15-20).

This is the readable, general path: any entity (points, lines, planes, point pairs, circles,
spheres) moved by the chain motor (eq. 16), the current joint lines as multivectors (eq. 20),
and the Jacobians as the CGA products of eqs. (18) and (19). The fast ``[p, d]`` path of
:mod:`cgavs.robot.kinematics` computes the same numbers with generated code; the tests hold the
two against each other.

Generators. A revolute joint's generator is its unit IPNS axis line ``G_j = L_j = n_j Ie +
m_j einf`` (``cga.line(n, m)``), a prismatic joint's is ``G_j = n_j einf`` (a line at
infinity), and in both cases ``M_j = exp(-q_j/2 G_j)`` (eq. 15; the prismatic one is the
translator ``1 - q_j n_j einf / 2``). Then ``M = M_1 ... M_n`` (eq. 16),
``G'_j = P_{j-1} G_j ~P_{j-1}`` with ``P_{j-1} = M_1...M_{j-1}`` (eq. 20, ``L'_j``), and since
``dM/dq_j = -G'_j M / 2``:

- eq. (18): ``dX'/dq_j = X' . G'_j = (X' G'_j - G'_j X')/2`` for a conformal point ``X'``
  (a vector; its e1..e3 part is the Euclidean velocity ``dx/dq_j``);
- eq. (19): ``dL'_p/dq_j = alpha_j = (L'_p G'_j - G'_j L'_p)/2`` (a bivector; its ``Ie`` part
  is ``dd/dq_j``, its ``einf`` part the moment's rate).

Both formulas hold as printed, with the motor exponent and inner product of docs/cga.md.
"""

from __future__ import annotations

import numpy as np

from cgavs import cga
from cgavs.robot.kernel import get_kernel, motor_blades
from cgavs.robot.model import RobotModel


def _q(model: RobotModel, q: object) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if q.ndim == 0 or q.shape[-1] != model.n:
        raise ValueError(f"{model.name}: q must have shape (..., {model.n}), got {q.shape}")
    return q


def joint_plucker(model: RobotModel) -> np.ndarray:
    """Plücker coordinates ``(n_j, m_j)`` (n, 6) of the joint axes at q = 0."""
    return np.array([np.concatenate([j.direction, j.moment]) for j in model.joints])


def generators(model: RobotModel) -> cga.Multivector:
    """The joint generators ``G_j`` (n,) as bivectors: ``L_j`` or ``n_j einf``."""
    vals = []
    for j in model.joints:
        if j.type == "revolute":
            vals.append(cga.line(j.direction, j.moment).values)
        else:
            n = cga.Multivector.from_blades({"e1": j.direction[0], "e2": j.direction[1],
                                             "e3": j.direction[2]})
            vals.append((n * cga.einf).values)
    return cga.Multivector(np.array(vals))


def joint_motors(model: RobotModel, q: object) -> np.ndarray:
    """Compact motors ``M_j`` (..., n, 8) (``cga.MOTOR_BLADES``), eq. (15)."""
    q = _q(model, q)
    lines = joint_plucker(model)
    out = np.empty(q.shape + (8,))
    for j, joint in enumerate(model.joints):
        if joint.type == "revolute":
            out[..., j, :] = cga.line_motor(lines[j], q[..., j])
        else:
            t = q[..., j, None] * joint.direction
            out[..., j, :] = cga.motor_array_from_rt(np.broadcast_to(np.eye(3), t.shape + (3,)), t)
    return out


def prefix_motors(model: RobotModel, q: object) -> np.ndarray:
    """``P_j = M_1 ... M_j`` (..., n, 8) with ``cga.motor_cumprod`` (eq. 16 step by step)."""
    return cga.motor_cumprod(joint_motors(model, q))


def chain_motor(model: RobotModel, q: object) -> np.ndarray:
    """The forward-kinematics motor ``M(q) = M_1 ... M_n`` (..., 8), from the generated kernel
    (fast); equal to ``prefix_motors(model, q)[..., -1, :]``."""
    q = _q(model, q)
    k = get_kernel(model, jacobian=False, lines=False, motor=True)
    if q.ndim == 1:
        dq = np.array(k.scalar(*q.tolist())[-8:])
    else:
        from cgavs.robot.evaluator import run_kernel

        dq = run_kernel(k, q.reshape(-1, model.n))[:, -8:].reshape(q.shape[:-1] + (8,))
    return motor_blades(dq[..., :4], dq[..., 4:])


def _bcast(X: cga.Multivector, batch: tuple[int, ...]) -> cga.Multivector:
    return cga.Multivector(np.broadcast_to(X.values, batch + (32,)))


def forward_entity(model: RobotModel, q: object, X: cga.Multivector) -> cga.Multivector:
    """Eq. (16): ``X' = M X ~M`` for any entity ``X`` given in the base frame at q = 0
    (``cga.up(x)``, ``cga.line(...)``, ``cga.plane(...)``, ``cga.point_pair(...)``,
    ``cga.sphere(...)``, circles; IPNS or OPNS). ``X``'s batch shape broadcasts against
    the batch shape of ``q``."""
    M = cga.motor_multivector(chain_motor(model, q))
    return M * X * ~M


def ee_point(model: RobotModel) -> cga.Multivector:
    """The end-effector point ``X_p = up(x_p)`` at q = 0."""
    return cga.up(model.ee_point)


def ee_line(model: RobotModel) -> cga.Multivector:
    """The end-effector line ``L_p`` (IPNS, unit direction) at q = 0."""
    return cga.line(model.ee_direction, np.cross(model.ee_point, model.ee_direction))


def current_generators(model: RobotModel, q: object) -> cga.Multivector:
    """Eq. (20): ``L'_j = P_{j-1} L_j ~P_{j-1}`` (..., n) (``n'_j einf`` for prismatic)."""
    q = _q(model, q)
    P = prefix_motors(model, q)
    prev = np.concatenate([np.broadcast_to(cga.IDENTITY_MOTOR, q.shape[:-1] + (1, 8)),
                           P[..., :-1, :]], axis=-2)
    Pm = cga.motor_multivector(prev)
    G = _bcast(generators(model), q.shape[:-1] + (model.n,))
    return Pm * G * ~Pm


def jacobian_x(model: RobotModel, q: object) -> cga.Multivector:
    """Eq. (18): the columns ``X'_p . L'_j`` (..., n), conformal vectors."""
    q = _q(model, q)
    G = current_generators(model, q)
    Xp = forward_entity(model, q, ee_point(model))
    Xp = cga.Multivector(Xp.values[..., None, :])
    return (Xp * G - G * Xp) * 0.5


def jacobian_l(model: RobotModel, q: object) -> cga.Multivector:
    """Eq. (19): the columns ``alpha_j = (L'_p L'_j - L'_j L'_p)/2`` (..., n), bivectors."""
    q = _q(model, q)
    G = current_generators(model, q)
    Lp = forward_entity(model, q, ee_line(model))
    Lp = cga.Multivector(Lp.values[..., None, :])
    return (Lp * G - G * Lp) * 0.5


_E123 = [cga.BLADE_INDEX[b] for b in ("e1", "e2", "e3")]
_IE = [cga.BLADE_INDEX[b] for b in ("e23", "e13", "e12")]
_IE_SIGN = np.array([1.0, -1.0, 1.0])


def pose_jacobian_cga(model: RobotModel, q: object) -> np.ndarray:
    """The 6 x n pose Jacobian (..., 6, n) read off eqs. (18) and (19): the e1..e3 part of
    ``X'_p . L'_j`` and the ``Ie`` (direction) part of ``alpha_j``."""
    jx = jacobian_x(model, q).values[..., _E123]  # (..., n, 3)
    jl = jacobian_l(model, q).values[..., _IE] * _IE_SIGN
    return np.swapaxes(np.concatenate([jx, jl], axis=-1), -1, -2)
