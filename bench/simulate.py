"""Speed of the closed loop: the paper's Section VI scenario (10 s at 1 kHz = 10,000 steps).

    python bench/simulate.py [--repeat 3] [--duration 10]

Everything in one run on one core (the machine is shared: compare the ratios, not the
absolute times; each figure is the best of ``--repeat``):

- ``cgavs simulate``'s loop on configs/paper_section6.yaml (arm7, tanh law, K = 7.5,
  eps = 50, speed/position limits): the scalar fast path (generated straight-line law +
  the robot package's generated FK/Jacobian kernel) with RK4 (default, 4 evaluations per
  step) and Euler (1 per step); the batched numpy path with B = 1, and with B = 8 runs in
  one batch (a ``--sweep``), per run;
- the same loop with pinocchio's FK + Jacobian swapped in for the kinematics (same law,
  limits and integrator code; pinocchio model built from arm7's joint lines and checked
  against cgavs' pose and Jacobian first);
- the issue's baseline shape, "pinocchio + numpy pinv": Euler, ``u = -pinv(J) K tanh(eps s)``,
  speed scaling, per step ``np.linalg.pinv`` (an SVD) — the loop measured at ~0.64 s;
- roboticstoolbox / pygafro: not wired to arm7's geometry here (bench/kinematics.py times
  their FK + Jacobian on the Panda); the script says whether they are installed.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cgavs.control import (  # noqa: E402
    ControllerParams,
    Limits,
    paper_reference,
    simulate,
    time_grid,
)
from cgavs.control.loop import simulate_scalar  # noqa: E402
from cgavs.io.robot_model import load_model  # noqa: E402
from cgavs.io.simulate_config import load_config  # noqa: E402
from cgavs.pipelines.simulate import scalar_kernel  # noqa: E402
from cgavs.robot import pose_jacobian  # noqa: E402
from cgavs.robot.evaluator import PoseEvaluator  # noqa: E402


def best(f, repeat: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = f()
        times.append(time.perf_counter() - t0)
    return min(times), out


def pinocchio_kernel(model):
    """FK + pose Jacobian of ``model`` (joint lines at q = 0) in pinocchio, as the flat
    ``p, d, J`` sequence the scalar loop reads (kin_offset = 0)."""
    import pinocchio as pin

    pm = pin.Model()
    parent, prev = 0, np.zeros(3)
    for j in model.joints:
        if j.type != "revolute":
            raise ValueError("revolute joints only")
        parent = pm.addJoint(parent, pin.JointModelRevoluteUnaligned(*j.direction),
                             pin.SE3(np.eye(3), np.asarray(j.point) - prev), j.name)
        prev = np.asarray(j.point, float)
    fid = pm.addFrame(pin.Frame("ee", parent, 0, pin.SE3(np.eye(3), model.ee_point - prev),
                                pin.FrameType.OP_FRAME))
    data = pm.createData()
    d0 = np.asarray(model.ee_direction, float)
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

    def kernel(*q):
        qv = np.array(q)
        J = pin.computeFrameJacobian(pm, data, qv, fid, lwa)
        pin.updateFramePlacement(pm, data, fid)
        M = data.oMf[fid]
        d = M.rotation @ d0
        Jd = np.cross(J[3:].T, d).T               # d' = omega x d
        return np.concatenate([M.translation, d, J[:3].ravel(), Jd.ravel()]).tolist()

    return "pinocchio " + pin.__version__, kernel


def pinv_baseline(kernel, n, q0, ref, dt, K, eps, qd_max):
    """The issue's loop: Euler, per-step SVD pseudo-inverse, speed scaling."""
    q = np.array(q0, float)
    xs = ref.x
    for k in range((len(xs) - 1) // 2):
        o = np.array(kernel(*q.tolist()))
        x, J = o[:6], o[6:].reshape(6, n)
        xr = xs[2 * k].copy()
        if x[3:] @ xr[3:] < 0:
            xr[3:] = -xr[3:]
        u = -np.linalg.pinv(J) @ (K * np.tanh(eps * (x - xr)))
        r = np.max(np.abs(u) / qd_max)
        if r > 1:
            u /= r
        q += dt * u
    return q


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--duration", type=float, default=10.0)
    args = ap.parse_args()
    r = args.repeat
    cfg = load_config(ROOT / "configs" / "paper_section6.yaml")
    model = load_model(cfg.robot_path)
    n = model.n
    dt = cfg.data["dt"]
    q0 = np.array(cfg.data["initial_q"])
    ref = paper_reference(time_grid(args.duration, dt))
    ctrl = ControllerParams(K=7.5, epsilon=cfg.data["controller"]["epsilon"])
    lim = Limits(model.q_lower, model.q_upper, model.qd_max)
    steps = int(round(args.duration / dt))
    kern = scalar_kernel(model)
    print(f"paper scenario: {model.name} ({n} joints), {steps} steps of {dt * 1e3:g} ms, "
          f"tanh law K = 7.5, eps = {ctrl.epsilon:g}; best of {r}")

    rows = {}
    for integ in ("rk4", "euler"):
        t, res = best(lambda i=integ: simulate_scalar(kern, n, ctrl, ref, q0, dt, lim, None, i,
                                                               kin_offset=0), r)
        rows[f"cgavs scalar path, {integ}"] = t
        if integ == "rk4":
            ref_q = res.q[0]
    t, res = best(lambda: simulate(PoseEvaluator(model, 1), n, [ctrl], ref, q0[None], dt, lim),
                  max(1, r - 1))
    rows["cgavs batched numpy path, rk4, B = 1"] = t
    assert np.allclose(res.q[0], ref_q, atol=1e-8)
    B = 8
    ctrls = [ControllerParams(epsilon=e) for e in np.linspace(20, 160, B)]
    t, _ = best(lambda: simulate(PoseEvaluator(model, B), n, ctrls, ref, np.tile(q0, (B, 1)),
                                 dt, lim), 1)
    rows[f"cgavs batched numpy path, rk4, B = {B} (per run)"] = t / B

    try:
        name, pk = pinocchio_kernel(model)
        qt = np.random.default_rng(0).uniform(-1, 1, n)
        o = np.array(pk(*qt))
        pj = pose_jacobian(model, qt)
        assert np.allclose(o[:3], pj.p) and np.allclose(o[3:6], pj.d)
        assert np.allclose(o[6:].reshape(6, n), pj.J)
        for integ in ("rk4", "euler"):
            t, res = best(lambda i=integ: simulate_scalar(pk, n, ctrl, ref, q0, dt, lim, None, i,
                                                          kin_offset=0), r)
            rows[f"same loop, {name} kinematics, {integ}"] = t
            if integ == "rk4":
                assert np.allclose(res.q[0], ref_q, atol=1e-8)
        t, _ = best(lambda: pinv_baseline(pk, n, q0, ref, dt, 7.5, ctrl.epsilon, model.qd_max), r)
        rows[f"{name} + numpy pinv, euler (issue's baseline)"] = t
    except ImportError as exc:
        print(f"  (pinocchio not available: {exc})")
    try:
        import pygafro  # noqa: F401

        print("  (pygafro installed but not wired to arm7's joint lines here; "
              "bench/kinematics.py times its FK + Jacobian on the Panda)")
    except ImportError:
        print("  (pygafro not available)")
    try:
        import roboticstoolbox  # noqa: F401

        print("  (roboticstoolbox installed but not wired to arm7 here; "
              "bench/kinematics.py times it on the Panda)")
    except ImportError:
        print("  (roboticstoolbox not available)")

    Q = np.random.default_rng(1).uniform(-1, 1, (10_000, n))
    for B in (1, 8, Q.shape[0]):
        ev = PoseEvaluator(model, B)
        t, _ = best(lambda ev=ev, B=B: [ev(Q[:B]) for _ in range(max(1, 1000 // B))], r)
        t /= max(1, 1000 // B)
        print(f"  the loop's FK + pose Jacobian (cgavs.robot PoseEvaluator), B = {B}: "
              f"{t * 1e6:.1f} us per call, {B / t / 1e6:.2f} M configurations/s")

    base = rows.get(next((k for k in rows if "pinv" in k), ""), None)
    print(f"{'loop':58s} {'wall (s)':>9s} {'us/step':>8s} {'vs pin+pinv':>11s}")
    for k, t in rows.items():
        ratio = f"{t / base:10.2f}x" if base else ""
        print(f"  {k:56s} {t:9.3f} {t / steps * 1e6:8.1f} {ratio}")


if __name__ == "__main__":
    main()
