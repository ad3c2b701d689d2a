"""Lean, batched forward and differential kinematics for the control loop.

The simulator evaluates the pose ``x = [p, d]`` and its 6 x n Jacobian four times per
RK4 step, 40,000 times for the paper's 10 s at 1 kHz, so this module trades generality
for a fixed, short sequence of numpy calls on preallocated buffers. It is the control
layer's private fast path; :mod:`cgavs.robot` stays the reference implementation (the
tests check one against the other and both against finite differences).

Model (the paper's form, eqs. 14-20, product of exponentials). Joint ``j`` is a line
through ``a_j`` with unit direction ``w_j`` *at q = 0*, in the base frame. Its motion is

* revolute:  ``T_j(q) = [R_j, (I - R_j) a_j]`` with ``R_j = I + sin q W_j + (1 - cos q) W_j^2``
  (Rodrigues, ``W_j = [w_j]_x``), a right-handed rotation by ``q`` about ``+w_j``; this is
  the rigid motion of the motor ``M_j = exp(-q L_j / 2)`` of the paper;
* prismatic: ``T_j(q) = [I, q w_j]``.

The end effector's point and line at ``q = 0`` are ``p0`` and ``d0``; at ``q``

    P_j = T_1 ... T_j,      p = P_n p0,      d = R(P_n) d0                      (eq. 16)

The current joint lines are ``L'_j = P_{j-1} L_j`` (eq. 20); because ``T_j`` leaves its own
axis invariant, ``P_j`` maps it the same way, so the inclusive prefix products suffice:
``w'_j = R(P_j) w_j``, ``a'_j = P_j a_j``. The columns of the pose Jacobian (eqs. 18-19) are

    revolute:   dp/dq_j = w'_j x (p - a'_j),   dd/dq_j = w'_j x d
    prismatic:  dp/dq_j = w'_j,                dd/dq_j = 0

The prefix products use a Hillis-Steele scan: ceil(log2 n) batched matmuls instead of n
sequential ones (the O(log n) evaluation the paper cites from [9]). Cross products are a
broadcast outer product contracted with the Levi-Civita tensor in one matmul.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

if TYPE_CHECKING:
    from cgavs.robot.model import RobotModel

# Levi-Civita tensor flattened so that (a outer b).reshape(9) @ _EPS = a x b.
_EPS = np.zeros((9, 3))
for _i, _j, _k, _sgn in ((0, 1, 2, 1), (1, 2, 0, 1), (2, 0, 1, 1),
                         (0, 2, 1, -1), (2, 1, 0, -1), (1, 0, 2, -1)):
    _EPS[3 * _j + _k, _i] = _sgn


def _skew(w: np.ndarray) -> np.ndarray:
    """``[w]_x`` for ``w`` of shape (..., 3), so that ``[w]_x v = w x v``."""
    z = np.zeros(w.shape[:-1])
    return np.stack([np.stack([z, -w[..., 2], w[..., 1]], -1),
                     np.stack([w[..., 2], z, -w[..., 0]], -1),
                     np.stack([-w[..., 1], w[..., 0], z], -1)], -2)


@dataclass(frozen=True)
class Chain:
    """A serial chain in the paper's form, with its limits (SI units, base frame).

    ``revolute[j]`` is True for a revolute joint; ``points``/``axes`` (n, 3) are a point and
    the unit direction of each joint line at q = 0; ``ee_point``/``ee_direction`` (3,) the
    end effector's point and line at q = 0; ``q_lower``/``q_upper``/``qd_max`` (n,) the
    position and speed limits (``inf`` when absent).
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
        """Adapt a :class:`cgavs.robot.RobotModel` (joint lines at q = 0, limits)."""
        from cgavs.control._model_adapter import chain_arrays

        return cls.create(**chain_arrays(model))


