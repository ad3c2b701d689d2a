"""Robot models whose numbers overflow: one error line, never 'unexpected NameError' from the
generated kernel or ``-Infinity`` in the JSON. Each test failed on the code before the fix."""

from __future__ import annotations

import math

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
