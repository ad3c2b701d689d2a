"""Up-front reachability of a reference: batched inverse kinematics within the joint limits.

Before a run, the reference is sampled at ``samples`` times and every sample is solved at
once (one batch) by damped Newton steps ``q <- clamp(q + J^+ (x_ref - x))`` from the
initial configuration (:func:`cgavs.robot.ik.descend`, the robot package's IK iteration, with
this module's task residual; ``J^+`` damped with ``lambda = 0.01``, steps of at most 0.5 rad),
with the joint positions clamped to their limits and, when unoriented, the nearer of
``+-d_ref``. A sample is *reachable* when the residual ends below
``tol_position`` and ``tol_direction_deg`` on the controlled rows. The report gives the worst
residual and where it occurs, the closest approach of any joint to its limits along the
solutions, as a fraction of the joint's range (the Panda with eq. (43)'s ``+y`` approach
direction ends on joint 6's limit near ``x = -0.2``; a locked or an unlimited joint has no
such fraction and is left out, :func:`limit_margins`), and the joint speed the reference's
own motion needs, ``|J^+ xdot_ref|`` against ``qd_max``. Newton from one seed can miss a
solution that exists, so "unreachable" means "not found from q0 within the limits", which is
what the controller would face.
"""

from __future__ import annotations

import numpy as np

from cgavs.control.chain import Chain
from cgavs.control.laws import TASKS, dls_apply
from cgavs.control.metrics import errors
from cgavs.control.references import Reference
from cgavs.robot.ik import descend
from cgavs.robot.kinematics import pose_jacobian
from cgavs.robot.model import RobotModel


def limit_margins(q: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per sample and joint of ``q`` (B, n): the distance to the nearer limit as a fraction of
    the joint's range, and whether the joint is at a limit (within 1e-9 of the range, or of
    1 rad or m without one).

    The fraction needs a finite, non-zero range: a locked joint (``lower == upper``) and a
    joint unlimited on a side get ``inf`` (left out of the minimum; dividing printed numpy's
    'invalid value encountered in divide' and gave NaN). A locked joint is always at its
    limits; an unlimited side never is.
    """
    ranged = np.isfinite(lo) & np.isfinite(hi) & (hi > lo)
    span = np.where(ranged, hi - lo, 1.0)       # finite: lo is never +inf nor hi -inf
    dist = np.minimum(q - lo, hi - q)           # inf towards an unlimited side
    return np.where(ranged, dist / span, np.inf), dist < 1e-9 * span


def check_reachability(chain: Chain | RobotModel, reference: Reference, q0: np.ndarray,
                       task: str = "pose", oriented: bool = False, samples: int = 101,
                       iterations: int = 60, tol_position: float = 1e-3,
                       tol_direction_deg: float = 0.5) -> dict:
    """Reachability report (JSON-ready) of ``reference`` for a robot (a model, or a
    :class:`Chain`) from ``q0`` (n,)."""
    model = chain if isinstance(chain, RobotModel) else chain.model
    rows = list(TASKS[task])
    idx = np.unique(np.linspace(0, reference.t.size - 1, samples).round().astype(int))
    xr = reference.x[idx].copy()
    B = idx.size
    q = np.broadcast_to(np.asarray(q0, float), (B, model.n)).copy()
    lo, hi = model.q_lower, model.q_upper
    mu2 = np.full(B, 1e-4)
    look_at = task == "look_at"

    def task_jacobian(p, d, J):
        """Targets (B, 6) and the Jacobian of the controlled rows at the current pose."""
        target = xr.copy()
        if look_at:  # d must point from p to the reference point: u = (m - p) / r
            w = xr[:, :3] - p
            r = np.linalg.norm(w, axis=1)[:, None]
            u = w / r
            target[:, 3:] = u
            Pu = np.eye(3) - u[:, :, None] * u[:, None, :]
            return target, J[:, 3:] + (Pu @ J[:, :3]) / r[:, :, None]
        if not oriented:
            target[:, 3:] *= np.copysign(1.0, np.einsum("ij,ij->i", d, xr[:, 3:]))[:, None]
        return target, J[:, rows]

    def residual(p, d, J):
        target, Jt = task_jacobian(p, d, J)
        return (target - np.concatenate([p, d], -1))[:, rows], Jt

    q = descend(model, q, residual, lo, hi, iterations, damping=0.01, max_step=0.5)
    pj = pose_jacobian(model, q)
    p, d, J = pj.p, pj.d, pj.J
    x = np.concatenate([p, d], -1)
    xr, Jt = task_jacobian(p, d, J)
    s = x - xr
    if task == "position":
        s[:, 3:] = 0.0
    elif task in ("direction", "look_at"):
        s[:, :3] = 0.0
    ep, ed = errors(s)
    ok = (ep < tol_position) & (ed < tol_direction_deg)
    margin, at_limits = limit_margins(q, lo, hi)
    worst = int(np.argmax(ep / tol_position + ed / tol_direction_deg))
    jm = np.unravel_index(int(np.argmin(margin)), margin.shape) if np.isfinite(margin).any() \
        else None
    at_limit = [int(j) + 1 for j in np.nonzero(at_limits[worst])[0]]
    xd = reference.xdot[idx]
    qd_need = np.abs(dls_apply(Jt, xd[:, rows][:, :, None], mu2)[..., 0])
    finite = np.isfinite(model.qd_max)
    speed_ratio = float(np.max(qd_need[:, finite] / model.qd_max[finite])) if finite.any() else 0.0
    report = {
        "samples": int(B), "reachable_fraction": float(ok.mean()), "reachable": bool(ok.all()),
        "max_position_residual_m": float(ep.max()), "max_direction_residual_deg": float(ed.max()),
        "worst_t": float(reference.t[idx[worst]]),
        "worst_reference_position": xr[worst, :3].tolist(),
        "joints_at_limit_at_worst": at_limit,
        "first_unreachable_t": float(reference.t[idx[np.argmin(ok)]]) if not ok.all() else None,
        "min_limit_margin_fraction": None if jm is None else float(margin[jm]),
        "min_margin_joint": None if jm is None else int(jm[1]) + 1,
        "min_margin_t": None if jm is None else float(reference.t[idx[jm[0]]]),
        "reference_speed_ratio_to_limits": speed_ratio,
    }
    warnings = []
    if not report["reachable"]:
        warnings.append(
            f"reference not reachable within the joint limits from q0 at "
            f"{(1 - report['reachable_fraction']) * 100:.0f}% of samples (first at "
            f"t = {report['first_unreachable_t']:g} s; worst residual "
            f"{report['max_position_residual_m'] * 1000:.3g} mm / "
            f"{report['max_direction_residual_deg']:.3g} deg at t = {report['worst_t']:g} s, "
            f"x_ref = {np.round(xr[worst, :3], 3).tolist()}"
            + (f", joint(s) {', '.join(map(str, at_limit))} at their limits)" if at_limit
               else ")"))
    if speed_ratio > 1:
        warnings.append(f"the reference's own motion needs {speed_ratio:.3g}x the joint speed "
                        "limits somewhere")
    report["warnings"] = warnings
    return report
