"""A serial chain with its limits, for the control loop: a thin adapter over :mod:`cgavs.robot`.

The forward and differential kinematics exist once, in :mod:`cgavs.robot` (generated
straight-line code of the motor chain, eqs. 15-20; see :mod:`cgavs.robot.kernel` for the
maths and the signs). This module only keeps the control layer's names:

* :class:`Chain` — joint lines at q = 0, end effector and limits as arrays, built from
  array-likes (:meth:`Chain.create`) or a :class:`cgavs.robot.RobotModel`
  (:meth:`Chain.from_model`); :attr:`Chain.model` is the robot model that computes;
* :class:`ChainEvaluator` — :class:`cgavs.robot.evaluator.PoseEvaluator` of that model;
* :func:`fk_jacobian` — :func:`cgavs.robot.pose_jacobian` returning ``p, d, J``.

Conventions (those of the robot package): joint ``j`` is a line through ``a_j`` with unit
direction ``w_j`` at q = 0 in the base frame; revolute: a right-handed turn by ``q_j`` about
``+w_j`` (the motor ``exp(-q_j/2 L_j)``), prismatic: a slide by ``q_j w_j``; the chain is the
product of exponentials about the q = 0 lines. ``J`` (..., 6, n): rows ``dp/dq`` then
``dd/dq``, revolute column ``[w'_j x (p - a'_j), w'_j x d]``, prismatic ``[w'_j, 0]``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from cgavs.robot.evaluator import PoseEvaluator
from cgavs.robot.kinematics import pose_jacobian
from cgavs.robot.model import Joint, RobotModel


@dataclass(frozen=True)
class Chain:
    """A serial chain in the paper's form, with its limits (SI units, base frame).

    ``revolute[j]`` is True for a revolute joint; ``points``/``axes`` (n, 3) are a point and
    the unit direction of each joint line at q = 0; ``ee_point``/``ee_direction`` (3,) the
    end effector's point and line at q = 0; ``q_lower``/``q_upper``/``qd_max`` (n,) the
    position and speed limits (``inf`` when absent). ``model`` is the
    :class:`cgavs.robot.RobotModel` that computes its kinematics (built from the arrays,
    joints ``joint1..n``, unless given).
    """

    revolute: np.ndarray
    points: np.ndarray
    axes: np.ndarray
    ee_point: np.ndarray
    ee_direction: np.ndarray
    q_lower: np.ndarray
    q_upper: np.ndarray
    qd_max: np.ndarray
    name: str = "chain"
    model: RobotModel | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.model is None:
            joints = tuple(Joint(f"joint{j + 1}", "revolute" if self.revolute[j] else "prismatic",
                                 self.points[j], self.axes[j], float(self.q_lower[j]),
                                 float(self.q_upper[j]), float(self.qd_max[j]))
                           for j in range(self.n))
            object.__setattr__(self, "model", RobotModel(self.name, joints, self.ee_point,
                                                         self.ee_direction))

    @property
    def n(self) -> int:
        """Number of joints."""
        return int(self.revolute.shape[0])

    @classmethod
    def create(cls, revolute: ArrayLike, points: ArrayLike, axes: ArrayLike,
               ee_point: ArrayLike, ee_direction: ArrayLike, q_lower: ArrayLike | None = None,
               q_upper: ArrayLike | None = None, qd_max: ArrayLike | None = None,
               name: str = "chain") -> Chain:
        """Build a chain from array-likes, normalising directions and filling limits."""
        rev = np.asarray(revolute, dtype=bool).reshape(-1)
        n = rev.shape[0]
        pts = np.asarray(points, dtype=float).reshape(n, 3)
        ax = np.asarray(axes, dtype=float).reshape(n, 3)
        norms = np.linalg.norm(ax, axis=1)
        if np.any(norms < 1e-12):
            raise ValueError(f"joint {int(np.argmin(norms)) + 1} has a zero-length axis")
        d0 = np.asarray(ee_direction, dtype=float).reshape(3)
        if np.linalg.norm(d0) < 1e-12:
            raise ValueError("end-effector line has a zero-length direction")

        def lim(v, fill):
            return np.full(n, fill) if v is None else np.asarray(v, dtype=float).reshape(n)

        return cls(rev, pts, ax / norms[:, None], np.asarray(ee_point, float).reshape(3),
                   d0 / np.linalg.norm(d0), lim(q_lower, -np.inf), lim(q_upper, np.inf),
                   lim(qd_max, np.inf), name)

    @classmethod
    def from_model(cls, model: RobotModel) -> Chain:
        """The chain of a :class:`cgavs.robot.RobotModel` (which then computes it)."""
        joints = model.joints
        return cls(np.array([j.type == "revolute" for j in joints]),
                   np.array([j.point for j in joints], dtype=float),
                   np.array([j.direction for j in joints], dtype=float),
                   np.array(model.ee_point, dtype=float), np.array(model.ee_direction, dtype=float),
                   np.array(model.q_lower, dtype=float), np.array(model.q_upper, dtype=float),
                   np.array(model.qd_max, dtype=float), str(model.name), model)


class ChainEvaluator(PoseEvaluator):
    """``p (B, 3), d (B, 3), J (B, 6, n) = ev(q (B, n))``: the robot package's
    :class:`~cgavs.robot.evaluator.PoseEvaluator` of ``chain.model`` (the outputs may share
    memory with internal buffers: copy them before the next call if they must be kept)."""

    def __init__(self, chain: Chain, batch: int = 1) -> None:
        super().__init__(chain.model, batch)
        self.chain = chain


def fk_jacobian(chain: Chain, q: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``p (..., 3), d (..., 3), J (..., 6, n)`` for ``q`` of shape (..., n) (fresh arrays;
    :func:`cgavs.robot.pose_jacobian` of ``chain.model``)."""
    pj = pose_jacobian(chain.model, np.asarray(q, dtype=float))
    return pj.p.copy(), pj.d.copy(), pj.J.copy()
