"""The closed loop: joint-space integration of ``qdot = u(q, t) + J^+ lambda`` (eq. 32).

State ``y = [q]`` (plus the super-twisting integral ``w``). Integrators, fixed step ``dt``:

* ``rk4`` (default): classical Runge-Kutta; the controller is evaluated at every stage, so
  this is the continuous-time closed loop of the paper's eq. (37);
* ``euler``: ``y_{k+1} = y_k + dt f(t_k, y_k)``, i.e. a controller sampled at ``1/dt``
  with a zero-order hold on the joint velocity (exact for ``qdot = u``).

References and disturbances are sampled on the grid of half steps before the run, so the
loop only indexes arrays. Joint limits (:class:`Limits`):

* position: a joint at a limit cannot move further out (its velocity component pointing
  out is zeroed) and ``q`` is clamped to ``[q_lower, q_upper]`` after every step;
* velocity ``scale`` (default): ``u <- u / max(1, max_j |u_j| / qd_max_j)``, which keeps the
  direction of the task-space motion; ``clip``: each joint clipped on its own; ``off``.

Hits are counted at the sample instants (the first stage of each step): per joint, the
number of samples at which that joint's velocity limit was binding (for ``scale``: the
joint that set the scale) and at which its position limit zeroed a velocity or ``q``
was clamped.

:func:`simulate` is batched over ``B`` simulations that share the robot, the grid and the
law (``--sweep`` of gains, ``epsilon``, initial ``q``, disturbances): the numpy calls per step
are the same for any ``B`` (8 runs cost about 2.4 single batched runs).
:func:`simulate_scalar` is the single-run fast path (:mod:`cgavs.control.scalar`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from cgavs.control.laws import ControllerParams, damping_squared, dls_apply, look_at_task
from cgavs.control.references import Reference
from cgavs.errors import GeometryError

INTEGRATORS = ("rk4", "euler")
PROGRESS_EVERY = 500
VELOCITY_MODES = ("scale", "clip", "off")

Kinematics = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]


class NonFiniteControlError(GeometryError):
    """The closed loop produced a non-finite joint velocity or angle (NaN or inf).

    Raised instead of returning a trajectory full of NaN: e.g. a look-at point on the camera
    centre (``r = |m - p| = 0``), a non-finite reference, or a diverging loop. ``run``: the
    batch member (0-based) where it happened."""

    def __init__(self, message: str, run: int = 0) -> None:
        super().__init__(message)
        self.run = run


def _first_non_finite(u: np.ndarray, q: np.ndarray, dt: float) -> None:
    """Raise :class:`NonFiniteControlError` naming the first sample (and run) where ``u``
    or ``q`` (N + 1, B, n) is not finite."""
    bad = ~(np.isfinite(u).all(axis=-1) & np.isfinite(q).all(axis=-1))
    if bad.any():
        k, b = np.argwhere(bad)[0]
        raise NonFiniteControlError(
            f"the control became non-finite at t = {k * dt:.6g} s (run {b + 1} of "
            f"{bad.shape[1]}): a singular task (a look-at point on the camera centre?), a "
            "non-finite reference or a diverging loop", run=int(b))


@dataclass(frozen=True)
class Limits:
    """Joint limits (n,) each; ``inf`` entries are no limit."""

    q_lower: np.ndarray
    q_upper: np.ndarray
    qd_max: np.ndarray
    position: bool = True
    velocity: str = "scale"

    def __post_init__(self) -> None:
        if self.velocity not in VELOCITY_MODES:
            raise ValueError(f"unknown velocity limit mode {self.velocity!r}")


@dataclass(frozen=True)
class SimulationResult:
    """Sampled closed loop of ``B`` runs: ``t`` (N+1,); per run (B, N+1, .): ``q``, ``u``
    (commanded joint velocity after limits), ``x`` (pose [p, d]), ``ref`` (the reference
    actually tracked: ``d_ref`` sign-flipped when unoriented), ``s = x - ref``, ``lam`` (the
    disturbance); hit counts (B, n); ``demand_ratio`` (B,) the largest
    ``max_j |u_j| / qd_max_j`` the law asked for before the speed limits; ``wall_time``
    of the loop in seconds."""

    t: np.ndarray
    q: np.ndarray
    u: np.ndarray
    x: np.ndarray
    ref: np.ndarray
    s: np.ndarray
    lam: np.ndarray
    velocity_hits: np.ndarray
    position_hits: np.ndarray
    demand_ratio: np.ndarray
    wall_time: float
    integrator: str
    dt: float


def _per_run(values, B: int, width: int | None = None) -> np.ndarray:
    a = np.asarray(values, dtype=float)
    return np.broadcast_to(a, (B,) if width is None else (B, width)).copy()


def simulate(kinematics: Kinematics, n: int, controllers: list[ControllerParams],
             reference: Reference, q0: np.ndarray, dt: float, limits: Limits,
             disturbance: np.ndarray | None = None, integrator: str = "rk4",
             progress: Callable[[int], None] | None = None) -> SimulationResult:
    """Run ``B = len(controllers)`` closed loops in one batch.

    ``kinematics(q (B, n)) -> p (B, 3), d (B, 3), J (B, 6, n)`` (e.g. a
    :class:`cgavs.robot.evaluator.PoseEvaluator` for batch ``B``); ``reference`` sampled on
    the half-step grid ``k dt / 2`` (``2N + 1`` samples for ``N`` steps); ``q0`` (B, n);
    ``disturbance`` ``None`` or (B, 2N + 1, 6) on the same grid. All controllers must share
    ``law``, ``task``, ``oriented`` and ``feedforward``. ``progress(k)`` is called with the
    number of steps done since its last call, every :data:`PROGRESS_EVERY` steps.
    """
    if integrator not in INTEGRATORS:
        raise ValueError(f"unknown integrator {integrator!r}")
    B = len(controllers)
    c0 = controllers[0]
    for c in controllers[1:]:
        if (c.law, c.task, c.oriented, c.feedforward) != (c0.law, c0.task, c0.oriented,
                                                          c0.feedforward):
            raise ValueError("a batch must share law, task, oriented and feedforward")
    n_grid = reference.x.shape[0]
    steps = (n_grid - 1) // 2
    rows = list(c0.rows)
    full = len(rows) == 6
    m = len(rows)
    law = c0.law
    sta = law == "super_twisting"
    ff = c0.feedforward
    look_at = c0.task == "look_at"
    oriented = c0.oriented or look_at
    K = np.stack([c.K[rows] for c in controllers])                      # (B, m)
    eps = _per_run([c.epsilon for c in controllers], B)[:, None]
    k1 = _per_run([c.sta_k1 for c in controllers], B)[:, None]
    k2 = _per_run([c.sta_k2 for c in controllers], B)[:, None]
    mu_min = _per_run([c.damping for c in controllers], B)
    mu_max = _per_run([c.damping_max for c in controllers], B)
    w0 = _per_run([c.manipulability_threshold for c in controllers], B)
    adaptive = bool(np.any(w0 > 0))
    mu2_const = mu_min ** 2
    eye_small = np.eye(min(m, n))
    damp_const = mu2_const[:, None, None] * np.eye(min(m, n))
    k0 = _per_run([c.nullspace_gain for c in controllers], B)[:, None]
    use_null = bool(np.any(k0 != 0))
    bounded = np.isfinite(limits.q_lower) & np.isfinite(limits.q_upper)
    mid = np.zeros(n)
    mid[bounded] = (limits.q_lower[bounded] + limits.q_upper[bounded]) / 2
    posture = np.stack([mid if c.posture is None else np.asarray(c.posture, float)
                        for c in controllers])
    q_lo, q_hi, qd = limits.q_lower, limits.q_upper, limits.qd_max
    pos_lim = limits.position and bool(np.any(np.isfinite(q_lo) | np.isfinite(q_hi)))
    has_qd = bool(np.any(np.isfinite(qd)))
    vel_mode = limits.velocity if has_qd else "off"
    inv_qd = 1.0 / qd
    guard_lo, guard_hi = q_lo + 1e-12, q_hi - 1e-12
    ref_x, ref_xd = reference.x, reference.xdot
    lam_grid = disturbance
    use_dist = lam_grid is not None and bool(np.any(lam_grid != 0))

    ny = n + (m if sta else 0)
    y = np.zeros((B, ny))
    y[:, :n] = q0
    if pos_lim:
        np.clip(y[:, :n], q_lo, q_hi, out=y[:, :n])
    N1 = steps + 1
    out_q = np.empty((N1, B, n))
    out_u = np.empty((N1, B, n))
    out_x = np.empty((N1, B, 6))
    out_ref = np.empty((N1, B, 6))
    vel_hits = np.zeros((B, n), dtype=np.int64)
    pos_hits = np.zeros((B, n), dtype=np.int64)
    demand = np.zeros(B)
    X = np.empty((B, 6))
    sig6 = np.ones((B, 6))
    ydot = np.empty((B, ny))
    brange = np.arange(B)

    def f(i: int, yy: np.ndarray, record: int) -> np.ndarray:
        q = yy[:, :n]
        p, d, J = kinematics(q)
        X[:, :3] = p
        X[:, 3:] = d
        xr = ref_x[i]
        if look_at:  # d_ref = u = (m - p) / r, the viewing direction from p to m
            st, Jt, u_, r, Pu = look_at_task(p, d, J, xr[:3])
            xr_eff = np.concatenate([np.broadcast_to(xr[:3], (B, 3)), u_], -1)
            mdot = ref_xd[i][:3]
            xrd_eff = np.concatenate([np.broadcast_to(mdot, (B, 3)),
                                      (Pu @ mdot) / r], -1)
        elif oriented:
            xr_eff = np.broadcast_to(xr, (B, 6))
            xrd_eff = ref_xd[i]
        else:  # sigma = sign(d . d_ref), +1 on a tie
            sig6[:, 3:] = np.copysign(1.0, d @ xr[3:])[:, None]
            xr_eff = xr * sig6
            xrd_eff = ref_xd[i] * sig6
        if not look_at:
            s = X - xr_eff
            if full:
                st, Jt = s, J
            else:
                st, Jt = s[:, rows], J[:, rows]
        if law == "tanh":
            v = K * np.tanh(eps * st)
        elif law == "sign":
            v = K * np.sign(st)
        elif law == "proportional":
            v = K * st
        else:
            v = k1 * np.sqrt(np.abs(st)) * np.sign(st) + yy[:, n:]
        if ff:
            v = v - (xrd_eff if full else xrd_eff[..., rows])
        if use_null:
            z = k0 * (posture - q)
            v = v + (Jt @ z[:, :, None])[..., 0]
        if adaptive:
            mu2 = damping_squared(Jt, mu_min, mu_max, w0)
            damp = mu2[:, None, None] * eye_small
        else:
            mu2, damp = mu2_const, damp_const
        if use_dist:
            lam = lam_grid[:, i]
            R = np.stack([v, lam if full else lam[:, rows]], -1)
            sol = dls_apply(Jt, R, mu2, damp)
            u = -sol[..., 0]
            qd_dist = sol[..., 1]
        else:
            u = -dls_apply(Jt, v[:, :, None], mu2, damp)[..., 0]
        if use_null:
            u += z
        if pos_lim and ((q <= guard_lo).any() or (q >= guard_hi).any()):
            block = ((q <= guard_lo) & (u < 0)) | ((q >= guard_hi) & (u > 0))
            u[block] = 0.0
            if record:
                pos_hits[block] += 1
        if vel_mode == "scale":
            r = np.abs(u) * inv_qd
            rmax = r.max(axis=1)
            if record:
                np.maximum(demand, rmax, out=demand)
            if rmax.max() > 1.0:
                j = r.argmax(axis=1)
                over = rmax > 1.0
                u /= np.maximum(rmax, 1.0)[:, None]
                if record:
                    vel_hits[brange[over], j[over]] += 1
        elif vel_mode == "clip":
            if record:
                np.maximum(demand, (np.abs(u) * inv_qd).max(axis=1), out=demand)
            over = np.abs(u) > qd
            if over.any():
                np.clip(u, -qd, qd, out=u)
                if record:
                    vel_hits[over] += 1
        elif record and has_qd:  # limits off: the ratio the law asks for, nothing enforces it
            np.maximum(demand, (np.abs(u) * inv_qd).max(axis=1), out=demand)
        if record:
            k = i // 2
            out_q[k] = q
            out_u[k] = u
            out_x[k] = X
            out_ref[k] = xr_eff
        ydot[:, :n] = u + qd_dist if use_dist else u
        if sta:
            ydot[:, n:] = k2 * np.sign(st)
        return ydot

    t0 = time.perf_counter()
    h2, h6 = dt / 2, dt / 6
    # NaN/inf (a singular task) is checked after the loop: _first_non_finite
    with np.errstate(invalid="ignore", divide="ignore"):
        for k in range(steps):
            if progress is not None and k and k % PROGRESS_EVERY == 0:
                progress(PROGRESS_EVERY)
            i = 2 * k
            if integrator == "euler":
                y += dt * f(i, y, 1)
            else:
                k1_ = f(i, y, 1).copy()
                k2_ = f(i + 1, y + h2 * k1_, 0).copy()
                k3_ = f(i + 1, y + h2 * k2_, 0).copy()
                k4_ = f(i + 2, y + dt * k3_, 0)
                k2_ += k3_
                k2_ *= 2.0
                k2_ += k1_
                k2_ += k4_
                y += h6 * k2_
            if pos_lim:
                qv = y[:, :n]
                if (qv < q_lo).any() or (qv > q_hi).any():
                    clamped = (qv < q_lo) | (qv > q_hi)
                    pos_hits[clamped] += 1
                    np.clip(qv, q_lo, q_hi, out=qv)
        f(2 * steps, y, 1)
    wall = time.perf_counter() - t0
    _first_non_finite(out_u, out_q, dt)
    if progress is not None:
        progress(steps - (steps - 1) // PROGRESS_EVERY * PROGRESS_EVERY if steps else 0)

    t = np.arange(N1) * dt
    q_hist = out_q.transpose(1, 0, 2)
    x_hist = out_x.transpose(1, 0, 2)
    ref_hist = out_ref.transpose(1, 0, 2)
    lam_hist = (lam_grid[:, ::2] if lam_grid is not None else np.zeros((B, N1, 6)))
    return SimulationResult(t, q_hist.copy(), out_u.transpose(1, 0, 2).copy(), x_hist.copy(),
                            ref_hist.copy(), x_hist - ref_hist, np.asarray(lam_hist, float).copy(),
                            vel_hits, pos_hits, demand, wall, integrator, dt)


def simulate_scalar(kernel: Callable[..., Sequence[float]], n: int, ctrl: ControllerParams,
                    reference: Reference, q0: np.ndarray, dt: float, limits: Limits,
                    disturbance: np.ndarray | None = None, integrator: str = "rk4",
                    kin_offset: int = 16,
                    progress: Callable[[int], None] | None = None) -> SimulationResult:
    """One run on the scalar fast path (:mod:`cgavs.control.scalar`); same maths and result
    as :func:`simulate` with ``B = 1``.

    ``kernel(q_1, ..., q_n)`` returns a flat sequence with ``p`` (3), ``d`` (3) and the
    row-major 6 x n ``J`` from index ``kin_offset`` on (the layout of
    ``cgavs.robot.kernel``'s scalar kernels: 16 after ``T``, 0 with ``transform=False``);
    ``disturbance`` ``None`` or (2N + 1, 6).
    """
    from cgavs.control.scalar import compile_step, generate_step_source

    if integrator not in INTEGRATORS:
        raise ValueError(f"unknown integrator {integrator!r}")
    if ctrl.manipulability_threshold > 0:
        raise ValueError("the scalar path has constant damping; use simulate()")
    q_lo, q_hi, qd = limits.q_lower, limits.q_upper, limits.qd_max
    pos_lim = limits.position and bool(np.any(np.isfinite(q_lo) | np.isfinite(q_hi)))
    use_dist = disturbance is not None and bool(np.any(disturbance != 0))
    step = compile_step(generate_step_source(n, ctrl, q_lo, q_hi, qd, pos_lim, limits.velocity,
                                             use_dist, kin_offset))
    m = len(ctrl.rows)
    sta = ctrl.law == "super_twisting"
    ref_x = reference.x.tolist()
    ref_xd = reference.xdot.tolist()
    lam = disturbance.tolist() if use_dist else [[0.0] * 6] * len(ref_x)
    steps = (len(ref_x) - 1) // 2
    q = np.asarray(q0, float).reshape(n)
    if pos_lim:
        q = np.clip(q, q_lo, q_hi)
    y = q.tolist() + ([0.0] * m if sta else [])
    lo, hi = q_lo.tolist(), q_hi.tolist()
    rec_q, rec_u, rec_x, rec_r = [], [], [], []
    vel_hits = np.zeros(n, dtype=np.int64)
    pos_hits = np.zeros(n, dtype=np.int64)
    hv_counts = [0] * n
    hp_counts = [0] * n
    demand = 0.0
    h2, h6 = dt / 2, dt / 6
    po = kin_offset

    def deriv(i: int, yy: list, record: bool) -> list:
        nonlocal demand
        o = kernel(*yy[:n])
        qd_, wd, u, xr_eff, hv, hp, dm = step(o, yy, ref_x[i], ref_xd[i], lam[i])
        if record:
            rec_q.append(yy[:n])
            rec_u.append(u)
            rec_x.append(o[po:po + 6])
            rec_r.append(xr_eff)
            if dm > demand:
                demand = dm
            if isinstance(hv, list):
                for j in hv:
                    hv_counts[j] += 1
            elif hv >= 0:
                hv_counts[hv] += 1
            for j in hp:
                hp_counts[j] += 1
        return qd_ + wd if sta else qd_

    t0 = time.perf_counter()
    euler = integrator == "euler"
    try:
        for k in range(steps):
            if progress is not None and k and k % PROGRESS_EVERY == 0:
                progress(PROGRESS_EVERY)
            i = 2 * k
            k1 = deriv(i, y, True)
            if euler:
                y = [a + dt * b for a, b in zip(y, k1, strict=True)]
            else:
                k2 = deriv(i + 1, [a + h2 * b for a, b in zip(y, k1, strict=True)], False)
                k3 = deriv(i + 1, [a + h2 * b for a, b in zip(y, k2, strict=True)], False)
                k4 = deriv(i + 2, [a + dt * b for a, b in zip(y, k3, strict=True)], False)
                y = [a + h6 * (b1 + 2.0 * (b2 + b3) + b4)
                     for a, b1, b2, b3, b4 in zip(y, k1, k2, k3, k4, strict=True)]
            if pos_lim:
                for j in range(n):
                    if y[j] < lo[j]:
                        y[j] = lo[j]
                        hp_counts[j] += 1
                    elif y[j] > hi[j]:
                        y[j] = hi[j]
                        hp_counts[j] += 1
        deriv(2 * steps, y, True)
    except (ZeroDivisionError, ValueError, OverflowError) as exc:  # 1/r, sqrt(<0) on floats
        raise NonFiniteControlError(
            f"the control became non-finite near t = {max(len(rec_u) - 1, 0) * dt:.6g} s: {exc} "
            "(a singular task, e.g. a look-at point on the camera centre?)") from exc
    wall = time.perf_counter() - t0
    if progress is not None:
        progress(steps - (steps - 1) // PROGRESS_EVERY * PROGRESS_EVERY if steps else 0)
    vel_hits[:] = hv_counts
    pos_hits[:] = hp_counts
    t = np.arange(steps + 1) * dt
    Q = np.array(rec_q)[None]
    _first_non_finite(np.array(rec_u, dtype=float)[:, None], Q[0][:, None], dt)
    X = np.array(rec_x, dtype=float)[None]
    Rf = np.array(rec_r)[None]
    lam_hist = (disturbance[::2][None] if use_dist else np.zeros((1, steps + 1, 6)))
    return SimulationResult(t, Q, np.array(rec_u)[None], X, Rf, X - Rf,
                            np.asarray(lam_hist, float).copy(), vel_hits[None], pos_hits[None],
                            np.array([demand]), wall, integrator, dt)
