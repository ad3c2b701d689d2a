"""Control laws for pose tracking: sliding mode (eqs. 33-40), sign, proportional, super-twisting.

Notation (paper, Section V). Plant (eq. 32): ``xdot = J u + lambda`` with ``x = [p, d]``,
``u = qdot``. Sliding variable (eq. 33): ``s = x - x_ref`` (6-vector: position error, then
direction error). Every law here is

    u = J^+ (xdot_ff - v(s)) + (I - J^+ J) z

where ``v(s)`` is the law's task-space correction, ``xdot_ff`` is ``xdot_ref`` when
feed-forward is on (else 0) and ``z = k0 (q_posture - q)`` is the optional null-space posture
term for redundant arms. The laws:

* ``tanh`` (the paper's, eqs. 35, 39-40): ``v = K tanh(eps s)``;
* ``sign`` (eq. 35 as printed, chatters): ``v = K sign(s)``;
* ``proportional`` (resolved rate): ``v = K s`` (``K`` in 1/s);
* ``super_twisting`` (refs. [2], [10]): ``v = k1 |s|^(1/2) sign(s) + w``,
  ``wdot = k2 sign(s)``, component-wise; ``w`` is an extra state of the integrator.

**Misprint (eq. 35).** The paper writes ``u = -K J^+ sign(s)`` with ``K = diag(k1..k6)``
(eq. 36) and ``J^+`` n x 6, so ``K J^+`` only composes when n = 6. The gain acts on the
6-dimensional sliding variable, so the law implemented is ``u = -J^+ K sign(s)``
(``K`` 6 x 6 before ``J^+``); with ``J J^+ = I`` the closed loop (eq. 37) becomes
``sdot = -K sign(s) - xdot_ref + lambda``, whose reaching condition per component is
``k_i > |xdot_ref,i| + |lambda_i|`` (eq. 38).

``J^+`` is the damped least-squares inverse ``J^T (J J^T + mu^2 I)^-1`` (or
``(J^T J + mu^2 I)^-1 J^T`` when the task has more rows than joints, e.g. the pan-tilt unit
tracking a direction), computed with one small linear solve per step, never an SVD. The
damping grows near singularities (Nakamura and Hanafusa): with the manipulability
``w = sqrt(det(J J^T))``, ``mu^2 = mu_min^2 + mu_max^2 (1 - w / w0)^2`` for ``w < w0``.

Look-at task (``task: look_at``, the pan-tilt unit of eq. 29): the end-effector line must
pass through the reference point ``m = p_ref``, i.e. ``d`` must equal the viewing direction
``u = (m - p) / r``, ``r = |m - p|``, from the current end-effector point (the camera
centre): ``s_d = d - u``; since ``u`` depends on ``q``, the task Jacobian is
``J_d + (I - u u^T) J_p / r`` and the feed-forward ``du/dt|_m = (I - u u^T) mdot / r``.
Then the line ``(p, d)`` converges to ``L_Vref = m ^ c ^ einf`` itself. Always oriented.

Unoriented tracking (default): a symmetry axis has no sign, so the reference direction used
at each instant is ``sigma d_ref`` with ``sigma = sign(d . d_ref)`` (the nearer of
``+-d_ref``); ``oriented: true`` keeps ``sigma = 1``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

_EYE = [np.eye(k) for k in range(33)]
LAWS = ("tanh", "sign", "proportional", "super_twisting")
TASKS = {"pose": (0, 1, 2, 3, 4, 5), "position": (0, 1, 2), "direction": (3, 4, 5),
         "look_at": (3, 4, 5)}

# The gufuncs behind numpy.linalg, without its per-call Python checks (5x faster for these
# tiny systems). They skip numpy's error wrapper: a singular or NaN system gives NaN, not
# LinAlgError. The systems here are J J^T + mu^2 I with mu > 0 (never singular for finite J);
# a non-finite result is caught by the loop (cgavs.control.loop.NonFiniteControlError).
# The public functions are the fallback on numpy builds without the private module (tests
# run the loop with them: same results).
try:
    from numpy.linalg import _umath_linalg as _ul

    _solve = _ul.solve
    _det = _ul.det
except (ImportError, AttributeError):  # pragma: no cover - other numpy builds
    _solve = np.linalg.solve
    _det = np.linalg.det


@dataclass(frozen=True)
class ControllerParams:
    """Parameters of one controller (SI units).

    ``K``: the 6 diagonal gains (m/s for positions, 1/s for directions with the sliding
    laws; 1/s for ``proportional``); ``epsilon``: the sigmoid slope of eq. (40) (1/m and
    1 for directions); ``damping``/``damping_max``/``manipulability_threshold``: ``mu_min``,
    ``mu_max``, ``w0`` of the DLS inverse (``w0 = 0``: constant damping); ``task``: rows of
    ``s`` to control (``pose``, ``position`` or ``direction``); ``nullspace_gain`` ``k0``
    and ``posture`` (``None``: the middle of the joint range) for the null-space term;
    ``sta_k1``/``sta_k2``: super-twisting gains.
    """

    law: str = "tanh"
    K: np.ndarray = field(default_factory=lambda: np.full(6, 7.5))
    epsilon: float = 50.0
    feedforward: bool = False
    damping: float = 1e-3
    damping_max: float = 0.05
    manipulability_threshold: float = 0.0
    task: str = "pose"
    oriented: bool = False
    nullspace_gain: float = 0.0
    posture: np.ndarray | None = None
    sta_k1: float = 3.0
    sta_k2: float = 6.0

    def __post_init__(self) -> None:
        if self.law not in LAWS:
            raise ValueError(f"unknown law {self.law!r} (one of {', '.join(LAWS)})")
        if self.task not in TASKS:
            raise ValueError(f"unknown task {self.task!r} (one of {', '.join(TASKS)})")
        K = np.broadcast_to(np.asarray(self.K, dtype=float), (6,)).copy()
        if np.any(K <= 0):
            raise ValueError("gains K must be positive")
        object.__setattr__(self, "K", K)
        if self.damping <= 0:
            raise ValueError("damping must be positive")

    @property
    def rows(self) -> tuple[int, ...]:
        """Indices of the controlled rows of ``s``."""
        return TASKS[self.task]

    @property
    def k_min(self) -> float:
        """The smallest gain on the controlled rows: the ``||K||`` of eq. (38) used here
        (``||K^-1||^-1``, the conservative reading for a diagonal ``K``)."""
        return float(np.min(self.K[list(self.rows)]))


def switching(law: str, s: np.ndarray, epsilon: np.ndarray | float) -> np.ndarray:
    """The law's shape function of ``s``: ``tanh(eps s)``, ``sign(s)`` or ``s``."""
    if law == "tanh":
        return np.tanh(epsilon * s)
    if law == "sign":
        return np.sign(s)
    if law == "proportional":
        return np.asarray(s, dtype=float)
    if law == "super_twisting":
        return np.sqrt(np.abs(s)) * np.sign(s)
    raise ValueError(f"unknown law {law!r}")


