"""Reachability runs on the robot package's IK iteration (cgavs.robot.ik.descend): one
implementation of damped Newton IK, checked here against forward kinematics."""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from cgavs.cli import cli
from cgavs.control import Chain, check_reachability, fk_jacobian, paper_reference, time_grid
from cgavs.control.references import expression_reference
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


# --------------------------------------------------------------------------------------------
# the limit margin of joints without a finite, non-zero range (a locked or an unlimited joint)

#: The PTU's tilt limits (configs/robots/ptu.yaml: -31 to 47 deg) and a direction reference
#: that needs tilt = 0.2 rad at pan = 0 (a positive tilt turns the view down):
#: margin fraction min(0.2 - lo, hi - 0.2) / (hi - lo).
TILT_LO, TILT_HI = math.radians(-31), math.radians(47)
TILT_MARGIN = min(0.2 - TILT_LO, TILT_HI - 0.2) / (TILT_HI - TILT_LO)
DOWN_02 = ["cos(0.2)", "0", "-sin(0.2)"]


def _ptu_with_pan(tmp_path: Path, pan_limits: dict) -> Path:
    data = yaml.safe_load((CONFIGS / "robots" / "ptu.yaml").read_text())
    data["joints"][0]["limits"] = pan_limits
    path = tmp_path / "ptu_pan.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize("pan, at_limit", [
    ({"lower": 0, "upper": 0, "velocity": 300}, [1]),   # locked: always at its limits
    ({"velocity": 300}, []),                             # unlimited
    ({"lower": -10, "velocity": 300}, []),               # limited below only, 10 deg away
])
def test_the_limit_margin_leaves_out_joints_without_a_finite_range(tmp_path, pan, at_limit):
    """Before: a locked (lower == upper) or unlimited pan printed numpy's 'invalid value
    encountered in divide' and gave a NaN fraction (null in metrics.json); a pan limited on one
    side only had the fraction 0 (named the minimum) and was listed at its limit."""
    model = load_model(_ptu_with_pan(tmp_path, pan))
    ref = expression_reference(time_grid(0.1, 0.01), ["0.5", "0", "0"], DOWN_02, None)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rep = check_reachability(model, ref, np.zeros(2), "direction", samples=5)
    assert rep["reachable"]
    assert rep["min_margin_joint"] == 2
    assert rep["min_limit_margin_fraction"] == pytest.approx(TILT_MARGIN, abs=1e-6)
    assert rep["joints_at_limit_at_worst"] == at_limit


def test_no_joint_with_a_finite_range_has_no_margin(tmp_path):
    data = yaml.safe_load((CONFIGS / "robots" / "ptu.yaml").read_text())
    for j in data["joints"]:
        j["limits"] = {"velocity": 300}
    path = tmp_path / "ptu_free.yaml"
    path.write_text(yaml.safe_dump(data))
    ref = expression_reference(time_grid(0.1, 0.01), ["0.5", "0", "0"], DOWN_02, None)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rep = check_reachability(load_model(path), ref, np.zeros(2), "direction", samples=5)
    assert (rep["min_limit_margin_fraction"], rep["min_margin_joint"], rep["min_margin_t"]) == \
        (None, None, None)


LOCKED_URDF = """<?xml version="1.0"?>
<robot name="two">
  <link name="base"/><link name="l1"/><link name="tool0"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="0" upper="0" velocity="1" effort="1"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="tool0"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" velocity="1" effort="1"/></joint>
</robot>
"""


@pytest.mark.parametrize("robot, direction, margin", [
    ("yaml", DOWN_02, TILT_MARGIN),
    # tool z = (sin q2, 0, cos q2): q2 = 0.3 in [-1, 1], margin min(1.3, 0.7) / 2
    ("urdf", ["sin(0.3)", "0", "cos(0.3)"], 0.35),
])
def test_simulate_with_a_locked_joint_prints_no_numpy_warning(tmp_path, robot, direction, margin):
    """Before: 'reachability.py:77: RuntimeWarning: invalid value encountered in divide' on
    stderr and min_limit_margin_fraction null in metrics.json (YAML and URDF robots)."""
    if robot == "urdf":
        path = tmp_path / "two.urdf"
        path.write_text(LOCKED_URDF)
    else:
        path = _ptu_with_pan(tmp_path, {"lower": 0, "upper": 0, "velocity": 300})
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text(yaml.safe_dump({
        "robot": str(path), "duration": 0.02, "dt": 0.01, "output": {"plots": False},
        "controller": {"task": "direction"},
        "reference": {"kind": "expressions", "position": ["0.5", "0", "0"], "direction": direction}}))
    with warnings.catch_warnings(record=True) as caught:  # pytest would hide them from stderr
        warnings.simplefilter("always")
        res = CliRunner(env={"CGAVS_DEBUG": None}).invoke(cli, ["simulate", str(cfg), "-q", "-o",
                                                                str(tmp_path / "o")])
    assert res.exit_code == 0, res.output
    assert [str(w.message) for w in caught] == []
    reach = json.loads((tmp_path / "o" / "metrics.json").read_text())["reachability"]
    assert reach["min_margin_joint"] == 2
    assert reach["min_limit_margin_fraction"] == pytest.approx(margin, abs=1e-6)
