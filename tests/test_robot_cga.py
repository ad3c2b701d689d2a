"""The paper's CGA formulation (eqs. 15-20) through cgavs.cga: entities moved by the chain
motor agree with the 4x4 transform, and eqs. (18)/(19) give the fast path's Jacobian."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cgavs import cga
from cgavs.io.robot_model import load_model
from cgavs.robot import cga_kinematics as ck
from cgavs.robot import forward, joint_lines, model_from_urdf_string, pose_jacobian

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def panda():
    return load_model(ROOT / "configs" / "robots" / "panda.yaml")


@pytest.fixture(scope="module")
def qs():
    return np.random.default_rng(0).uniform(-2, 2, (16, 7))


def _rigid(model, q):
    """(R, t) of the chain as x -> R x + t, from the 4x4 transform and the q = 0 frame."""
    T = forward(model, q).T
    R = T[..., :3, :3] @ model.ee_rotation.T
    t = T[..., :3, 3] - np.einsum("...ij,j->...i", R, model.ee_point)
    return R, t


def test_chain_motor_equals_cga_product_of_joint_motors(panda, qs):
    fast = ck.chain_motor(panda, qs)
    slow = ck.prefix_motors(panda, qs)[..., -1, :]
    assert np.abs(fast - slow).max() < 1e-12
    assert np.abs(ck.chain_motor(panda, qs[0]) - slow[0]).max() < 1e-12
    R, t = cga.motor_array_to_rt(fast)
    R2, t2 = _rigid(panda, qs)
    assert np.abs(R - R2).max() < 1e-12 and np.abs(t - t2).max() < 1e-12


def test_joint_motor_is_a_turn_about_its_axis(panda):
    """M_j = exp(-q/2 L_j) fixes the axis' points and turns others right-handedly."""
    q = np.zeros(7)
    q[1] = 0.7
    M = ck.joint_motors(panda, q)[1]
    j = panda.joints[1]
    assert np.allclose(cga.apply_motor_to_points(M, j.point + 0.3 * j.direction),
                       j.point + 0.3 * j.direction)
    R, _ = cga.motor_array_to_rt(M)
    n = j.direction
    assert np.allclose(R @ n, n)
    u = np.cross(n, [1.0, 0.0, 0.0])
    assert np.allclose(np.cross(u, R @ u), np.sin(0.7) * n * (u @ u))  # right-handed


def test_entities_follow_the_transform(panda, qs):
    rng = np.random.default_rng(1)
    R, t = _rigid(panda, qs)
    a, b, c = rng.normal(size=(3, 3))

    def move(x):
        return np.einsum("kij,j->ki", R, x) + t

    X = ck.forward_entity(panda, qs, cga.up(a))
    assert np.abs(cga.down(X) - move(a)).max() < 1e-12
    d = (b - a) / np.linalg.norm(b - a)
    Lq = ck.forward_entity(panda, qs, cga.line_through(a, d))
    dq, mq = cga.line_plucker(Lq)
    Rd = np.einsum("kij,j->ki", R, d)
    assert np.abs(dq - Rd).max() < 1e-12
    assert np.abs(mq - np.cross(move(a), Rd)).max() < 1e-12
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n)
    P = ck.forward_entity(panda, qs, cga.plane(n, float(n @ a)))
    nq, delta = cga.plane_normal_distance(P)
    Rn = np.einsum("kij,j->ki", R, n)
    assert np.abs(nq - Rn).max() < 1e-12
    assert np.abs(delta - np.sum(Rn * move(a), axis=-1)).max() < 1e-12
    pa, pb = cga.point_pair_points(ck.forward_entity(panda, qs, cga.point_pair(a, b)))
    assert np.abs(pa - move(a)).max() < 1e-9 and np.abs(pb - move(b)).max() < 1e-9
    centre, radius = cga.sphere_center_radius(ck.forward_entity(panda, qs, cga.sphere(c, 0.3)))
    assert np.abs(centre - move(c)).max() < 1e-12 and np.allclose(radius, 0.3)
    cc, cn, cr = cga.circle_center_normal_radius(
        ck.forward_entity(panda, qs, cga.circle(a, b, c)))
    cc0, cn0, cr0 = cga.circle_center_normal_radius(cga.circle(a, b, c))
    assert np.abs(cc - move(cc0)).max() < 1e-9 and np.allclose(cr, cr0)
    assert np.abs(np.abs(np.sum(cn * np.einsum("kij,j->ki", R, cn0), -1)) - 1).max() < 1e-9


def test_end_effector_line_is_the_pose(panda, qs):
    pose = forward(panda, qs)
    d, m = cga.line_plucker(ck.forward_entity(panda, qs, ck.ee_line(panda)))
    assert np.abs(d - pose.d).max() < 1e-12
    assert np.abs(m - np.cross(pose.p, pose.d)).max() < 1e-12


def test_current_joint_lines_eq20(panda, qs):
    G = ck.current_generators(panda, qs)
    d, m = cga.line_plucker(G)
    fast = joint_lines(panda, qs)
    assert np.abs(d - fast.direction).max() < 1e-12
    assert np.abs(m - fast.moment).max() < 1e-12


def test_eq18_eq19_give_the_pose_jacobian(panda, qs):
    J = ck.pose_jacobian_cga(panda, qs)
    assert np.abs(J - pose_jacobian(panda, qs).J).max() < 1e-12
    # eq. (18) is a conformal vector: its full value is d up(x)/dq = xdot + (x.xdot) einf
    jx = ck.jacobian_x(panda, qs[0])
    assert set(jx.grades(1e-12)) == {1}
    assert set(ck.jacobian_l(panda, qs[0]).grades(1e-12)) == {2}


PRISMATIC = """<robot name="slider"><link name="a"/><link name="b"/><link name="c"/>
  <joint name="s" type="prismatic"><origin xyz="0.1 0 0" rpy="0 0.3 0"/>
    <parent link="a"/><child link="b"/><axis xyz="1 0 0"/>
    <limit lower="-1" upper="1" velocity="1"/></joint>
  <joint name="r" type="revolute"><origin xyz="0 0.2 0.1" rpy="0.4 0 0"/>
    <parent link="b"/><child link="c"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" velocity="1"/></joint></robot>"""


def test_prismatic_generator_is_a_line_at_infinity():
    m = model_from_urdf_string(PRISMATIC)
    q = np.random.default_rng(4).uniform(-1, 1, (5, 2))
    assert np.abs(ck.pose_jacobian_cga(m, q) - pose_jacobian(m, q).J).max() < 1e-12
    assert np.abs(ck.chain_motor(m, q) - ck.prefix_motors(m, q)[..., -1, :]).max() < 1e-12
