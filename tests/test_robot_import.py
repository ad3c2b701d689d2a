"""Importers (DH standard/modified, URDF) reproduce their source's forward kinematics, and bad
model files give one-line errors naming the file and key."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cgavs.errors import ConfigError, InputError
from cgavs.io.robot_model import load_model
from cgavs.robot import DHRow, forward, model_from_dh, model_from_urdf_string, pose_jacobian

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data" / "robots"


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _h(R=np.eye(3), t=(0, 0, 0)):
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def _axis_angle(axis, angle):
    """Rodrigues' formula, independent of the importer's rpy code."""
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def test_panda_urdf_dh_and_axis_yaml_agree():
    axes = load_model(ROOT / "configs" / "robots" / "panda.yaml")
    dh = load_model(DATA / "panda_mdh.yaml")
    urdf = load_model(DATA / "panda.urdf", tip_link="panda_link8")
    q = np.random.default_rng(0).uniform(-2.5, 2.5, (100, 7))
    for other in (dh, urdf):
        assert other.n == 7
        assert np.abs(forward(other, q).T - forward(axes, q).T).max() < 1e-12
        assert np.abs(pose_jacobian(other, q).J - pose_jacobian(axes, q).J).max() < 1e-12
        assert np.allclose(other.q_lower, axes.q_lower) and np.allclose(other.qd_max, axes.qd_max)
    assert urdf.joint_names == axes.joint_names


def test_urdf_branch_to_finger_with_prismatic_joint():
    m = load_model(DATA / "panda.urdf", tip_link="panda_leftfinger")
    assert m.n == 8 and m.joints[-1].type == "prismatic"
    assert m.q_upper[-1] == 0.04 and m.qd_max[-1] == 0.2
    flange = load_model(DATA / "panda.urdf", tip_link="panda_link8")
    rng = np.random.default_rng(1)
    for _ in range(10):
        q = np.concatenate([rng.uniform(-2, 2, 7), rng.uniform(0, 0.04, 1)])
        want = (forward(flange, q[:7]).T @ _h(_rz(-np.pi / 4)) @ _h(t=(0, 0, 0.0584))
                @ _h(t=(0, q[7], 0)))
        assert np.abs(forward(m, q).T - want).max() < 1e-12


def test_urdf_tip_ambiguous_and_bad_files(tmp_path):
    with pytest.raises(InputError, match="several leaf links"):
        load_model(DATA / "panda.urdf")
    with pytest.raises(InputError, match="not in the URDF"):
        load_model(DATA / "panda.urdf", tip_link="nope")
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot><joint name='j' type='floating'><parent link='a'/>"
                   "<child link='b'/></joint></robot>")
    with pytest.raises(InputError, match="'floating' is not supported"):
        load_model(bad)
    bad.write_text("<robot><joint")
    with pytest.raises(InputError, match="invalid URDF XML"):
        load_model(bad)
    bad.write_text("<robot><link name='a'/><link name='b'/><joint name='j' type='revolute'>"
                   "<parent link='a'/><child link='b'/><axis xyz='0 0 0'/>"
                   "<limit lower='-1' upper='1' velocity='1'/></joint></robot>")
    with pytest.raises(InputError, match="zero length"):
        load_model(bad)
    with pytest.raises(InputError, match="no such file"):
        load_model(tmp_path / "missing.urdf")


URDF_MIXED = """<robot name="mixed">
  <link name="base"/><link name="l1"/><link name="l2"/><link name="l3"/><link name="tool"/>
  <joint name="c1" type="continuous">
    <origin xyz="0.1 -0.2 0.3" rpy="0.3 -0.4 0.5"/>
    <parent link="base"/><child link="l1"/><axis xyz="1 1 0"/>
  </joint>
  <joint name="p2" type="prismatic">
    <origin xyz="0 0.25 0" rpy="-0.2 0.1 1.2"/>
    <parent link="l1"/><child link="l2"/><axis xyz="0 0.6 0.8"/>
    <limit lower="-0.1" upper="0.3" velocity="0.5"/>
  </joint>
  <joint name="f" type="fixed">
    <origin xyz="0.05 0 0.1" rpy="1.0 0 0"/><parent link="l2"/><child link="l3"/>
  </joint>
  <joint name="r3" type="revolute">
    <origin xyz="0 0 0.2" rpy="0 0.7 0"/>
    <parent link="l3"/><child link="tool"/><axis xyz="0 0 -1"/>
    <limit lower="-1" upper="1" velocity="2"/>
  </joint>
