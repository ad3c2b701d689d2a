"""The closed loop against closed-form solutions on a tiny analytic plant, and the two
implementations (batched numpy, generated scalar code) against each other.

Plant: three prismatic joints along x, y, z (J = [I; 0], so xdot = u + lambda exactly);
controlled rows: position. Closed forms for a constant reference s(0) = s0:
  tanh:          sinh(eps s(t)) = sinh(eps s0) exp(-K eps t);  with lambda: s -> atanh(lambda/K)/eps
  proportional:  s(t) = s0 exp(-K t);                          with lambda: s -> lambda / K
  sign:          |s_i| reaches 0 at t = |s0_i| / K, then stays within K dt
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cgavs.control import (
    Chain,
    ChainEvaluator,
    ControllerParams,
    Limits,
    Reference,
    paper_reference,
    simulate,
    time_grid,
)
from cgavs.control.loop import simulate_scalar

CONFIGS = Path(__file__).resolve().parent.parent / "configs"


def cartesian(qd_max=np.inf, q_upper=np.inf) -> Chain:
    return Chain.create([False] * 3, np.zeros((3, 3)), np.eye(3), [0.1, 0.2, 0.3], [0, 0, 1],
                        q_lower=np.full(3, -np.inf), q_upper=np.broadcast_to(q_upper, 3),
                        qd_max=np.broadcast_to(qd_max, 3))


def constant_reference(duration: float, dt: float, x: np.ndarray) -> Reference:
    t = time_grid(duration, dt)
    return Reference(t, np.broadcast_to(x, (t.size, 6)).copy(), np.zeros((t.size, 6)))


X_REF = np.array([0.15, 0.17, 0.36, 0, 0, 1])   # s0 = [-0.05, 0.03, -0.06]


def run_cart(law: str, duration=1.0, dt=1e-3, lam=None, integrator="rk4", chain=None,
             velocity="scale", **kw):
    chain = chain or cartesian()
    ref = constant_reference(duration, dt, X_REF)
    ctrl = ControllerParams(law=law, task="position", damping=1e-9, **kw)
    dist = None if lam is None else np.broadcast_to(lam, (1, ref.t.size, 6)).copy()
    lim = Limits(chain.q_lower, chain.q_upper, chain.qd_max, True, velocity)
    return simulate(ChainEvaluator(chain, 1), 3, [ctrl], ref, np.zeros((1, 3)), dt, lim, dist,
                    integrator)


def test_tanh_matches_closed_form():
    K, eps = 2.0, 20.0
    res = run_cart("tanh", K=K, epsilon=eps)
    s0 = np.array([-0.05, 0.03, -0.06])
    expect = np.arcsinh(np.sinh(eps * s0) * np.exp(-K * eps * res.t[:, None])) / eps
    np.testing.assert_allclose(res.s[0, :, :3], expect, atol=1e-9)


def test_proportional_matches_closed_form_and_disturbance_offset():
    res = run_cart("proportional", K=3.0, dt=4e-3)
    s0 = np.array([-0.05, 0.03, -0.06])
    np.testing.assert_allclose(res.s[0, :, :3], s0 * np.exp(-3.0 * res.t[:, None]), atol=1e-10)
    lam = np.array([0.1, -0.2, 0.05, 0, 0, 0])
    res = run_cart("proportional", K=3.0, lam=lam, duration=6.0, dt=1e-2)
    np.testing.assert_allclose(res.s[0, -1, :3], lam[:3] / 3.0, atol=1e-6)


def test_tanh_disturbance_boundary_layer():
    lam = np.array([0.3, -0.5, 0.2, 0, 0, 0])
    K, eps = 1.0, 40.0
    res = run_cart("tanh", K=K, epsilon=eps, lam=lam, duration=1.0, dt=2e-3)
    np.testing.assert_allclose(res.s[0, -1, :3], np.arctanh(lam[:3] / K) / eps, atol=1e-9)


def test_sign_reaches_in_finite_time_then_chatters():
    K, dt = 0.5, 1e-3
    res = run_cart("sign", K=K, dt=dt, duration=0.3, integrator="euler")
    s0 = np.abs([-0.05, 0.03, -0.06])
    reach = s0 / K                                             # 0.1, 0.06, 0.12 s
    for i in range(3):
        before = res.t < reach[i] - 2 * dt
        np.testing.assert_allclose(np.abs(res.s[0, before, i]), s0[i] - K * res.t[before],
                                   atol=1e-9)
        after = res.t > reach[i] + 2 * dt
        assert np.abs(res.s[0, after, i]).max() <= K * dt + 1e-12
        # it chatters: the control flips sign nearly every sample once on the surface
        flips = np.mean(np.diff(np.sign(res.u[0, after, i])) != 0)
        assert flips > 0.9


def test_super_twisting_rejects_constant_disturbance():
    lam = np.array([0.2, -0.1, 0.15, 0, 0, 0])
    sta = run_cart("super_twisting", lam=lam, duration=3.0, dt=5e-3, sta_k1=1.5, sta_k2=1.0)
    prop = run_cart("proportional", K=1.0, lam=lam, duration=3.0, dt=5e-3)
    assert np.abs(sta.s[0, -100:, :3]).max() < 1e-4
    assert np.abs(prop.s[0, -1, :3]).min() > 0.09


def test_velocity_scaling_keeps_the_commanded_direction():
    """``scale`` divides u by one factor: the resolved-rate (proportional) law still moves on
    the straight line to the reference and ``u`` stays parallel to the law's command;
    ``clip`` bends the path."""
    slow = cartesian(qd_max=0.02)
    res = run_cart("proportional", K=7.5, chain=slow, duration=3.0, dt=5e-3)
    s = res.s[0, :, :3]
    s0 = s[0] / np.linalg.norm(s[0])
    assert np.linalg.norm(np.cross(s, s0), axis=1).max() < 1e-12
    assert np.abs(res.u[0]).max() <= 0.02 + 1e-12
    assert res.velocity_hits[0].sum() > 200
    assert res.demand_ratio[0] == pytest.approx(7.5 * 0.06 / 0.02, rel=1e-9)
    sm = run_cart("tanh", K=7.5, epsilon=50.0, chain=slow, duration=1.0, dt=5e-3)
    cmd = -np.tanh(50.0 * sm.s[0, :, :3])
    assert np.linalg.norm(np.cross(sm.u[0], cmd), axis=1).max() < 1e-12
    clip = run_cart("proportional", K=7.5, chain=slow, duration=3.0, dt=5e-3, velocity="clip")
    s = clip.s[0, :, :3]
    assert np.linalg.norm(np.cross(s, s0), axis=1).max() > 1e-3


def test_position_limit_stops_the_joint_and_counts():
    res = run_cart("tanh", K=1.0, epsilon=50.0, chain=cartesian(q_upper=[0.02, 1, 1]),
                   duration=1.0, dt=2e-3)
    q = res.q[0]
    assert q[:, 0].max() <= 0.02 + 1e-15
    assert q[-1, 0] == pytest.approx(0.02)
    assert res.position_hits[0, 0] > 100 and res.position_hits[0, 1:].sum() == 0
    np.testing.assert_allclose(res.s[0, -1, 1:3], 0, atol=1e-6)  # the others still converge


ARM_Q0 = np.array([1.0, -1.3, 1.0, 1.7, 0.8, 0.6, 0.0])


def arm7():
    from cgavs.io.robot_model import load_model

    model = load_model(CONFIGS / "robots" / "arm7.yaml")
    return model, Chain.from_model(model)


@pytest.mark.parametrize("law,kw", [("tanh", {}), ("sign", {}), ("proportional", {"K": 5.0}),
                                    ("super_twisting", {}), ("tanh", {"feedforward": True}),
                                    ("tanh", {"nullspace_gain": 2.0}), ("tanh", {"task": "position"}),
                                    ("tanh", {"task": "look_at", "feedforward": True})])
def test_scalar_path_equals_batched_path(law, kw):
    from cgavs.robot.kernel import get_kernel

    model, chain = arm7()
    ref = paper_reference(time_grid(0.3, 1e-3))
    ctrl = ControllerParams(law=law, **kw)
    lim = Limits(chain.q_lower, chain.q_upper, chain.qd_max)
    lam = np.zeros((1, ref.t.size, 6))
    lam[0, :, 0] = 0.1 * np.sin(7 * ref.t)
    lam[0, :, 4] = 0.05
    a = simulate(ChainEvaluator(chain, 1), 7, [ctrl], ref, ARM_Q0[None], 1e-3, lim, lam)
    b = simulate_scalar(get_kernel(model, True).scalar, 7, ctrl, ref, ARM_Q0, 1e-3, lim, lam[0])
    atol = 1e-6 if law == "sign" else 1e-9      # sign(s): ties at s ~ 1e-16 may differ
    np.testing.assert_allclose(a.q, b.q, atol=atol)
    np.testing.assert_allclose(a.x, b.x, atol=atol)
    np.testing.assert_array_equal(a.velocity_hits, b.velocity_hits)
    np.testing.assert_array_equal(a.position_hits, b.position_hits)


def test_batch_equals_separate_runs():
    _, chain = arm7()
    ref = paper_reference(time_grid(0.2, 1e-3))
    lim = Limits(chain.q_lower, chain.q_upper, chain.qd_max)
    ctrls = [ControllerParams(epsilon=e, K=k) for e, k in ((10, 7.5), (50, 3.0), (200, 7.5))]
    q0 = np.stack([ARM_Q0, ARM_Q0 + 0.05, ARM_Q0 - 0.05])
    batch = simulate(ChainEvaluator(chain, 3), 7, ctrls, ref, q0, 1e-3, lim)
    for b in range(3):
        one = simulate(ChainEvaluator(chain, 1), 7, [ctrls[b]], ref, q0[b:b + 1], 1e-3, lim)
        np.testing.assert_allclose(batch.q[b], one.q[0], atol=1e-12)


def test_unoriented_follows_the_nearer_sign():
    from cgavs.io.robot_model import load_model

    model = load_model(CONFIGS / "robots" / "ptu.yaml")
    chain = Chain.from_model(model)
    dref = np.array([-0.5, np.sqrt(0.75), 0.0])                 # 120 deg from the start
    ref = constant_reference(1.0, 2e-3, np.r_[0, 0, 0, dref])
    lim = Limits(chain.q_lower, chain.q_upper, chain.qd_max)
    pans = {}
    for oriented in (False, True):
        ctrl = ControllerParams(task="direction", oriented=oriented)
        res = simulate(ChainEvaluator(chain, 1), 2, [ctrl], ref, np.zeros((1, 2)), 2e-3, lim)
        pans[oriented] = res.q[0, -1]
    # optical axis at (pan, 0) is (cos pan, sin pan, 0)
    np.testing.assert_allclose(pans[False], [-np.pi / 3, 0], atol=1e-4)    # -d_ref
    np.testing.assert_allclose(pans[True], [2 * np.pi / 3, 0], atol=1e-4)  # +d_ref


def test_nullspace_term_keeps_task_and_improves_posture():
    _, chain = arm7()
    ref = paper_reference(time_grid(1.6, 2e-3))
    lim = Limits(chain.q_lower, chain.q_upper, chain.qd_max)
    ctrls = [ControllerParams(), ControllerParams(nullspace_gain=3.0, posture=np.zeros(7))]
    res = simulate(ChainEvaluator(chain, 2), 7, ctrls, ref, np.stack([ARM_Q0] * 2), 2e-3, lim)
    after = res.t >= 1.0
    for b in range(2):
        assert np.linalg.norm(res.s[b, after, :3], axis=1).max() < 1e-3
    assert np.linalg.norm(res.q[1, -1]) < np.linalg.norm(res.q[0, -1]) - 0.05


def test_look_at_puts_the_object_on_the_optical_axis():
    """PTU, task look_at: the end-effector line (the optical axis, through the camera centre
    p) must end passing through the reference point m: the line L_Vref of eq. (29)."""
    from cgavs.io.robot_model import load_model

    model = load_model(CONFIGS / "robots" / "ptu.yaml")
    chain = Chain.from_model(model)
    t = time_grid(1.5, 2e-3)
    m = np.stack([1.2 + 0 * t, 0.3 + 0.1 * np.sin(2 * t), 0.4 + 0 * t], -1)
    mdot = np.stack([0 * t, 0.2 * np.cos(2 * t), 0 * t], -1)
    ref = Reference(t, np.concatenate([m, np.tile([1.0, 0, 0], (t.size, 1))], -1),
                    np.concatenate([mdot, np.zeros((t.size, 3))], -1))
    lim = Limits(chain.q_lower, chain.q_upper, chain.qd_max)
    ctrl = ControllerParams(task="look_at", feedforward=True)
    res = simulate(ChainEvaluator(chain, 1), 2, [ctrl], ref, np.zeros((1, 2)), 2e-3, lim)
    p, d = res.x[0, :, :3], res.x[0, :, 3:]
    mm = m[::2]
    dist = np.linalg.norm(np.cross(mm - p, d), axis=1)     # distance of m from the line
    after = res.t >= 0.5
    assert dist[0] > 0.3 and dist[after].max() < 1e-4
    assert np.all(np.einsum("ij,ij->i", mm - p, d)[after] > 0)   # in front of the camera
