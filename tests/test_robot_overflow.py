"""Robot models whose numbers overflow: one error line, never 'unexpected NameError' from the
generated kernel or ``-Infinity`` in the JSON, and no numpy warning; an axis direction of any
finite length is its unit vector. Each test failed on the code before the fix."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from click.testing import CliRunner

from cgavs.cli import cli
from cgavs.errors import InputError
from cgavs.io.robot_model import load_model
from cgavs.robot._codegen import compile_function
from cgavs.robot.model import Joint

DH_HUGE = """name: d
dh:
  convention: standard
  joints:
    - {a: 1.0e+308, d: 1.0e+308, alpha: 0, theta: 0}
    - {a: 1.0e+308, d: 1.0e+308, alpha: 0, theta: 0}
"""
AXES_HUGE = """name: a
joints:
  - {type: revolute, axis: {point: [1.0e+308, 1.0e+308, 0], direction: [0.6, 0.8, 0]}}
  - {type: revolute, axis: {point: [1.0e+308, -1.0e+308, 1.0e+308], direction: [0.6, 0, 0.8]}}
end_effector: {point: [1.0e+308, 1.0e+308, 1.0e+308], direction: [1, 0, 0]}
"""


def _kinematics(path, *args: str):
    return CliRunner(env={"CGAVS_DEBUG": None}).invoke(cli, ["kinematics", str(path), "-q", *args])


def test_a_dh_chain_that_overflows_is_a_config_error(tmp_path):
    """Before: numpy overflow warnings, then 'unexpected NameError: name 'inf' is not defined'."""
    path = tmp_path / "dh.yaml"
    path.write_text(DH_HUGE)
    with pytest.raises(InputError, match=r"dh: end-effector point must be finite"):
        load_model(path)
    res = _kinematics(path)
    assert res.exit_code == 1 and res.stderr.count("\n") == 1
    assert res.stderr.startswith(f"cgavs: error: {path}: dh: end-effector point must be finite")


def test_kinematics_that_overflow_are_an_error_not_infinity(tmp_path):
    """Before: exit 0 with "position": [-Infinity, Infinity, Infinity] (not JSON)."""
    path = tmp_path / "a.yaml"
    path.write_text(AXES_HUGE)
    res = _kinematics(path, "--json", "--q", "0.1,0.2")
    assert res.exit_code == 1
    assert res.stderr.strip() == (f"cgavs: error: {path}: the kinematics overflow (not finite) "
                                  "at these joint values; are the model's lengths in metres?")


def test_a_non_finite_axis_point_is_refused():
    with pytest.raises(ValueError, match="joint 'j': axis point must be finite"):
        Joint("j", "revolute", [math.inf, 0, 0], [0, 0, 1])


def test_generated_code_may_hold_infinite_constants():
    """Before: NameError: repr(inf) is 'inf', which the kernel's namespace did not bind."""
    f = compile_function(f"def k(x):\n    return x * {float('inf')!r} + {float('nan')!r}\n", "k", {})
    assert np.isnan(f(1.0))


AXIS_HUGE = """name: h
joints:
  - {name: pan, type: revolute, axis: {point: [0, 0, 0], direction: [1.0e+300, 1.0e+300, 0.0]}}
end_effector: {point: [1, 0, 0], direction: [1.0e+300, 0, 0]}
"""
URDF_HUGE = ('<robot name="x"><link name="a"/><link name="b"/><joint name="j" type="revolute">'
             '<parent link="a"/><child link="b"/><axis xyz="1e300 1e300 0"/>'
             '<limit lower="-1" upper="1" velocity="1"/></joint></robot>')


@pytest.mark.parametrize("name, text", [("h.yaml", AXIS_HUGE), ("h.urdf", URDF_HUGE)])
def test_a_huge_axis_direction_is_its_unit_vector(tmp_path, name, text):
    """Before: numpy 'overflow encountered in dot', then (YAML) 'unexpected ValueError: joint
    'pan': axis direction must be a non-zero 3-vector' or (URDF) that error as a line."""
    path = tmp_path / name
    path.write_text(text)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a numpy RuntimeWarning fails the test
        model = load_model(path)
        res = _kinematics(path, "--json")
    assert np.allclose(model.joints[0].direction, [math.sqrt(0.5), math.sqrt(0.5), 0.0],
                       rtol=1e-15, atol=0)
    assert res.exit_code == 0, res.output


def test_joint_directions_scale_before_normalising():
    from cgavs.robot.model import unit_vector  # new with the fix

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # before: 'overflow encountered in dot', ValueError
        j = Joint("j", "revolute", [0, 0, 0], [-1.7e308, 0, 1.7e308])
    assert np.allclose(j.direction, [-math.sqrt(0.5), 0, math.sqrt(0.5)], rtol=1e-15, atol=0)
    assert unit_vector([0, 0, 0]) is None and unit_vector([1e-13, 0, 0]) is None
    assert unit_vector([math.inf, 0, 0]) is None


def test_an_integer_beyond_the_float_range_is_a_config_error(tmp_path):
    """Before: 'unexpected OverflowError: int too large to convert to float'."""
    path = tmp_path / "big.yaml"
    path.write_text(AXIS_HUGE.replace("1.0e+300, 1.0e+300", "1" + "0" * 400 + ", 1"))
    res = _kinematics(path)
    assert res.exit_code == 1
    assert res.stderr.strip() == (f"cgavs: error: {path}: joints[0].axis.direction: values "
                                  "must be finite")