def look_at_task(p: np.ndarray, d: np.ndarray, J: np.ndarray, m: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The look-at task (PTU, eq. 29): error, task Jacobian and what the feed-forward needs.

    ``p``, ``d`` (B, 3): end-effector point and line direction; ``J`` (B, 6, n) the pose
    Jacobian (rows dp/dq, then dd/dq); ``m`` (3,) or (B, 3) the point to look at. With
    ``w = m - p``, ``r = |w|`` and the viewing direction ``u = w / r``:

        s_d = d - u,     ds_d/dq = J_d + (I - u u^T) J_p / r

    (``du/dq = -(I - u u^T) dp/dq / r``, so the minus signs cancel). Returns ``s_d`` (B, 3),
    the task Jacobian (B, 3, n), ``u`` (B, 3), ``r`` (B, 1) and ``P = I - u u^T`` (B, 3, 3).
    """
    w = m - p
    r = np.sqrt((w * w).sum(-1))[:, None]
    u = w / r
    P = np.eye(3) - u[:, :, None] * u[:, None, :]
    Jt = J[:, 3:] + (P @ J[:, :3]) / r[:, :, None]
    return d - u, Jt, u, r, P


def damping_squared(J: np.ndarray, mu_min: np.ndarray, mu_max: np.ndarray,
                    w0: np.ndarray) -> np.ndarray:
    """``mu^2`` (B,) of the damped inverse from the manipulability ``sqrt(det(J J^T))``.

    ``mu_min``, ``mu_max``, ``w0``: (B,) arrays; ``w0 <= 0`` gives constant ``mu_min^2``.
    """
    m, n = J.shape[-2:]
    JT = np.swapaxes(J, -1, -2)
    A = J @ JT if m <= n else JT @ J
    w = np.sqrt(np.maximum(_det(A), 0.0))
    ratio = np.where(w0 > 0, np.clip(1.0 - w / np.where(w0 > 0, w0, 1.0), 0.0, 1.0), 0.0)
    return mu_min ** 2 + (mu_max * ratio) ** 2


def dls_apply(J: np.ndarray, R: np.ndarray, mu2: np.ndarray,
              damp: np.ndarray | None = None) -> np.ndarray:
    """``J^+ R`` with the damped inverse, for ``J`` (B, m, n), ``R`` (B, m, k), ``mu2`` (B,).

    ``m <= n``: ``J^T (J J^T + mu^2 I)^-1 R``; else ``(J^T J + mu^2 I)^-1 J^T R`` (equal
    identities, the smaller system is solved). Returns (B, n, k). ``damp``, when given,
    is the precomputed ``mu^2 I`` (B, k, k) of the smaller system (the loop's fast path).
    """
    m, n = J.shape[-2:]
    JT = np.swapaxes(J, -1, -2)
    if damp is None:
        damp = mu2[:, None, None] * _EYE[min(m, n)]
    if m <= n:
        return JT @ _solve(J @ JT + damp, R)
    return _solve(JT @ J + damp, JT @ R)


def dls_pinv(J: np.ndarray, mu2: float | np.ndarray = 0.0) -> np.ndarray:
    """The damped pseudo-inverse itself, (..., n, m): a convenience for tests and analysis."""
    J = np.asarray(J, dtype=float)
    lead = J.shape[:-2]
    Jb = J.reshape(-1, *J.shape[-2:])
    mu2 = np.broadcast_to(np.asarray(mu2, dtype=float), (Jb.shape[0],))
    eye = np.broadcast_to(np.eye(J.shape[-2]), (Jb.shape[0], J.shape[-2], J.shape[-2]))
    out = dls_apply(Jb, np.ascontiguousarray(eye), mu2)
    return out.reshape(*lead, J.shape[-1], J.shape[-2])