class ChainEvaluator:
    """Pose and pose Jacobian of a batch of ``B`` configurations on reused buffers.

    ``p, d, J = ev(q)`` with ``q`` (B, n) returns arrays of shapes (B, 3), (B, 3), (B, 6, n)
    that may share memory with internal buffers: copy them before the next call if they
    must be kept. Rows of ``J``: d p / d q (3), then d d / d q (3). (A mutable workspace by
    design: it is the per-step fast path, not a result.)

    Each call is a fixed sequence of about 16 numpy operations, whatever ``B``:
    ``[sin q, cos q]`` in one call; the 3 x 4 blocks of all ``T_j`` as one small matmul
    ``G_j = C + sin q_j A_j + cos q_j B_j`` (``A = [W, -W a]``, ``B = -[W^2, -W^2 a]``,
    ``C = [I + W^2, -W^2 a]`` plus the prismatic part); the prefix scan; one matmul mapping
    the joint lines and the end effector; the cross products as ``[w']_x`` (a linear map of
    ``w'``) times ``[p - a', d]``.
    """

    def __init__(self, chain: Chain, batch: int = 1) -> None:
        n = chain.n
        self.chain, self.batch, self.n = chain, batch, n
        rev = chain.revolute.astype(float)
        w, a = chain.axes, chain.points
        W = _skew(w) * rev[:, None, None]                   # prismatic joints do not rotate
        W2 = W @ W
        Wa = np.einsum("nij,nj->ni", W, a)
        W2a = np.einsum("nij,nj->ni", W2, a)
        # G34_j = C_j + sin q_j A_j + cos q_j B_j  (+ q_j [0 | w_j] for prismatic joints)
        A = np.concatenate([W, -Wa[..., None]], -1)
        Bm = -np.concatenate([W2, -W2a[..., None]], -1)
        C = np.concatenate([np.eye(3) + W2, -W2a[..., None]], -1)
        self._AB = np.stack([A.reshape(n, 12), Bm.reshape(n, 12)], 1)    # (n, 2, 12)
        self._C = C.reshape(n, 1, 12)
        self._wp = (w * (1.0 - rev)[:, None]).reshape(n, 3)
        self._any_prismatic = bool(np.any(~chain.revolute))
        self._rev = rev
        self._phase = np.array([0.0, np.pi / 2])              # sin(q + [0, pi/2]) = [sin, cos]
        # Columns mapped by every P_j: [w_j, 0], [a_j, 1], [0, 0], [p0, 1], [d0, 0]: (n, 4, 5).
        H = np.zeros((n, 4, 5))
        H[:, :3, 0], H[:, :3, 1], H[:, 3, 1] = w, a, 1.0
        H[:, :3, 3], H[:, 3, 3], H[:, :3, 4] = chain.ee_point, 1.0, chain.ee_direction
        self._H = H
        # [w]_x flattened = w @ S.
        S = np.zeros((3, 9))
        for i in range(3):
            e = np.zeros(3)
            e[i] = 1.0
            S[i] = _skew(e).reshape(9)
        self._S = S
        self._G = np.zeros((batch, n, 4, 4))
        self._G[..., 3, 3] = 1.0
        self._offsets = []
        off = 1
        while off < n:
            self._offsets.append(off)
            off *= 2

    def __call__(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        B, n = self.batch, self.n
        G = self._G
        sc = np.sin(q[..., None] + self._phase)              # (B, n, 2)
        g = (sc[..., None, :] @ self._AB)                     # (B, n, 1, 12)
        g += self._C
        if self._any_prismatic:
            g[..., 0, 3::4] += q[..., None] * self._wp
        G[..., :3, :] = g.reshape(B, n, 3, 4)
        for off in self._offsets:                           # inclusive prefix products
            G[:, off:] = G[:, :-off] @ G[:, off:]
        out = G @ self._H                                   # (B, n, 4, 5)
        ee = out[:, -1, :3, 3:5]                            # (B, 3, 2): p, d
        V = ee[:, None] - out[:, :, :3, 1:3]                # (B, n, 3, 2): p - a'_j, d
        Wx = (out[:, :, :3, 0] @ self._S).reshape(B, n, 3, 3)
        cols = Wx @ V                                       # (B, n, 3, 2)
        if self._any_prismatic:
            cols *= self._rev[:, None, None]
            cols[..., 0] += out[:, :, :3, 0] * (1.0 - self._rev)[:, None]
        J = cols.transpose(0, 3, 2, 1).reshape(B, 6, n)
        return ee[..., 0], ee[..., 1], J


def fk_jacobian(chain: Chain, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Convenience: ``p (..., 3), d (..., 3), J (..., 6, n)`` for ``q`` of shape (..., n)."""
    q = np.asarray(q, dtype=float)
    lead = q.shape[:-1]
    qb = q.reshape(-1, chain.n)
    p, d, J = ChainEvaluator(chain, qb.shape[0])(qb)
    return (p.reshape(*lead, 3).copy(), d.reshape(*lead, 3).copy(),
            J.reshape(*lead, 6, chain.n).copy())
