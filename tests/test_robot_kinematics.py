"""Kinematics of the shipped models against independent truth: a plain DH 4x4-matrix chain
written here, and central finite differences."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cgavs.io.robot_model import load_model
from cgavs.robot import forward, joint_lines, pose_jacobian

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "configs" / "robots"

# Franka's published modified-DH table (a_{i-1}, d_i, alpha_{i-1}), typed in independently.
PANDA_MDH = [(0.0, 0.333, 0.0), (0.0, 0.0, -np.pi / 2), (0.0, 0.316, np.pi / 2),
             (0.0825, 0.0, np.pi / 2), (-0.0825, 0.384, -np.pi / 2), (0.0, 0.0, np.pi / 2),
             (0.088, 0.0, np.pi / 2)]
FLANGE_D = 0.107


def _craig(a: float, d: float, alpha: float, theta: float) -> np.ndarray:
    """Craig's modified DH link Rx(alpha) Tx(a) Rz(theta) Tz(d), written out as one matrix."""
    ca, sa, ct, st = np.cos(alpha), np.sin(alpha), np.cos(theta), np.sin(theta)
    return np.array([[ct, -st, 0.0, a],
                     [st * ca, ct * ca, -sa, -d * sa],
                     [st * sa, ct * sa, ca, d * ca],
                     [0.0, 0.0, 0.0, 1.0]])


def panda_dh_fk(q: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    for (a, d, alpha), qi in zip(PANDA_MDH, q, strict=True):
        T = T @ _craig(a, d, alpha, qi)
    return T @ _craig(0.0, FLANGE_D, 0.0, 0.0)


@pytest.fixture(scope="module")
def panda():
    return load_model(MODELS / "panda.yaml")


def _random_q(model, rng, size):
    lo = np.where(np.isfinite(model.q_lower), model.q_lower, -np.pi)
    hi = np.where(np.isfinite(model.q_upper), model.q_upper, np.pi)
    return rng.uniform(lo, hi, size=(size, model.n))


def test_panda_matches_independent_dh(panda):
    rng = np.random.default_rng(0)
    qs = _random_q(panda, rng, 200)
    want = np.array([panda_dh_fk(q) for q in qs])
    batch = forward(panda, qs)
    assert np.abs(batch.T - want).max() < 1e-9
    assert np.abs(batch.p - want[:, :3, 3]).max() < 1e-9
    assert np.abs(batch.d - want[:, :3, 2]).max() < 1e-9
    for q, w in zip(qs[:20], want[:20], strict=True):  # the single-configuration path
        one = forward(panda, q)
        assert np.abs(one.T - w).max() < 1e-9


def _fd_jacobian(model, q, h=1e-6):
    cols = []
    for j in range(model.n):
        dq = np.zeros(model.n)
        dq[j] = h
        a, b = forward(model, q + dq), forward(model, q - dq)
        cols.append(np.concatenate([a.p - b.p, a.d - b.d]) / (2 * h))
    return np.array(cols).T


@pytest.mark.parametrize("name", ["panda", "arm7", "ptu"])
def test_pose_jacobian_matches_finite_differences(name):
    model = load_model(MODELS / f"{name}.yaml")
    rng = np.random.default_rng(1)
    qs = _random_q(model, rng, 25)
    batch = pose_jacobian(model, qs)
    for i, q in enumerate(qs):
        fd = _fd_jacobian(model, q)
        one = pose_jacobian(model, q)
        assert np.abs(one.J - fd).max() < 1e-6
        assert np.abs(batch.J[i] - one.J).max() < 1e-12
        assert np.allclose(batch.p[i], one.p) and np.allclose(batch.T[i], one.T)


def test_batch_shapes_and_transform_consistency(panda):
    rng = np.random.default_rng(2)
    q = _random_q(panda, rng, 12).reshape(3, 4, 7)
    pj = pose_jacobian(panda, q)
    assert pj.p.shape == (3, 4, 3) and pj.d.shape == (3, 4, 3)
    assert pj.J.shape == (3, 4, 6, 7) and pj.T.shape == (3, 4, 4, 4)
    R = pj.T[..., :3, :3]
    assert np.allclose(R @ np.swapaxes(R, -1, -2), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(R), 1.0)
    assert np.allclose(pj.T[..., :3, 3], pj.p) and np.allclose(pj.T[..., :3, 2], pj.d)
    assert np.allclose(np.linalg.norm(pj.d, axis=-1), 1.0)
    assert np.allclose(pj.x, np.concatenate([pj.p, pj.d], axis=-1))


def test_joint_lines_follow_the_chain(panda):
    """L'_j (eq. 20) is the z axis of the DH frame that joint j turns about."""
    rng = np.random.default_rng(3)
    q = _random_q(panda, rng, 1)[0]
    lines = joint_lines(panda, q)
    T = np.eye(4)
    for j, (a, d, alpha) in enumerate(PANDA_MDH):
        axis_frame = T @ _craig(a, 0.0, alpha, 0.0)
        n = axis_frame[:3, 2]
        assert np.allclose(lines.direction[j], n, atol=1e-12)
        # the point lies on the axis through the frame origin
        assert np.allclose(np.cross(lines.point[j] - axis_frame[:3, 3], n), 0.0, atol=1e-12)
        T = T @ _craig(a, d, alpha, q[j])


def test_wrong_q_shape_raises(panda):
    with pytest.raises(ValueError):
        forward(panda, np.zeros(6))


@pytest.mark.parametrize("name", ["panda", "arm7", "ptu"])
def test_motor_and_rt_kernels_agree(name):
    """The 8-coefficient motor kernel and the (R, t) kernel evaluate the same chain."""
    from cgavs.robot.kinematics import evaluate

    model = load_model(MODELS / f"{name}.yaml")
    qs = _random_q(model, np.random.default_rng(7), 30)
    for q in (qs, qs[0]):
        a = evaluate(model, q, jacobian=True, lines=True, form="motor")
        b = evaluate(model, q, jacobian=True, lines=True, form="rt")
        assert np.abs(a - b).max() < 1e-12
