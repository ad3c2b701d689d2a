"""Forward and differential kinematics of the end-effector pose ``[p, d]`` (eqs. 16-20).

``forward(model, q)`` and ``pose_jacobian(model, q)`` accept ``q`` of shape ``(n,)`` (one
configuration: the lean path, generated code on Python floats, ~10-20 us here) or
``(..., n)`` (a batch: the same generated code, row by row on floats up to 24
configurations, on component-major numpy rows above). See
:mod:`cgavs.robot.kernel` for the motor algebra, the equations and the sign conventions.

- ``p`` (..., 3): the end-effector point ``x'_p = M x_p ~M`` (eq. 16), base frame.
- ``d`` (..., 3): unit direction of the end-effector line ``L'_p = M L_p ~M``.
- ``T`` (..., 4, 4): base -> end-effector transform ``[[R R_0, p], [0, 1]]``; its third
  column is ``d``.
- ``J`` (..., 6, n): rows ``dp/dq`` (J_x of eq. 18, Euclidean part) then ``dd/dq`` (the
  direction part of J_L, eq. 19); column j is joint j.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cgavs.robot.evaluator import run_kernel
from cgavs.robot.kernel import get_kernel
from cgavs.robot.model import RobotModel


@dataclass(frozen=True)
class Pose:
    """End-effector pose: point ``p`` (..., 3), line direction ``d`` (..., 3), ``T`` (..., 4, 4)."""

    p: np.ndarray
    d: np.ndarray
    T: np.ndarray

    @property
    def x(self) -> np.ndarray:
        """The paper's pose vector ``[p, d]`` (..., 6) (eq. 43)."""
        return np.concatenate([self.p, self.d], axis=-1)


@dataclass(frozen=True)
class PoseJacobian:
    """Pose and its 6 x n Jacobian ``J`` (rows d position, then d direction)."""

    p: np.ndarray
    d: np.ndarray
    J: np.ndarray
    T: np.ndarray

    @property
    def x(self) -> np.ndarray:
        """The pose vector ``[p, d]`` (..., 6)."""
        return np.concatenate([self.p, self.d], axis=-1)


def _check_q(model: RobotModel, q: object) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if q.ndim == 0 or q.shape[-1] != model.n:
        raise ValueError(f"{model.name}: q must have shape (..., {model.n}), got {q.shape}")
    return q


def evaluate(model: RobotModel, q: object, jacobian: bool, lines: bool = False,
             form: str | None = None) -> np.ndarray:
    """Raw kernel outputs (..., k): T (16), p (3), d (3), [J (6n)], [lines (6n)].

    One configuration gives a fresh (k,) array; a batch of ``N <= SMALL_BATCH`` (24) runs the
    float kernel row by row (a fresh C-ordered array: 1.1-3.6x faster than the numpy rows at
    N = 1-8), a larger one is a view of a component-major (k, N) buffer (no transposing
    copy), so the slices taken from it are strided views
    (:func:`cgavs.robot.evaluator.run_kernel`)."""
    q = _check_q(model, q)
    k = get_kernel(model, jacobian, lines, form=form)
    if q.ndim == 1:
        return np.array(k.scalar(*q.tolist()))
    return run_kernel(k, q.reshape(-1, model.n)).reshape(q.shape[:-1] + (k.src.n_out,))


def _single(model: RobotModel, q: object, jacobian: bool) -> np.ndarray | None:
    """The lean one-configuration path: a flat (k,) output array, or ``None`` for a batch.

    Kept minimal on purpose (control loops call it every step): the cached kernel, the joint
    values as Python floats, one array built from the returned tuple."""
    if isinstance(q, np.ndarray):
        if q.ndim != 1:
            return None
        values = q.tolist()
    elif isinstance(q, (list, tuple)) and all(isinstance(v, (int, float)) for v in q):
        values = q
    else:
        return None
    if len(values) != model.n:
        raise ValueError(f"{model.name}: q must have shape (..., {model.n}), got ({len(values)},)")
    k = model.cache.get(("kernel", jacobian, False, False, "rt"))
    if k is None:
        k = get_kernel(model, jacobian)
    return np.array(k.scalar(*values), dtype=float)


def _fast(cls: type, **fields: np.ndarray):  # noqa: ANN202 - returns an instance of cls
    """Instantiate a frozen dataclass without its ``__init__`` (whose ``object.__setattr__``
    per field costs ~2 us, half of the lean path's overhead); same object otherwise."""
    obj = object.__new__(cls)
    obj.__dict__.update(fields)
    return obj


def forward(model: RobotModel, q: object) -> Pose:
    """End-effector pose at ``q`` (n,) or (..., n) (eq. 16 applied to x_p and L_p)."""
    out = _single(model, q, False)
    if out is not None:
        return _fast(Pose, p=out[16:19], d=out[19:22], T=out[:16].reshape(4, 4))
    out = evaluate(model, q, jacobian=False)
    return Pose(p=out[..., 16:19], d=out[..., 19:22],
                T=out[..., :16].reshape(out.shape[:-1] + (4, 4)))


def pose_jacobian(model: RobotModel, q: object) -> PoseJacobian:
    """Pose and 6 x n pose Jacobian at ``q`` (n,) or (..., n) (eqs. 17-19)."""
    n = model.n
    out = _single(model, q, True)
    if out is not None:
        return _fast(PoseJacobian, p=out[16:19], d=out[19:22], J=out[22:].reshape(6, n),
                     T=out[:16].reshape(4, 4))
    out = evaluate(model, q, jacobian=True)
    lead = out.shape[:-1]
    return PoseJacobian(p=out[..., 16:19], d=out[..., 19:22],
                        J=out[..., 22:22 + 6 * n].reshape(lead + (6, n)),
                        T=out[..., :16].reshape(lead + (4, 4)))


@dataclass(frozen=True)
class JointLines:
    """Current joint-axis lines ``L'_j`` (eq. 20): unit ``direction`` and a ``point``
    (..., n, 3) each, and the Plücker ``moment = point x direction``."""

    direction: np.ndarray
    point: np.ndarray

    @property
    def moment(self) -> np.ndarray:
        return np.cross(self.point, self.direction)


def joint_lines(model: RobotModel, q: object) -> JointLines:
    """The joint axes at configuration ``q`` in the base frame (eq. 20)."""
    out = evaluate(model, q, jacobian=False, lines=True)
    lines = out[..., 22:].reshape(out.shape[:-1] + (model.n, 2, 3))
    return JointLines(direction=lines[..., 0, :], point=lines[..., 1, :])
