"""Random serial chains (general and axis-aligned axes, revolute and prismatic) against an
independent product-of-exponentials implementation with 4x4 matrices written here. This
exercises the code generator's constant folding, term merging and in-place outputs on
structures that the shipped models do not have."""

from __future__ import annotations

import numpy as np
import pytest

from cgavs.robot import Joint, RobotModel, forward, joint_lines, pose_jacobian
from cgavs.robot import cga_kinematics as ck
from cgavs.robot.kinematics import evaluate


def _rodrigues(n, q):
    K = np.array([[0, -n[2], n[1]], [n[2], 0, -n[0]], [-n[1], n[0], 0]])
    return np.eye(3) + np.sin(q) * K + (1 - np.cos(q)) * K @ K


def _poe(model, q):
    """T(q) = prod_j exp(xi_j q_j) T(0), with 4x4 matrices (independent of the kernels)."""
    T = np.eye(4)
    for j, qj in zip(model.joints, q, strict=True):
        E = np.eye(4)
        if j.type == "revolute":
            R = _rodrigues(j.direction, qj)
            E[:3, :3] = R
            E[:3, 3] = j.point - R @ j.point
        else:
            E[:3, 3] = qj * j.direction
        T = T @ E
    T0 = np.eye(4)
    T0[:3, :3] = model.ee_rotation
    T0[:3, 3] = model.ee_point
    return T @ T0


def _random_model(rng, n):
    axes = [np.eye(3)[k] * s for k in range(3) for s in (1, -1)]
    joints = []
    for i in range(n):
        if rng.random() < 0.5:
            d = axes[rng.integers(6)]
            p = np.round(rng.normal(size=3), 1) * (rng.random(3) < 0.6)
        else:
            d = rng.normal(size=3)
            p = rng.normal(size=3)
        joints.append(Joint(f"j{i}", "prismatic" if rng.random() < 0.25 else "revolute", p, d))
    R0, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    R0 *= np.sign(np.linalg.det(R0))
    return RobotModel("random", tuple(joints), rng.normal(size=3), R0[:, 2], R0)


@pytest.mark.parametrize("seed", range(12))
def test_random_chain_matches_independent_poe_and_fd(seed):
    rng = np.random.default_rng(100 + seed)
    model = _random_model(rng, int(rng.integers(1, 9)))
    q = rng.uniform(-2, 2, (8, model.n))
    want = np.array([_poe(model, qi) for qi in q])
    batch = pose_jacobian(model, q)
    assert np.abs(batch.T - want).max() < 1e-10
    for i in range(3):
        one = pose_jacobian(model, q[i])
        assert np.abs(one.T - want[i]).max() < 1e-10
        h = 1e-6
        fd = np.zeros((6, model.n))
        for j in range(model.n):
            dq = np.zeros(model.n)
            dq[j] = h
            a, b = forward(model, q[i] + dq), forward(model, q[i] - dq)
            fd[:, j] = np.concatenate([a.p - b.p, a.d - b.d]) / (2 * h)
        assert np.abs(one.J - fd).max() < 1e-6
        assert np.abs(batch.J[i] - one.J).max() < 1e-12
    motor = evaluate(model, q, jacobian=True, lines=True, form="motor")
    assert np.abs(evaluate(model, q, jacobian=True, lines=True) - motor).max() < 1e-10
    assert np.abs(ck.pose_jacobian_cga(model, q) - batch.J).max() < 1e-10
    lines = joint_lines(model, q)
    assert np.allclose(np.linalg.norm(lines.direction, axis=-1), 1.0)


def test_empty_and_nested_batches():
    rng = np.random.default_rng(1)
    model = _random_model(rng, 4)
    empty = pose_jacobian(model, np.zeros((0, 4)))
    assert empty.J.shape == (0, 6, 4) and empty.T.shape == (0, 4, 4)
    q = rng.uniform(-1, 1, (2, 3, 4))
    pj = pose_jacobian(model, q)
    assert pj.J.shape == (2, 3, 6, 4)
    assert np.allclose(pj.T[1, 2], pose_jacobian(model, q[1, 2]).T)
    assert np.allclose(forward(model, list(q[0, 0])).p, pj.p[0, 0])
