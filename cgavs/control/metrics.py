"""Tracking, chattering and limit metrics of a run, and the stability checks made before it.

Errors, per sample: position ``e_p = ||p - p_ref||`` (m) and direction
``e_d = 2 asin(||d - d_ref|| / 2)`` (the angle between the unit vectors, exact), with ``d_ref``
the direction actually tracked (sign-flipped when unoriented).

Chattering, over the window ``t >= after``: the total variation of ``u`` per second,
``TV = sum_k sum_j |u_j(t_{k+1}) - u_j(t_k)| / T_window`` (rad/s^2), and the high-frequency
power of ``u``, ``sum_j sum_{f > f_c} |U_j(f)|^2 * 2 / N^2`` (rad^2/s^2; Parseval, so a pure
sinusoid of amplitude ``A`` above ``f_c`` gives ``A^2 / 2``), with its fraction of the AC power.

Checks before the run:

* eq. (38), ``||K|| > ||xdot_ref|| + ||lambda||``: evaluated with ``||K|| = min_i k_i`` over the
  controlled rows (the reaching condition holds in every direction only then),
  ``max_t ||xdot_ref||`` and the disturbance bound; the per-component reaching conditions
  ``k_i > max|xdot_ref,i| + max|lambda_i|`` are reported too. (With the sigmoid, eq. 40,
  it guarantees convergence into the boundary layer ``|s_i| ~ 1/eps``, not to zero; joint
  speed limits lower the gain actually available.)
* discretisation: with explicit steps ``dt`` the linearised loop ``sdot = -K eps s`` is
  stable only for ``K eps dt < 2`` (Euler; RK4 reaches 2.79); above it ``tanh(eps s)``
  acts like ``sign`` and chatters. ``K = 7.5``, ``dt = 1 ms``: ``eps < 267``. For the
  proportional law the same bound reads ``K dt < 2``; ``sign`` always chatters at the step.
"""

from __future__ import annotations

import numpy as np

from cgavs.control.laws import ControllerParams

DISCRETE_LIMIT = 2.0


