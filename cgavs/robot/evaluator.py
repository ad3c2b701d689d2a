"""Per-step pose and pose Jacobian of a fixed batch: the control loop's kinematics call.

``ev = PoseEvaluator(model, B)``; ``p, d, J = ev(q)`` with ``q`` (B, n) gives the end-effector
point ``p`` (B, 3) (eq. 16), the unit direction ``d`` (B, 3) of its line and the pose Jacobian
``J`` (B, 6, n), rows ``dp/dq`` (eq. 18) then ``dd/dq`` (eq. 19), column ``j`` = joint ``j``,
base frame; the same numbers as :func:`cgavs.robot.pose_jacobian` (one implementation: the
generated kernel of :mod:`cgavs.robot.kernel`, see there for the maths and the signs).

How a batch is run depends on its size, measured in ``bench/kinematics.py``:

* ``B <= SMALL_BATCH``: the generated straight-line code on Python floats, once per row
  (about 9-10 us a row for a 7-joint arm), then one array built from the tuples;
* larger batches: the same code on numpy rows (~220-260 us of fixed cost: about 190-210
  ufunc calls whatever the batch), written into one preallocated component-major
  ``(k, B)`` buffer.

Both run the kernel without the 4x4 transform (``transform=False``: 10-15 % fewer
statements; the loop needs ``p``, ``d`` and ``J`` only). Measured against the former 4x4
prefix-scan evaluator of ``cgavs.control.chain`` (which this replaces), CPU time per call,
arm7, same session: B = 1: 13 us against 51, B = 8: 74 against 97, B = 16: 140 against 145,
B = 24: 210 against 194, B = 32: 242 against 242, B = 64: 248 against 434, B = 10,000: 4.1 ms
against 71 ms.

The returned arrays may share memory with internal buffers (large batches) or be fresh
(small ones): copy them before the next call if they must be kept. A mutable workspace by
design, not a result.
"""

from __future__ import annotations

import numpy as np

from cgavs.robot.kernel import Kernel, get_kernel
from cgavs.robot.model import RobotModel

SMALL_BATCH = 24
"""Largest batch run row by row on the float kernel: above it the numpy-rows kernel's fixed
cost (~200 ufunc calls) is less than ~9-10 us a row (7-joint arms, measured 2026-12-13)."""


def batch_args(k: Kernel, q2: np.ndarray) -> list[np.ndarray]:
    """Rows of the numpy kernel ``k`` for ``q2`` (N, n): cosines and sines of ``f q_j``
    (revolute), ``f q_j`` (prismatic), ``f = k.angle_factor``; one cos/sin call when every
    joint is revolute."""
    h = np.multiply(q2.T, k.angle_factor, order="C")  # (n, N), contiguous rows per joint
    if all(k.revolute):
        c, s = np.cos(h), np.sin(h)
        args = []
        for j in range(len(k.revolute)):
            args += [c[j], s[j]]
        return args
    args = []
    for j, rev in enumerate(k.revolute):
        args += [np.cos(h[j]), np.sin(h[j])] if rev else [h[j]]
    return args


def rows_kernel(k: Kernel, q2: np.ndarray) -> np.ndarray:
    """Outputs (N, k) of the float kernel run on each row of ``q2`` (N, n), N >= 1."""
    scalar = k.scalar
    return np.array([scalar(*row) for row in q2.tolist()], dtype=float)


def run_kernel(k: Kernel, q2: np.ndarray) -> np.ndarray:
    """Outputs of ``k`` for ``q2`` (N, n), as (N, k): row by row for ``1 <= N <=``
    :data:`SMALL_BATCH` (a fresh C-ordered array), else on numpy rows (a transposed view of
    a fresh component-major (k, N) buffer)."""
    if 0 < q2.shape[0] <= SMALL_BATCH:
        return rows_kernel(k, q2)
    buf = np.empty((k.src.n_out, q2.shape[0]))
    k.batch(buf, *batch_args(k, q2))
    return buf.T


class PoseEvaluator:
    """``p (B, 3), d (B, 3), J (B, 6, n) = ev(q (B, n))`` for a fixed batch ``B``.

    Row by row on the float kernel for ``B <=`` :data:`SMALL_BATCH`, else on numpy rows into
    a buffer allocated once (views of it are returned)."""

    def __init__(self, model: RobotModel, batch: int = 1) -> None:
        self.model, self.batch, self.n = model, int(batch), model.n
        self._kernel = get_kernel(model, jacobian=True, transform=False)  # p, d, J only
        self._small = 0 < self.batch <= SMALL_BATCH
        self._buf = None if self._small else np.empty((self._kernel.src.n_out, self.batch))

    def __call__(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n, B = self.n, self.batch
        if self._small:
            out = rows_kernel(self._kernel, q)
            return out[:, 0:3], out[:, 3:6], out[:, 6:].reshape(B, 6, n)
        buf = self._buf
        self._kernel.batch(buf, *batch_args(self._kernel, q))
        return buf[0:3].T, buf[3:6].T, buf[6:].reshape(6, n, B).transpose(2, 0, 1)
