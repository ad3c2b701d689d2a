"""Speed of forward kinematics + pose Jacobian (Franka Panda, 7 joints).

    python bench/kinematics.py [--n 10000] [--steps 10000] [--repeat 5]

Measures, in one run on one core:
- cgavs (generated motor-chain kernels): one configuration per call, and batched over N;
  the control loop's ``PoseEvaluator`` at small batches (row by row on the float kernel up to
  ``SMALL_BATCH``, numpy rows above);
- a plain numpy 4x4-chain baseline (DH matrices multiplied joint by joint, geometric Jacobian
  from the frames' z axes), one per call and batched with stacked matmuls;
- pinocchio (``pin``), pygafro and roboticstoolbox-python on the same robot when installed
  (each checked against cgavs' pose first), one configuration per call;
- a 10,000-step resolved-rate loop ``q += dt J^+ K (x_ref - x)`` (the shape of the paper's
  controller) with each library's FK + Jacobian and the same numpy pseudo-inverse, and with a
  6x6 damped least-squares solve instead of the SVD pseudo-inverse.
Times are CPU times of this process (``time.process_time``), the best of ``--repeat`` runs,
because the machine is shared; ratios are against the numpy 4x4 baseline and against
pinocchio when present, measured in the same run.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cgavs.io.robot_model import load_model  # noqa: E402
from cgavs.robot import forward, pose_jacobian  # noqa: E402

PANDA_MDH = [(0.0, 0.333, 0.0), (0.0, 0.0, -np.pi / 2), (0.0, 0.316, np.pi / 2),
             (0.0825, 0.0, np.pi / 2), (-0.0825, 0.384, -np.pi / 2), (0.0, 0.0, np.pi / 2),
             (0.088, 0.0, np.pi / 2)]
FLANGE = 0.107


CLOCK = time.process_time  # CPU time of this process: less disturbed on a shared machine


def best(f, number: int, repeat: int) -> float:
    """Best CPU time per call (s) of ``f()`` over ``repeat`` batches of ``number`` calls."""
    times = []
    for _ in range(repeat):
        t0 = CLOCK()
        for _ in range(number):
            f()
        times.append((CLOCK() - t0) / number)
    return min(times)


# ---- numpy 4x4 baseline --------------------------------------------------------------------
def _craig(a, d, alpha, theta):
    ca, sa = np.cos(alpha), np.sin(alpha)
    ct, st = np.cos(theta), np.sin(theta)
    return np.array([[ct, -st, 0.0, a], [st * ca, ct * ca, -sa, -d * sa],
                     [st * sa, ct * sa, ca, d * ca], [0.0, 0.0, 0.0, 1.0]])


def np4x4_single(q):
    T = np.eye(4)
    z, o = [], []
    for (a, d, al), qi in zip(PANDA_MDH, q, strict=True):
        T = T @ _craig(a, d, al, qi)
        z.append(T[:3, 2])
        o.append(T[:3, 3])
    T = T @ _craig(0.0, FLANGE, 0.0, 0.0)
    p, dd = T[:3, 3], T[:3, 2]
    Z, O = np.array(z), np.array(o)
    J = np.vstack([np.cross(Z, p - O).T, np.cross(Z, dd).T])
    return T, J


def np4x4_batch(Q):
    N = Q.shape[0]
    T = np.broadcast_to(np.eye(4), (N, 4, 4))
    z, o = [], []
    for (a, d, al), qi in zip(PANDA_MDH, Q.T, strict=True):
        ca, sa = np.cos(al), np.sin(al)
        ct, st = np.cos(qi), np.sin(qi)
        A = np.zeros((N, 4, 4))
        A[:, 0, 0], A[:, 0, 1], A[:, 0, 3] = ct, -st, a
        A[:, 1, 0], A[:, 1, 1], A[:, 1, 2], A[:, 1, 3] = st * ca, ct * ca, -sa, -d * sa
        A[:, 2, 0], A[:, 2, 1], A[:, 2, 2], A[:, 2, 3] = st * sa, ct * sa, ca, d * ca
        A[:, 3, 3] = 1.0
        T = T @ A
        z.append(T[:, :3, 2])
        o.append(T[:, :3, 3])
    T = T @ _craig(0.0, FLANGE, 0.0, 0.0)
    p, dd = T[:, :3, 3], T[:, :3, 2]
    Z, O = np.stack(z, 1), np.stack(o, 1)
    Jp = np.cross(Z, p[:, None] - O)
    Jd = np.cross(Z, dd[:, None])
    return T, np.concatenate([Jp, Jd], axis=-1).transpose(0, 2, 1)


# ---- other libraries (optional) ------------------------------------------------------------
def make_pinocchio():
    import pinocchio as pin

    full_model = pin.buildModelFromUrdf(str(ROOT / "tests" / "data" / "robots" / "panda.urdf"))
    fingers = [full_model.getJointId(f"panda_finger_joint{i}") for i in (1, 2)]
    model = pin.buildReducedModel(full_model, fingers, pin.neutral(full_model))  # the arm only
    data = model.createData()
    fid = model.getFrameId("panda_link8")
    ref = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    assert model.nq == 7

    def full(q7):
        return np.asarray(q7, dtype=float)

    def fk_jac(q):
        J = pin.computeFrameJacobian(model, data, q, fid, ref)  # runs forward kinematics
        pin.updateFramePlacement(model, data, fid)
        M = data.oMf[fid]
        return M.translation, M.rotation[:, 2], J

    return "pinocchio " + pin.__version__, full, fk_jac


def make_pygafro():
    import pygafro

    robot = pygafro.FrankaEmikaRobot()

    def fk_jac(q):
        M = robot.getEEMotor(q)
        J = robot.getEEGeometricJacobian(q)
        return M, J

    # pygafro's built-in Panda ends at the hand's TCP, not at the flange: the same 7-joint work
    # plus a fixed offset, so its timing compares; its pose is not checked against cgavs.
    return "pygafro (own Panda model, hand TCP)", (lambda q7: np.asarray(q7, float)), fk_jac


def make_rtb():
    import roboticstoolbox as rtb

    robot = rtb.models.DH.Panda()
    robot.tool = np.eye(4)  # the flange, as in cgavs' model (the DH Panda adds a hand offset)

    def fk_jac(q):
        return robot.fkine(q), robot.jacob0(q)

    q = np.array([0.1, -0.3, 0.2, -2.0, 0.1, 1.8, 0.5])  # same pose as cgavs' model
    model = load_model(ROOT / "configs" / "robots" / "panda.yaml")
    assert np.allclose(robot.fkine(q).A, forward(model, q).T)

    return "roboticstoolbox " + rtb.__version__, (lambda q7: np.asarray(q7, float)), fk_jac


# ---- control loop --------------------------------------------------------------------------
def loop_cgavs(model, q0, steps, dt, solve):
    q = q0.copy()
    for k in range(steps):
        t = k * dt
        pj = pose_jacobian(model, q)
        x = np.concatenate([pj.p, pj.d])
        xr = np.array([-0.3 + 0.1 * np.cos(2 * t), 0.15, 0.25, 0.0, -1.0, 0.0])
        q = q + dt * solve(pj.J, 7.5 * np.tanh(10.0 * (xr - x)))
    return q


def loop_generic(fk_jac_pd, q0, steps, dt, solve):
    q = q0.copy()
    for k in range(steps):
        t = k * dt
        p, d, J = fk_jac_pd(q)
        x = np.concatenate([p, d])
        xr = np.array([-0.3 + 0.1 * np.cos(2 * t), 0.15, 0.25, 0.0, -1.0, 0.0])
        q = q + dt * solve(J, 7.5 * np.tanh(10.0 * (xr - x)))
    return q


def pinv_solve(J, e):
    return np.linalg.pinv(J) @ e


def dls_solve(J, e, lam2=1e-6):
    return J.T @ np.linalg.solve(J @ J.T + lam2 * np.eye(6), e)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=10_000, help="batch size")
    ap.add_argument("--steps", type=int, default=10_000, help="control-loop steps")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    model = load_model(ROOT / "configs" / "robots" / "panda.yaml")
    rng = np.random.default_rng(0)
    Q = rng.uniform(model.q_lower, model.q_upper, (args.n, 7))
    q = Q[0]
    r = args.repeat

    # correctness of the baseline before timing it
    T, J = np4x4_single(q)
    pj = pose_jacobian(model, q)
    assert np.allclose(T, pj.T) and np.allclose(J, pj.J)
    Tb, Jb = np4x4_batch(Q[:50])
    assert np.allclose(Tb, pose_jacobian(model, Q[:50]).T)
    assert np.allclose(Jb, pose_jacobian(model, Q[:50]).J)

    rows: list[tuple[str, float, float]] = []  # (label, s per config, baseline s per config)
    print(f"Franka Panda, 7 joints; single calls and batches of {args.n}; best of {r} "
          "(CPU time)")
    forward(model, q), pose_jacobian(model, q), pose_jacobian(model, Q)  # warm the caches
    s_fk = best(lambda: forward(model, q), 2000, r)
    s_fkj = best(lambda: pose_jacobian(model, q), 2000, r)
    b_fk = best(lambda: forward(model, Q), 3, r) / args.n
    b_fkj = best(lambda: pose_jacobian(model, Q), 3, r) / args.n
    n_single = best(lambda: np4x4_single(q), 500, r)
    n_batch = best(lambda: np4x4_batch(Q), 2, r) / args.n
    print(f"  cgavs forward, single            {s_fk * 1e6:9.2f} us/call")
    print(f"  cgavs forward + Jacobian, single {s_fkj * 1e6:9.2f} us/call"
          f"   numpy 4x4 chain {n_single * 1e6:8.2f} us/call  (cgavs {n_single / s_fkj:5.1f}x "
          "faster)")
    from cgavs.robot.kinematics import evaluate

    m_single = best(lambda: evaluate(model, q, True, form="motor"), 2000, r)
    m_batch = best(lambda: evaluate(model, Q, True, form="motor"), 3, r) / args.n
    print(f"  (8-coefficient motor kernel: {m_single * 1e6:.2f} us/call single, "
          f"{1 / m_batch / 1e6:.2f} M configs/s batched; the default holds motors as R, t)")
    print(f"  cgavs forward, batched           {1 / b_fk / 1e6:9.2f} M configs/s")
    print(f"  cgavs forward + Jacobian, batch  {1 / b_fkj / 1e6:9.2f} M configs/s"
          f"   numpy 4x4 chain {1 / n_batch / 1e6:8.3f} M configs/s  (cgavs "
          f"{n_batch / b_fkj:5.1f}x faster)")
    rows.append(("cgavs", s_fkj, n_single))
    from cgavs.robot.evaluator import SMALL_BATCH, PoseEvaluator

    small = []
    for B in (1, 8, SMALL_BATCH, SMALL_BATCH + 1, 64):
        ev = PoseEvaluator(model, B)
        QB = Q[:B]
        small.append(f"B={B} {best(lambda ev=ev, QB=QB: ev(QB), max(20, 2000 // B), r) * 1e6:.0f}")
    print("  control loop's PoseEvaluator (p, d, J; float kernel row by row up to "
          f"B = {SMALL_BATCH}), us/call: " + ", ".join(small))

    others = {}
    for make in (make_pinocchio, make_pygafro, make_rtb):
        try:
            name, full, fk_jac = make()
        except Exception as exc:  # noqa: BLE001 - optional library missing or broken
            print(f"  ({make.__name__[5:]} not available: {type(exc).__name__}: {exc})")
            continue
        qq = full(q)
        fk_jac(qq)
        t = best(lambda qq=qq, f=fk_jac: f(qq), 2000, r)
        others[name] = (full, fk_jac, t)
        print(f"  {name}: {t * 1e6:.2f} us/call (FK + Jacobian, single); time ratio "
              f"cgavs/{name.split()[0]}: single {s_fkj / t:.2f}, batched {b_fkj / t:.4f}")

    # pinocchio's pose must be cgavs' pose (the same URDF chain)
    pin_pd = None
    for name, (full, fk_jac, _) in others.items():
        if name.startswith("pinocchio"):
            p, d, Jpin = fk_jac(full(q))
            assert np.allclose(p, pj.p) and np.allclose(d, pj.d)
            assert np.allclose(Jpin[:3], pj.J[:3])

            def pin_pd(qv, full=full, fk_jac=fk_jac):
                p, d, Jg = fk_jac(full(qv))
                # direction rate from the angular rows: dd/dq = w x d = -[d]x w
                S = np.array([[0.0, d[2], -d[1]], [-d[2], 0.0, d[0]], [d[1], -d[0], 0.0]])
                return p, d, np.vstack([Jg[:3], S @ Jg[3:]])

    steps, dt = args.steps, 1e-3
    q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
    print(f"resolved-rate loop, {steps} steps (FK + Jacobian + solve + update per step):")
    for label, solve in (("numpy pinv", pinv_solve), ("6x6 DLS solve", dls_solve)):
        tc = best(lambda s=solve: loop_cgavs(model, q0, steps, dt, s), 1, max(1, r // 2))
        line = f"  {label:14s} cgavs {tc:7.3f} s"
        if pin_pd is not None:
            tp = best(lambda s=solve: loop_generic(pin_pd, q0, steps, dt, s), 1, max(1, r // 2))
            qa = loop_cgavs(model, q0, 200, dt, solve)
            qb = loop_generic(pin_pd, q0, 200, dt, solve)
            assert np.allclose(qa, qb, atol=1e-9)
            line += f"   pinocchio {tp:7.3f} s   (cgavs / pinocchio = {tc / tp:5.2f})"
        print(line)


if __name__ == "__main__":
    main()
