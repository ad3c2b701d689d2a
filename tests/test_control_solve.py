"""The loop's linear algebra: numpy's public ``linalg.solve``/``det`` give the same closed
loop as the private gufuncs used for speed, and a non-finite control is an error, never a
trajectory of NaN."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import cgavs.control.laws as laws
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
from cgavs.control.loop import NonFiniteControlError, simulate_scalar
from cgavs.errors import GeometryError
from cgavs.io.robot_model import load_model
from cgavs.robot import forward
from cgavs.robot.kernel import get_kernel

CONFIGS = Path(__file__).resolve().parent.parent / "configs"
ARM_Q0 = np.array([1.0, -1.3, 1.0, 1.7, 0.8, 0.6, 0.0])


def _load(name):
    model = load_model(CONFIGS / "robots" / f"{name}.yaml")
    return model, Chain.from_model(model)


def _runs():
    """arm7 pose (m <= n, adaptive damping -> det, a disturbance -> 2 right-hand sides) and
    the PTU direction task (more rows than joints: the other DLS branch)."""
    model, chain = _load("arm7")
    ref = paper_reference(time_grid(0.1, 1e-3))
    lim = Limits(chain.q_lower, chain.q_upper, chain.qd_max)
    lam = np.zeros((2, ref.t.size, 6))
    lam[:, :, 1] = 0.05 * np.sin(9 * ref.t)
    ctrls = [ControllerParams(manipulability_threshold=0.05), ControllerParams(epsilon=20.0)]
    a = simulate(ChainEvaluator(chain, 2), 7, ctrls, ref, np.stack([ARM_Q0, ARM_Q0 + 0.1]),
                 1e-3, lim, lam)
    _, pchain = _load("ptu")
    t = time_grid(0.2, 2e-3)
    dref = np.array([0.6, 0.8, 0.0])
    pref = Reference(t, np.tile(np.r_[0, 0, 0, dref], (t.size, 1)), np.zeros((t.size, 6)))
    plim = Limits(pchain.q_lower, pchain.q_upper, pchain.qd_max)
    b = simulate(ChainEvaluator(pchain, 1), 2, [ControllerParams(task="direction")], pref,
                 np.zeros((1, 2)), 2e-3, plim)
    return a, b


def test_public_numpy_solve_gives_the_same_loop(monkeypatch):
    fast = _runs()
    calls = {"solve": 0, "det": 0}

    def solve(A, b):
        calls["solve"] += 1
        return np.linalg.solve(A, b)

    def det(A):
        calls["det"] += 1
        return np.linalg.det(A)

    monkeypatch.setattr(laws, "_solve", solve)
    monkeypatch.setattr(laws, "_det", det)
    public = _runs()
    assert calls["solve"] > 100 and calls["det"] > 100
    for f, p in zip(fast, public, strict=True):
        assert np.all(np.isfinite(p.q))
        np.testing.assert_allclose(p.q, f.q, rtol=0, atol=1e-12)
        np.testing.assert_allclose(p.u, f.u, rtol=0, atol=1e-10)
    assert np.abs(public[1].q[0, -1]).max() > 0.1       # the PTU did move


def _look_at_the_camera_centre():
    model, chain = _load("ptu")
    c = forward(model, np.zeros(2)).p                   # m on the camera centre: r = 0
    t = time_grid(0.05, 1e-3)
    ref = Reference(t, np.tile(np.r_[c, 1.0, 0, 0], (t.size, 1)), np.zeros((t.size, 6)))
    lim = Limits(chain.q_lower, chain.q_upper, chain.qd_max)
    return model, chain, ref, lim, ControllerParams(task="look_at")


def test_singular_look_at_is_an_error_batched():
    model, chain, ref, lim, ctrl = _look_at_the_camera_centre()
    with pytest.raises(NonFiniteControlError, match=r"non-finite at t = 0 s \(run 1 of 1\)"):
        simulate(ChainEvaluator(chain, 1), 2, [ctrl], ref, np.zeros((1, 2)), 1e-3, lim)


def test_singular_look_at_is_an_error_scalar():
    model, chain, ref, lim, ctrl = _look_at_the_camera_centre()
    with pytest.raises(NonFiniteControlError, match="non-finite near t = 0 s"):
        simulate_scalar(get_kernel(model, True).scalar, 2, ctrl, ref, np.zeros(2), 1e-3, lim)


@pytest.mark.parametrize("path", ["batched", "scalar"])
def test_nan_reference_is_an_error_not_a_nan_trajectory(path):
    model, chain = _load("arm7")
    ref = paper_reference(time_grid(0.05, 1e-3))
    ref.x[40:, 1] = np.nan                               # t = 20 ms on (half-step grid)
    lim = Limits(chain.q_lower, chain.q_upper, chain.qd_max)
    ctrl = ControllerParams()
    with pytest.raises(GeometryError, match="t = 0.02 s"):
        if path == "batched":
            simulate(ChainEvaluator(chain, 1), 7, [ctrl], ref, ARM_Q0[None], 1e-3, lim)
        else:
            simulate_scalar(get_kernel(model, True).scalar, 7, ctrl, ref, ARM_Q0, 1e-3, lim)
