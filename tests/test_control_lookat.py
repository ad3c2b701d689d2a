"""The look-at task Jacobian against central finite differences (PTU and arm7).

``s_d(q) = d(q) - (m - p(q)) / |m - p(q)|``: the pan-tilt unit's optical axis must pass through
the point ``m`` (eq. 29). The truth here is the finite-difference derivative of that error
through the robot's forward kinematics alone; both the batched controller's task Jacobian
(:func:`cgavs.control.laws.look_at_task`) and the scalar fast path's generated step (whose
output ``u`` is compared with the damped inverse of the finite-difference Jacobian) must match.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cgavs.control.laws import ControllerParams, look_at_task
from cgavs.control.scalar import compile_step, generate_step_source
from cgavs.io.robot_model import load_model
from cgavs.robot import forward, pose_jacobian
from cgavs.robot.kernel import get_kernel

ROOT = Path(__file__).resolve().parent.parent
ROBOTS = ["ptu", "arm7"]


def _model(name):
    return load_model(ROOT / "configs" / "robots" / f"{name}.yaml")


def _s_d(model, q, m):
    pose = forward(model, q)
    w = m - pose.p
    return pose.d - w / np.linalg.norm(w)


def _fd_jacobian(model, q, m, h=1e-6):
    cols = []
    for j in range(model.n):
        e = np.zeros(model.n)
        e[j] = h
        cols.append((_s_d(model, q + e, m) - _s_d(model, q - e, m)) / (2 * h))
    return np.stack(cols, -1)


def _cases(model, count=5, seed=7):
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(model.q_lower), model.q_lower, -np.pi)
    hi = np.where(np.isfinite(model.q_upper), model.q_upper, np.pi)
    for _ in range(count):
        q = rng.uniform(lo, hi) * 0.8
        p = forward(model, q).p
        v = rng.normal(size=3)
        m = p + rng.uniform(0.3, 2.0) * v / np.linalg.norm(v)   # anywhere, not on the axis
        yield q, m


@pytest.mark.parametrize("name", ROBOTS)
def test_batched_look_at_jacobian_is_the_derivative(name):
    model = _model(name)
    for q, m in _cases(model):
        pj = pose_jacobian(model, q[None])
        s, Jt, u, r, P = look_at_task(pj.p, pj.d, pj.J, m)
        np.testing.assert_allclose(s[0], _s_d(model, q, m), atol=1e-12)
        np.testing.assert_allclose(Jt[0], _fd_jacobian(model, q, m), atol=1e-7)


@pytest.mark.parametrize("name", ROBOTS)
def test_scalar_step_uses_the_derivative(name):
    """Proportional law, K = 1, no limits: ``u = -Jt^+ s_d`` with the damped inverse of the
    finite-difference Jacobian (m <= n: ``Jt^T (Jt Jt^T + mu^2)^-1``, else
    ``(Jt^T Jt + mu^2)^-1 Jt^T``)."""
    model = _model(name)
    n = model.n
    ctrl = ControllerParams(law="proportional", K=np.ones(6), task="look_at", damping=1e-3)
    inf = np.full(n, np.inf)
    step = compile_step(generate_step_source(n, ctrl, -inf, inf, inf, False, "off", False))
    kern = get_kernel(model, True).scalar
    mu2 = ctrl.damping ** 2
    for q, m in _cases(model, seed=11):
        o = kern(*q.tolist())
        u = np.asarray(step(o, q.tolist(), list(m) + [0.0, 0.0, 0.0], [0.0] * 6,
                            [0.0] * 6)[2])
        Jt = _fd_jacobian(model, q, m)
        s = _s_d(model, q, m)
        if n >= 3:
            expect = -Jt.T @ np.linalg.solve(Jt @ Jt.T + mu2 * np.eye(3), s)
        else:
            expect = -np.linalg.solve(Jt.T @ Jt + mu2 * np.eye(n), Jt.T @ s)
        np.testing.assert_allclose(u, expect, atol=1e-6 * max(1.0, np.abs(expect).max()))
