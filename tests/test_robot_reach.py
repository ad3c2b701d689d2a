"""The paper's Section VI reference (eq. 43) is reachable by the shipped arm7 within its limits,
and the IK solver recovers configurations whose pose it is given."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cgavs.io.robot_model import load_model
from cgavs.robot import forward
from cgavs.robot.ik import solve_pose

ROOT = Path(__file__).resolve().parents[1]


def eq43_positions(n: int = 25) -> np.ndarray:
    t = np.linspace(0.0, np.pi, n)  # one period of cos(2t)
    return np.stack([-0.3 + 0.1 * np.cos(2 * t), np.full(n, 0.15), np.full(n, 0.25)], axis=-1)


@pytest.mark.parametrize("dy", [1.0, -1.0])
def test_arm7_reaches_eq43_with_margin(dy):
    model = load_model(ROOT / "configs" / "robots" / "arm7.yaml")
    p = eq43_positions()
    res = solve_pose(model, p, [0.0, dy, 0.0], seeds=6, iterations=150, margin=0.3)
    assert res.converged.all()
    pose = forward(model, res.q)  # independent check of the solver's claim
    assert np.abs(pose.p - p).max() < 1e-6
    assert np.abs(pose.d - [0.0, dy, 0.0]).max() < 1e-6
    assert np.all(res.q >= model.q_lower + 0.3 - 1e-12)
    assert np.all(res.q <= model.q_upper - 0.3 + 1e-12)


def test_ik_recovers_random_reachable_poses():
    model = load_model(ROOT / "configs" / "robots" / "panda.yaml")
    rng = np.random.default_rng(5)
    q_true = rng.uniform(model.q_lower + 0.2, model.q_upper - 0.2, (10, 7))
    pose = forward(model, q_true)
    res = solve_pose(model, pose.p, pose.d, seeds=4, iterations=200)
    assert res.converged.all()
    back = forward(model, res.q)
    assert np.abs(back.p - pose.p).max() < 1e-6 and np.abs(back.d - pose.d).max() < 1e-6


def test_ik_reports_unreachable():
    model = load_model(ROOT / "configs" / "robots" / "arm7.yaml")
    res = solve_pose(model, [[2.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]], seeds=2, iterations=50)
    assert not res.converged[0] and res.position_error[0] > 1.0
