"""The documented sign and handedness conventions of cgavs.robot.frames and RobotModel,
checked against closed-form geometry (right-hand rule, cross products)."""

from __future__ import annotations

import numpy as np
import pytest

from cgavs.robot import forward
from cgavs.robot.frames import homogeneous, rot_x, rot_z, trans
from cgavs.robot.model import Joint, RobotModel

EX, EY, EZ = np.eye(3)


def _h(v):
    return np.r_[v, 1.0]


def test_rotations_are_right_handed_and_active():
    np.testing.assert_allclose(rot_x(np.pi / 2) @ _h(EY), _h(EZ), atol=1e-15)
    np.testing.assert_allclose(rot_z(np.pi / 2) @ _h(EX), _h(EY), atol=1e-15)
    rng = np.random.default_rng(3)
    for a in rng.uniform(-3, 3, 5):
        for R4, axis in ((rot_x(a), EX), (rot_z(a), EZ)):
            R = R4[:3, :3]
            assert np.isclose(np.linalg.det(R), 1.0) and np.allclose(R4[:3, 3], 0)
            v = rng.normal(size=3)
            # small-angle generator: dR/da at 0 is [axis]_x, so R v ~ v + a axis x v
            Rs = (rot_x if axis is EX else rot_z)(1e-7)[:3, :3]
            np.testing.assert_allclose((Rs @ v - v) / 1e-7, np.cross(axis, v), atol=1e-6)


def test_trans_and_homogeneous():
    np.testing.assert_allclose(trans(1, -2, 3) @ _h([0.5, 0.5, 0.5]), _h([1.5, -1.5, 3.5]))
    R, t = rot_z(0.7)[:3, :3], np.array([0.1, 0.2, 0.3])
    x = np.array([1.0, -1.0, 2.0])
    np.testing.assert_allclose(homogeneous(R, t) @ _h(x), _h(R @ x + t))
    np.testing.assert_allclose(homogeneous(R, t), trans(*t) @ rot_z(0.7))   # rotate first
    T = trans(1, 0, 0) @ rot_z(np.pi / 2)      # child origin at (1, 0, 0), x_child = +y
    np.testing.assert_allclose(T @ _h(EX), _h([1, 1, 0]), atol=1e-15)


@pytest.mark.parametrize("axis", [EX, EY, EZ, np.array([1.0, 2.0, -2.0]) / 3])
def test_positive_joint_angle_is_right_handed_about_the_direction(axis):
    point = np.array([0.2, -0.1, 0.3])
    arm = np.cross(axis, np.array([0.3, 0.5, 0.7]))          # perpendicular lever
    model = RobotModel("one", (Joint("j", "revolute", point, axis, -1.0, 2.0, 1.5),),
                       point + arm, np.cross(axis, arm))
    assert model.q_lower.tolist() == [-1.0] and model.q_upper.tolist() == [2.0]
    assert model.qd_max.tolist() == [1.5] and not model.q_lower.flags.writeable
    h = 1e-7
    dp = (forward(model, np.array([h])).p - forward(model, np.array([-h])).p) / (2 * h)
    np.testing.assert_allclose(dp, np.cross(axis, arm), atol=1e-7)     # v = w x r, w = +axis


def test_prismatic_moves_along_plus_direction():
    model = RobotModel("slide", (Joint("s", "prismatic", np.zeros(3), EY, 0.0, 1.0, 0.5),),
                       np.array([1.0, 0, 0]), EZ)
    np.testing.assert_allclose(forward(model, np.array([0.25])).p, [1.0, 0.25, 0.0])


def test_conventions_are_documented():
    for f in (rot_x, rot_z, trans, homogeneous):
        assert f.__doc__ and ("right-handed" in f.__doc__ or "translate" in f.__doc__.lower()
                              or "Translation" in f.__doc__)
    for prop in ("q_lower", "q_upper", "qd_max"):
        doc = getattr(RobotModel, prop).__doc__ or ""
        assert "inf" in doc and ("rad" in doc or "same units" in doc)
