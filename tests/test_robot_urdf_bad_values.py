"""URDF files with bad numbers: one ``InputError`` line naming the file and the joint, never
'unexpected ValueError' or a numpy warning. Each test failed on the code before the fix."""

from __future__ import annotations

import warnings

import pytest

from cgavs.errors import InputError
from cgavs.io.robot_model import load_model

URDF = """<robot name="two"><link name="base"/><link name="l1"/><link name="l2"/>
<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
  <origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="{axis}"/>
  <limit lower="{lower}" upper="{upper}" velocity="{velocity}" effort="1"/></joint>
<joint name="j2" type="prismatic"><parent link="l1"/><child link="l2"/><origin xyz="0 0 0.1"/>
  <axis xyz="1 0 0"/><limit lower="0" upper="0.5" velocity="1" effort="1"/></joint>
</robot>"""
GOOD = {"xyz": "0 0 0.1", "rpy": "0 0 0", "axis": "0 0 1", "lower": "-1", "upper": "1",
        "velocity": "1"}


@pytest.mark.parametrize("key, value, message", [
    # before: 'unexpected ValueError: joint 'j1': lower limit 1.0 > upper -1.0'
    ("lower", "2", "joint 'j1': limit lower 2 is above upper 1"),
    ("lower", "nan", "joint 'j1': lower is not a number: 'nan'"),
    ("velocity", "nan", "joint 'j1': velocity is not a number: 'nan'"),
    # before: read as no speed limit
    ("velocity", "-2", "joint 'j1': limit velocity -2 is negative"),
    # before: 'unexpected ValueError: ... axis direction must be a non-zero 3-vector'
    ("xyz", "0 nan 0.1", "joint 'j1' origin xyz: expected 3 finite numbers, got '0 nan 0.1'"),
    ("axis", "0 0 inf", "joint 'j1' axis: expected 3 finite numbers, got '0 0 inf'"),
    # before: numpy 'invalid value encountered in cos' warnings, then 'unexpected ValueError'
    ("rpy", "0 inf 0", "joint 'j1' origin rpy: expected 3 finite numbers, got '0 inf 0'"),
])
def test_bad_numbers_are_one_line_errors(tmp_path, key, value, message):
    path = tmp_path / "two.urdf"
    path.write_text(URDF.format(**{**GOOD, key: value}))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a numpy RuntimeWarning fails the test
        with pytest.raises(InputError) as info:
            load_model(path)
    assert str(info.value) == f"{path}: {message}"


def test_the_good_file_loads(tmp_path):
    path = tmp_path / "two.urdf"
    path.write_text(URDF.format(**GOOD))
    model = load_model(path)
    assert model.n == 2 and model.joint_names == ("j1", "j2")


def test_a_zero_velocity_limit_is_no_limit(tmp_path):
    """``velocity="0"`` (what CAD exporters write when no limit was set) is no speed limit."""
    path = tmp_path / "two.urdf"
    path.write_text(URDF.format(**{**GOOD, "velocity": "0"}))
    model = load_model(path)
    assert model.joints[0].velocity == float("inf") and model.joints[1].velocity == 1.0