</robot>"""


def _mixed_fk(q):
    def org(xyz, rpy):
        return _h(_rz(rpy[2]) @ _ry(rpy[1]) @ _rx(rpy[0]), xyz)
    T = org((0.1, -0.2, 0.3), (0.3, -0.4, 0.5)) @ _h(_axis_angle((1, 1, 0), q[0]))
    T = T @ org((0, 0.25, 0), (-0.2, 0.1, 1.2)) @ _h(t=q[1] * np.array([0, 0.6, 0.8]))
    T = T @ org((0.05, 0, 0.1), (1.0, 0, 0))
    return T @ org((0, 0, 0.2), (0, 0.7, 0)) @ _h(_axis_angle((0, 0, -1), q[2]))


def test_urdf_continuous_prismatic_fixed_chain():
    m = model_from_urdf_string(URDF_MIXED)
    assert m.name == "mixed" and m.n == 3
    assert [j.type for j in m.joints] == ["revolute", "prismatic", "revolute"]
    assert np.isinf(m.q_lower[0]) and np.isinf(m.q_upper[0])
    rng = np.random.default_rng(2)
    for _ in range(20):
        q = rng.uniform(-1, 1, 3)
        assert np.abs(forward(m, q).T - _mixed_fk(q)).max() < 1e-12


def _std_dh(a, d, alpha, theta):
    ca, sa, ct, st = np.cos(alpha), np.sin(alpha), np.cos(theta), np.sin(theta)
    return np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st],
                     [0, sa, ca, d], [0, 0, 0, 1]])


# UR5 (standard DH, Universal Robots' published table) plus a prismatic joint with offsets.
STD_ROWS = [(0.0, 0.089159, np.pi / 2, 0.0, "revolute"), (-0.425, 0.0, 0.0, 0.3, "revolute"),
            (-0.39225, 0.0, 0.0, 0.0, "revolute"), (0.0, 0.10915, np.pi / 2, 0.0, "revolute"),
            (0.0, 0.09465, -np.pi / 2, -0.2, "revolute"), (0.0, 0.15, 0.4, 0.1, "prismatic"),
            (0.0, 0.0823, 0.0, 0.0, "revolute")]


def test_standard_dh_matches_matrix_chain():
    rows = [DHRow(a=a, d=d, alpha=al, theta=th, type=ty) for a, d, al, th, ty in STD_ROWS]
    base = _h(_rz(0.3), (0.1, 0.2, 0.0))
    tool = _h(_rx(0.2), (0.0, 0.01, 0.05))
    m = model_from_dh("ur5p", rows, "standard", base=base, tool=tool)
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.uniform(-2, 2, 7)
        T = base.copy()
        for (a, d, al, th, ty), qi in zip(STD_ROWS, q, strict=True):
            T = T @ (_std_dh(a, d, al, th + qi) if ty == "revolute" else _std_dh(a, d + qi, al, th))
        assert np.abs(forward(m, q).T - T @ tool).max() < 1e-12


def test_units_mm_deg_are_converted(tmp_path):
    f = tmp_path / "r.yaml"
    f.write_text("name: r\nunits: {length: mm, angle: deg}\njoints:\n"
                 "  - {type: revolute, axis: {point: [0, 0, 100], direction: [0, 0, 2]},"
                 " limits: {lower: -90, upper: 90, velocity: 180}}\n"
                 "  - {type: prismatic, axis: {point: [0, 0, 0], direction: [1, 0, 0]},"
                 " limits: {lower: 0, upper: 500, velocity: 250}}\n"
                 "end_effector: {point: [1000, 0, 100], direction: [1, 0, 0]}\n")
    m = load_model(f)
    assert np.allclose(m.q_lower, [-np.pi / 2, 0.0]) and np.allclose(m.q_upper, [np.pi / 2, 0.5])
    assert np.allclose(m.qd_max, [np.pi, 0.25])
    assert np.allclose(m.joints[0].direction, [0, 0, 1]) and m.joints[0].name == "joint1"
    pose = forward(m, [np.pi / 2, 0.2])
    assert np.allclose(pose.p, [0.0, 1.2, 0.1]) and np.allclose(pose.d, [0, 1, 0])


GOOD = """name: r
joints:
  - name: j1
    type: revolute
    axis: {point: [0, 0, 0], direction: [0, 0, 1]}
