"""Batched numerical inverse kinematics of the pose ``[p, d]`` (reachability checks).

Damped least squares on the 6 x n pose Jacobian of :func:`cgavs.robot.pose_jacobian`:
``dq = J^T (J J^T + lambda^2 I)^-1 e`` with ``e = [p_ref - p, d_ref - d]``, the step clipped
to ``max_step`` rad (or m) and ``q`` clamped into the joint limits after every step, so a
solution is always inside the limits. Several seeds per target (random in the limits, plus
any given ``q0``) run together as one batch; the best per target is kept. With
``oriented=False`` a target direction and its opposite are both accepted (a symmetry axis
has no sign), whichever the solver reaches with the smaller error.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from cgavs.robot.kinematics import pose_jacobian
from cgavs.robot.model import RobotModel


@dataclass(frozen=True)
class IKResult:
    """Per target (...): joint values ``q`` (..., n) inside the limits, ``position_error`` (m),
    ``direction_error`` (rad, angle between d and the reference), ``converged``."""

    q: np.ndarray
    position_error: np.ndarray
    direction_error: np.ndarray
    converged: np.ndarray


def _limits(model: RobotModel) -> tuple[np.ndarray, np.ndarray]:
    lo = np.where(np.isfinite(model.q_lower), model.q_lower, -np.pi)
    hi = np.where(np.isfinite(model.q_upper), model.q_upper, np.pi)
    return lo, hi


Residual = Callable[[np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


def descend(model: RobotModel, q: np.ndarray, residual: Residual, lo: np.ndarray,
            hi: np.ndarray, iterations: int, damping: float, max_step: float) -> np.ndarray:
    """Damped least-squares (Levenberg) iterations on a batch ``q`` (..., n), within limits.

    ``residual(p, d, J) -> (e (..., m), Je (..., m, n))``: the task error still to correct
    (``target - f(q)``) and the Jacobian of ``f`` (e.g. the full pose: ``e = x_ref - [p, d]``,
    ``Je = J``; any subset of rows; or a task whose target moves with ``q``). Each step is
    ``dq = Je^+ e`` with ``Je^+ = Je^T (Je Je^T + lambda^2 I)^-1`` (``m <= n``) or
    ``(Je^T Je + lambda^2 I)^-1 Je^T`` (the same matrix, smaller system), scaled down so that
    ``max_j |dq_j| <= max_step``, then ``q`` is clamped into ``[lo, hi]``. Returns ``q``.
    The one IK iteration of the package: :func:`solve_pose` and the control layer's
    reachability check both use it.
    """
    lam2 = damping**2
    for _ in range(iterations):
        pj = pose_jacobian(model, q)
        e, Je = residual(pj.p, pj.d, pj.J)
        m, n = Je.shape[-2:]
        JeT = np.swapaxes(Je, -1, -2)
        if m <= n:
            dq = (JeT @ np.linalg.solve(Je @ JeT + lam2 * np.eye(m), e[..., None]))[..., 0]
        else:
            dq = np.linalg.solve(JeT @ Je + lam2 * np.eye(n), (JeT @ e[..., None]))[..., 0]
        step = np.max(np.abs(dq), axis=-1, keepdims=True)
        dq = dq * np.minimum(1.0, max_step / np.maximum(step, 1e-300))
        q = np.clip(q + dq, lo, hi)
    return q


def _descend(model: RobotModel, q: np.ndarray, target: np.ndarray, lo: np.ndarray,
             hi: np.ndarray, iterations: int, damping: float, max_step: float
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Full-pose DLS on a batch (..., n); returns q, position and direction errors."""
    def pose_residual(p, d, J):
        return target - np.concatenate([p, d], axis=-1), J

    q = descend(model, q, pose_residual, lo, hi, iterations, damping, max_step)
    pose = pose_jacobian(model, q)
    perr = np.linalg.norm(pose.p - target[..., :3], axis=-1)
    derr = np.arctan2(np.linalg.norm(np.cross(pose.d, target[..., 3:]), axis=-1),
                      np.sum(pose.d * target[..., 3:], axis=-1))
    return q, perr, derr


def solve_pose(model: RobotModel, p_ref: object, d_ref: object, q0: object | None = None, *,
               seeds: int = 8, iterations: int = 200, restarts: int = 3,
               damping: float = 1e-2, max_step: float = 0.2, tol_position: float = 1e-6,
               tol_direction: float = 1e-6, oriented: bool = True, margin: float = 0.0,
               rng: np.random.Generator | int | None = 0) -> IKResult:
    """Solve ``forward(model, q) == (p_ref, d_ref)`` for targets (..., 3) within the limits
    (shrunk by ``margin``): ``seeds`` random starts per target (plus ``q0``), and up to
    ``restarts`` further rounds of fresh seeds for the targets not yet solved (clamping at
    the limits can trap a start in a local minimum)."""
    p_ref = np.asarray(p_ref, dtype=float)
    d_ref = np.asarray(d_ref, dtype=float)
    d_ref = d_ref / np.linalg.norm(d_ref, axis=-1, keepdims=True)
    batch = np.broadcast_shapes(p_ref.shape[:-1], d_ref.shape[:-1])
    p2 = np.broadcast_to(p_ref, batch + (3,)).reshape(-1, 3)
    d2 = np.broadcast_to(d_ref, batch + (3,)).reshape(-1, 3)
    n_t = p2.shape[0]
    lo, hi = _limits(model)
    lo, hi = lo + margin, hi - margin
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    signs = np.array([1.0] if oriented else [1.0, -1.0])
    best_q = np.zeros((n_t, model.n))
    best_p = np.full(n_t, np.inf)
    best_d = np.full(n_t, np.inf)
    todo = np.arange(n_t)
    for round_ in range(restarts + 1):
        k = todo.size
        starts = gen.uniform(lo, hi, size=(seeds, k, model.n))
        if round_ == 0 and q0 is not None:
            q_given = np.broadcast_to(np.clip(np.asarray(q0, float), lo, hi),
                                      batch + (model.n,)).reshape(n_t, model.n)
            starts = np.concatenate([q_given[None], starts], axis=0)
        s = starts.shape[0]
        q = np.concatenate([starts] * signs.size, axis=0)  # (S * signs, k, n)
        sign = np.repeat(signs, s)[:, None, None]
        target = np.concatenate([np.broadcast_to(p2[todo], q.shape[:2] + (3,)),
                                 sign * d2[todo]], axis=-1)
        q, perr, derr = _descend(model, q, target, lo, hi, iterations, damping, max_step)
        pick = np.argmin(perr + derr, axis=0)
        idx = np.arange(k)
        qb, pb, db = q[pick, idx], perr[pick, idx], derr[pick, idx]
        better = pb + db < best_p[todo] + best_d[todo]
        best_q[todo[better]] = qb[better]
        best_p[todo[better]] = pb[better]
        best_d[todo[better]] = db[better]
        todo = todo[~((best_p[todo] < tol_position) & (best_d[todo] < tol_direction))]
        if todo.size == 0:
            break
    ok = (best_p < tol_position) & (best_d < tol_direction)
    return IKResult(q=best_q.reshape(batch + (model.n,)), position_error=best_p.reshape(batch),
                    direction_error=best_d.reshape(batch), converged=ok.reshape(batch))