def errors(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(e_p (m), e_d (degrees))`` of sliding variables ``s`` (..., 6) of unit directions."""
    ep = np.linalg.norm(s[..., :3], axis=-1)
    ed = np.degrees(2 * np.arcsin(np.clip(np.linalg.norm(s[..., 3:], axis=-1) / 2, 0, 1)))
    return ep, ed


def _settle_time(t: np.ndarray, e: np.ndarray, tol: float) -> float | None:
    """First time after which ``e`` stays below ``tol`` to the end (``None`` if never)."""
    above = np.nonzero(e >= tol)[0]
    if above.size == 0:
        return float(t[0])
    k = above[-1] + 1
    return float(t[k]) if k < t.size else None


def _first_time(t: np.ndarray, e: np.ndarray, tol: float) -> float | None:
    below = np.nonzero(e < tol)[0]
    return float(t[below[0]]) if below.size else None


def chattering(t: np.ndarray, u: np.ndarray, cutoff: float) -> dict:
    """Total variation per second and high-frequency power of ``u`` (N, n) sampled at ``t``."""
    if t.size < 3:
        return {"total_variation_per_s": 0.0, "hf_power": 0.0, "hf_fraction": 0.0}
    span = float(t[-1] - t[0])
    tv = float(np.abs(np.diff(u, axis=0)).sum() / span)
    dt = float(t[1] - t[0])
    ac = u - u.mean(axis=0)
    U = np.fft.rfft(ac, axis=0)
    f = np.fft.rfftfreq(u.shape[0], dt)
    weight = np.full(f.shape, 2.0)
    weight[0] = 1.0
    if u.shape[0] % 2 == 0:
        weight[-1] = 1.0
    power = (np.abs(U) ** 2) * weight[:, None] / u.shape[0] ** 2
    hf = float(power[f > cutoff].sum())
    total = float(power.sum())
    return {"total_variation_per_s": tv, "hf_power": hf,
            "hf_fraction": hf / total if total > 0 else 0.0, "hf_cutoff_hz": cutoff}


def stability_check(ctrl: ControllerParams, xdot_ref: np.ndarray, lambda_max: np.ndarray,
                    dt: float, duration: float | None = None) -> dict:
    """Eq. (38), the discretisation bound and (with ``duration``) the time constant, before the
    run.

    ``xdot_ref`` (T, 6) the reference rates; ``lambda_max`` (6,) the per-component
    disturbance bounds. Returns a JSON-ready dict with ``satisfied`` flags and ``warnings``.

    Time constant: near the sliding surface ``tanh(eps s) ~ eps s``, so ``s' = -K eps s`` and the
    error decays as ``exp(-t / tau)`` with ``tau = 1 / (K_min eps)`` (``1 / K_min`` for the
    proportional law); ``tau`` longer than the run (e.g. ``epsilon: 1e-6``: ``tau`` ~ 1.3e5 s)
    is a warning: the arm barely moves although eq. (38) holds.
    """
    rows = list(ctrl.rows)
    xd = np.asarray(xdot_ref, float)[:, rows]
    lam = np.asarray(lambda_max, float)[rows]
    xd_norm = float(np.max(np.linalg.norm(xd, axis=1))) if xd.size else 0.0
    lam_norm = float(np.linalg.norm(lam))
    k_min = ctrl.k_min
    per_comp_need = np.abs(xd).max(axis=0) + lam if xd.size else lam
    warnings = []
    out: dict = {"law": ctrl.law, "K_min": k_min, "xdot_ref_max": xd_norm,
                 "lambda_bound": lam_norm}
    if ctrl.law in ("tanh", "sign", "super_twisting"):
        if ctrl.law == "super_twisting":
            out["note"] = ("super-twisting: needs k2 > bound of d/dt(lambda - xdot_ref); eq. (38) "
                           "shown for the first-order law")
        margin = k_min - (xd_norm + lam_norm)
        out.update({"margin": margin, "satisfied": bool(margin > 0),
                    "per_component_required": per_comp_need.tolist(),
                    "per_component_satisfied": bool(np.all(ctrl.K[rows] > per_comp_need))})
        if ctrl.law != "super_twisting" and margin <= 0:
            warnings.append(f"eq. (38) violated: ||K|| = {k_min:g} <= max||xdot_ref|| + "
                            f"||lambda|| = {xd_norm + lam_norm:g}")
    else:
        out.update({"margin": None, "satisfied": None,
                    "note": "proportional law: no reaching condition; steady error ~ "
                            "(||xdot_ref|| + ||lambda||) / K"})
    tau = 1.0 / (k_min * ctrl.epsilon) if ctrl.law == "tanh" else \
        1.0 / k_min if ctrl.law == "proportional" else None
    if tau is not None:
        out["time_constant_s"] = tau
        if duration is not None and tau > duration:
            gain = "K_min * epsilon" if ctrl.law == "tanh" else "K_min"
            warnings.append(f"the law's time constant 1 / ({gain}) = {tau:.3g} s is longer than the run "
                            f"({duration:g} s): the error barely decays (raise "
                            f"{'epsilon or K' if ctrl.law == 'tanh' else 'K'})")
    k_max = float(np.max(ctrl.K[rows]))
    if ctrl.law == "tanh":
        value = k_max * ctrl.epsilon * dt
        eps_max = DISCRETE_LIMIT / (k_max * dt)
        out["discretisation"] = {"K_eps_dt": value, "limit": DISCRETE_LIMIT,
                                 "epsilon_max": eps_max, "satisfied": bool(value < DISCRETE_LIMIT)}
        if value >= DISCRETE_LIMIT:
            warnings.append(f"K*eps*dt = {value:.3g} >= 2: tanh(eps s) acts like sign at this "
                            f"step and chatters (eps below {eps_max:.3g} avoids it)")
    elif ctrl.law == "proportional":
        value = k_max * dt
        out["discretisation"] = {"K_dt": value, "limit": DISCRETE_LIMIT,
                                 "satisfied": bool(value < DISCRETE_LIMIT)}
        if value >= DISCRETE_LIMIT:
            warnings.append(f"K*dt = {value:.3g} >= 2: the discrete loop is unstable")
    elif ctrl.law == "sign":
        out["discretisation"] = {"note": "sign(s) switches every step: chattering of "
                                         "amplitude ~K*dt by design", "satisfied": False}
    out["warnings"] = warnings
    return out


def run_metrics(t: np.ndarray, q: np.ndarray, u: np.ndarray, s: np.ndarray, qd_max: np.ndarray,
                velocity_hits: np.ndarray, position_hits: np.ndarray, after: float = 1.0,
                position_tol: float = 1e-3, direction_tol_deg: float = 1.0,
                hf_cutoff: float = 50.0) -> dict:
    """Metrics of one run (arrays (N, .) of one batch member), JSON-ready."""
    ep, ed = errors(s)
    win = t >= after
    if not np.any(win):
        win = np.zeros_like(t, dtype=bool)
        win[-1] = True

    def rms(e: np.ndarray) -> float:
        return float(np.sqrt(np.mean(e[win] ** 2)))

    peak = np.abs(u).max(axis=0)
    finite = np.isfinite(qd_max)
    return {
        "after_s": after,
        "position_error": {
            "final_m": float(ep[-1]), "rms_after_m": rms(ep), "max_after_m": float(ep[win].max()),
            "time_to_tol_s": _first_time(t, ep, position_tol),
            "settled_time_s": _settle_time(t, ep, position_tol), "tol_m": position_tol},
        "direction_error": {
            "final_deg": float(ed[-1]), "rms_after_deg": rms(ed),
            "max_after_deg": float(ed[win].max()),
            "time_to_tol_s": _first_time(t, ed, direction_tol_deg),
            "settled_time_s": _settle_time(t, ed, direction_tol_deg), "tol_deg": direction_tol_deg},
        "chattering": chattering(t[win], u[win], hf_cutoff),
        "chattering_whole_run": chattering(t, u, hf_cutoff),
        "peak_joint_speed": {
            "max_rad_s": float(peak.max()), "per_joint_rad_s": peak.tolist(),
            "max_ratio_to_limit": float(np.max(peak[finite] / qd_max[finite]))
            if np.any(finite) else None},
        "limit_hits": {
            "velocity_per_joint": velocity_hits.tolist(), "velocity_total": int(velocity_hits.sum()),
            "position_per_joint": position_hits.tolist(), "position_total": int(position_hits.sum())},
        "joint_range_used": {"min": q.min(axis=0).tolist(), "max": q.max(axis=0).tolist()},
    }