end_effector: {point: [1, 0, 0], direction: [1, 0, 0]}
"""


@pytest.mark.parametrize("old,new,match", [
    ("name: j1", "name: j1\n    colour: red", r"joints\[0\]\.colour: unknown key"),
    ("direction: [0, 0, 1]", "direction: [0, 0, 0]", r"joints\[0\]\.axis\.direction: axis has zero"),
    ("direction: [0, 0, 1]", "direction: [0, 0]", r"joints\[0\]\.axis\.direction: expected a list"),
    ("type: revolute", "type: spherical", r"joints\[0\]\.type: must be one of"),
    ("name: r", "name: 3", r"name: expected a string"),
    ("name: r", "name: r\nunits: {length: inch}", r"units\.length: must be one of"),
    ("name: j1", "name: j1\n    limits: {lower: 1, upper: 0}", r"joints\[0\]\.limits: lower"),
    ("name: j1", "name: j1\n    limits: {velocity: 0}", r"limits\.velocity: must be > 0"),
    ("name: j1", "name: j1\n    limits: {lower: abc}", r"limits\.lower: expected a number"),
    ("end_effector: {point: [1, 0, 0], direction: [1, 0, 0]}", "", r"end_effector: missing"),
    ("direction: [1, 0, 0]}", "direction: [1, 0, 0], rotation: [[1, 0, 0], [0, 1, 0], "
     "[0, 0, 1]]}", r"end_effector: .*third column"),
])
def test_bad_yaml_one_line_error(tmp_path, old, new, match):
    f = tmp_path / "bad.yaml"
    text = GOOD.replace(old, new)
    assert text != GOOD
    f.write_text(text)
    with pytest.raises(ConfigError, match=match) as info:
        load_model(f)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith(str(f))


def test_bad_dh_yaml(tmp_path):
    f = tmp_path / "dh.yaml"
    f.write_text("name: r\ndh:\n  convention: craig\n  joints: [{a: 0}]\n")
    with pytest.raises(ConfigError, match=r"dh\.convention: must be one of"):
        load_model(f)
    f.write_text("name: r\ndh:\n  convention: modified\n  joints: [{a: 0, b: 1}]\n")
    with pytest.raises(ConfigError, match=r"dh\.joints\[0\]\.b: unknown key"):
        load_model(f)
    f.write_text("name: r\ndh: {convention: modified, joints: []}\n")
    with pytest.raises(ConfigError, match=r"non-empty list"):
        load_model(f)
    f.write_text("name: r\njoints: []\ndh: {}\n")
    with pytest.raises(ConfigError, match="not both"):
        load_model(f)


def test_axis_yaml_round_trip_keeps_fk_and_limits():
    import yaml

    from cgavs.io.robot_model import model_from_dict, model_to_yaml

    m = model_from_urdf_string(URDF_MIXED)
    back = model_from_dict(yaml.safe_load(model_to_yaml(m)), "round-trip.yaml")
    q = np.random.default_rng(6).uniform(-1, 1, (20, 3))
    assert np.abs(forward(back, q).T - forward(m, q).T).max() < 1e-15
    assert np.array_equal(back.q_lower, m.q_lower) and np.array_equal(back.qd_max, m.qd_max)
    assert [j.type for j in back.joints] == [j.type for j in m.joints]


def _craig(a, d, alpha, theta):
    ca, sa, ct, st = np.cos(alpha), np.sin(alpha), np.cos(theta), np.sin(theta)
    return np.array([[ct, -st, 0, a], [st * ca, ct * ca, -sa, -d * sa],
                     [st * sa, ct * sa, ca, d * ca], [0, 0, 0, 1]])


def test_modified_dh_with_prismatic_joint_and_offsets(tmp_path):
    f = tmp_path / "mdh.yaml"
    f.write_text("name: scara_like\nunits: {length: mm, angle: deg}\ndh:\n"
                 "  convention: modified\n  joints:\n"
                 "    - {a: 0, d: 300, alpha: 0, theta: 10}\n"
                 "    - {a: 250, d: 0, alpha: 0, theta: -20}\n"
                 "    - {type: prismatic, a: 200, d: 50, alpha: 180,"
                 " limits: {lower: 0, upper: 150, velocity: 500}}\n"
                 "    - {a: 0, d: 0, alpha: 30, theta: 5}\n"
                 "  tool: {a: 10, d: 80, alpha: 0, theta: 45}\n"
                 "  base: {translation: [100, 0, 0]}\n")
    m = load_model(f)
    assert [j.type for j in m.joints] == ["revolute", "revolute", "prismatic", "revolute"]
    assert np.allclose(m.q_upper[2], 0.15) and np.allclose(m.qd_max[2], 0.5)
    deg = np.pi / 180
    rows = [(0, 0.3, 0, 10 * deg), (0.25, 0, 0, -20 * deg), (0.2, 0.05, 180 * deg, 0),
            (0, 0, 30 * deg, 5 * deg)]
    rng = np.random.default_rng(8)
    for _ in range(10):
        q = rng.uniform(-1, 1, 4) * [1, 1, 0.1, 1]
        T = _h(t=(0.1, 0, 0))
        for (a, d, al, th), qi, ty in zip(rows, q, [j.type for j in m.joints], strict=True):
            T = T @ (_craig(a, d + qi, al, th) if ty == "prismatic" else _craig(a, d, al, th + qi))
        T = T @ _craig(0.01, 0.08, 0, 45 * deg)
        assert np.abs(forward(m, q).T - T).max() < 1e-12
