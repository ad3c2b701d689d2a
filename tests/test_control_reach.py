"""Reachability runs on the robot package's IK iteration (cgavs.robot.ik.descend): one
implementation of damped Newton IK, checked here against forward kinematics."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cgavs.control import Chain, check_reachability, fk_jacobian, paper_reference, time_grid
from cgavs.io.robot_model import load_model
from cgavs.robot import forward, pose_jacobian
from cgavs.robot.ik import descend, solve_pose

CONFIGS = Path(__file__).resolve().parent.parent / "configs"
ARM_Q0 = np.array([1.0, -1.3, 1.0, 1.7, 0.8, 0.6, 0.0])


@pytest.mark.parametrize("prismatic", [False, True])
def test_chain_model_has_the_chain_kinematics_and_limits(prismatic):
    rng = np.random.default_rng(4)
    rev = np.ones(6, bool)
    if prismatic:
        rev[[1, 4]] = False
    chain = Chain.create(rev, rng.normal(size=(6, 3)), rng.normal(size=(6, 3)),
                         rng.normal(size=3), rng.normal(size=3), q_lower=-np.ones(6),
                         q_upper=np.full(6, 2.0), qd_max=np.full(6, 3.0))
    model = chain.model
    q = rng.uniform(-1, 2, (5, 6))
    p, d, J = fk_jacobian(chain, q)
    pj = pose_jacobian(model, q)
    np.testing.assert_allclose(pj.p, p, atol=1e-12)
    np.testing.assert_allclose(pj.d, d, atol=1e-12)
    np.testing.assert_allclose(pj.J, J, atol=1e-12)
    h = 1e-6  # the Jacobian is the derivative of the pose (central differences)
    for j in range(6):
        e = np.zeros(6)
        e[j] = h
        num = (forward(model, q + e).x - forward(model, q - e).x) / (2 * h)
        np.testing.assert_allclose(J[..., j], num, atol=1e-7)
    assert model.revolute.tolist() == rev.tolist()
    np.testing.assert_allclose([jt.direction for jt in model.joints], chain.axes, atol=1e-15)
    assert model.q_lower.tolist() == [-1.0] * 6 and model.qd_max.tolist() == [3.0] * 6


def test_reachability_from_model_or_chain_is_the_same():
    model = load_model(CONFIGS / "robots" / "arm7.yaml")
    ref = paper_reference(time_grid(10.0, 1e-2))
    a = check_reachability(model, ref, ARM_Q0, samples=21)
    b = check_reachability(Chain.from_model(model), ref, ARM_Q0, samples=21)
    assert a["reachable"] and a["max_position_residual_m"] < 1e-9
    for key in ("reachable_fraction", "max_position_residual_m", "max_direction_residual_deg",
                "min_limit_margin_fraction", "reference_speed_ratio_to_limits"):
        assert a[key] == pytest.approx(b[key], abs=1e-12)


def test_descend_subset_of_rows_reaches_a_position_within_limits():
    """Position rows only (3 x 7, m <= n) and direction rows only on the PTU (3 x 2, m > n):
    the targets are poses of known configurations; forward kinematics is the judge."""
    arm = load_model(CONFIGS / "robots" / "arm7.yaml")
    rng = np.random.default_rng(8)
    q_true = rng.uniform(arm.q_lower + 0.3, arm.q_upper - 0.3, (6, 7))
    target = forward(arm, q_true).p
    q = descend(arm, np.broadcast_to(ARM_Q0, (6, 7)).copy(),
                lambda p, d, J: (target - p, J[..., :3, :]), arm.q_lower, arm.q_upper,
                100, 0.01, 0.5)
    assert np.abs(forward(arm, q).p - target).max() < 1e-9
    assert arm.within_limits(q).all()
    ptu = load_model(CONFIGS / "robots" / "ptu.yaml")
    qp = rng.uniform(ptu.q_lower * 0.5, ptu.q_upper * 0.5, (4, 2))
    dt = forward(ptu, qp).d
    q = descend(ptu, np.zeros((4, 2)), lambda p, d, J: (dt - d, J[..., 3:, :]),
                ptu.q_lower, ptu.q_upper, 60, 0.01, 0.5)
    assert np.abs(forward(ptu, q).d - dt).max() < 1e-9


def test_solve_pose_still_agrees_with_forward():
    model = load_model(CONFIGS / "robots" / "panda.yaml")
    q_true = np.random.default_rng(2).uniform(model.q_lower + 0.2, model.q_upper - 0.2, (4, 7))
    pose = forward(model, q_true)
    res = solve_pose(model, pose.p, pose.d, seeds=4, iterations=200)
    assert res.converged.all()
    back = forward(model, res.q)
    assert np.abs(back.p - pose.p).max() < 1e-6 and np.abs(back.d - pose.d).max() < 1e-6
