"""``cgavs simulate`` with config values out of range: one ``cgavs: error:`` line naming the
file and the key, no numpy RuntimeWarning, and an existing output folder kept. Each case
failed on the code before the fix (the ``before:`` comments)."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from cgavs.cli import cli
from cgavs.control.disturbance import Disturbance
from cgavs.control.expressions import ExpressionError, compile_expression
from cgavs.control.references import expression_reference

ROOT = Path(__file__).resolve().parent.parent
PTU = str(ROOT / "configs" / "robots" / "ptu.yaml")
HUGE = 10 ** 400  # an int no float holds


def write_cfg(tmp_path: Path, **over) -> Path:
    cfg = {"robot": PTU, "duration": 0.02, "dt": 0.001, "output": {"plots": False},
           "reference": {"kind": "expressions", "position": [1.0, 0.0, 0.1],
                         "direction": [1, 0, 0]}}
    for key, value in over.items():
        section, _, name = key.rpartition(".")
        (cfg.setdefault(section, {}) if section else cfg)[name] = value
    path = tmp_path / "cfg.yaml"
    path.write_text(yaml.safe_dump(cfg), encoding="utf-8")
    return path


def simulate(*args) -> tuple[object, list[str]]:
    """Run ``cgavs simulate ARGS``; the result and the warnings Python issued meanwhile."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = CliRunner(env={"CGAVS_DEBUG": None}).invoke(cli, ["simulate", *map(str, args)])
    return res, [f"{w.category.__name__}: {w.message}" for w in caught]


@pytest.mark.parametrize("over, message", [
    # before: RuntimeWarning 'invalid value encountered in cast', then 'unexpected IndexError'
    ({"disturbance.kind": "random", "disturbance.amplitude": 0.1, "disturbance.hold": 1e-100},
     "disturbance.hold: must be at least the step dt = 0.001 s, got 1e-100"),
    # before: 'unexpected ValueError: expected non-negative integer'
    ({"disturbance.kind": "random", "disturbance.amplitude": 0.1, "disturbance.seed": -1},
     "disturbance.seed: must be between 0 and 2**64 - 1, got -1"),
    # before: 'unexpected OverflowError: (34, 'Numerical result out of range')'
    ({"controller.damping": 1e200},
     "controller.damping: must be > 0 and at most 1e+06, got 1e+200"),
    # before: numpy 'overflow encountered in square', then 'the control became non-finite'
    ({"controller.damping_max": 1e200, "controller.manipulability_threshold": 0.1},
     "controller.damping_max: must be >= 0 and at most 1e+06, got 1e+200"),
    # before: 'unexpected MemoryError: Unable to allocate 7.28 TiB ...'
    ({"reachability.samples": 10 ** 12},
     "reachability.samples: must be between 2 and 100,000, got 1000000000000"),
    # before: 'unexpected ValueError: could not convert string to float: 'a''
    ({"reference.rotation": [["a", "b", "c"]] * 3},
     "reference.rotation: expected a 3x3 matrix of numbers, got 'a'"),
    # before: numpy 'overflow encountered in matmul' warnings, then a plain 'not a rotation'
    ({"reference.rotation": [[1e300, 0, 0], [0, 1, 0], [0, 0, 1]]},
     "reference.rotation: expected a proper rotation matrix (entries within [-1, 1]), "
     "got 1e+300"),
    # before: 'unexpected OverflowError: int too large to convert to float'
    ({"reference.position": ["1" + "0" * 400, 0, 0]},
     "reference.position[0]: the number of 401 digits is beyond the float range "
     "(about 1.8e308)"),
    ({"reference.position": [HUGE, 0, 0]},
     "reference.position: expected a finite number or an expression of t, got an integer "
     "of 401 digits"),
    ({"reference.time_offset": HUGE},
     "reference.time_offset: expected a finite number, got an integer of 401 digits"),
    ({"duration": HUGE}, "duration: expected a finite number, got an integer of 401 digits"),
    ({"controller.K": [HUGE, 1, 1, 1, 1, 1]},
     "controller.K: expected numbers, got an integer of 401 digits"),
    ({"initial_q": [HUGE, 0]}, "initial_q: expected numbers, got an integer of 401 digits"),
    # before: exit 0, printing 'RuntimeWarning: overflow encountered in dot'
    ({"disturbance.kind": "constant", "disturbance.amplitude": 1e200},
     "disturbance.amplitude: must be at most 1e+06 in size, got 1e+200"),
    # before: exit 0 with numpy 'overflow encountered in multiply' warnings (the reachability
    # check's and eq. (38)'s norms)
    ({"reference.position": [1e300, 0, 0]},
     "reference: position 1e+300 m at t = 0 is larger than 1e+06 m"),
    ({"reference.position": ["1e300*t", 0, 0]},
     "reference: position 5e+296 m at t = 0.0005 is larger than 1e+06 m"),
    ({"reference.velocity": [1e300, 0, 0, 0, 0, 0]},
     "reference: velocity 1e+300 m/s or 1/s at t = 0 is larger than 1e+06 m/s or 1/s"),
    ({"reference.translation": [1e300, 0, 0]},
     "reference.translation: must be at most 1e+06 in size, got 1e+300"),
])
def test_a_bad_value_is_one_line_naming_the_key(tmp_path, over, message):
    cfg = write_cfg(tmp_path, **over)
    out = tmp_path / "out"
    out.mkdir()
    (out / "trajectory.csv").write_text("old")               # an earlier output
    res, caught = simulate(cfg, "-o", out, "-q")
    assert res.exit_code == 1, res.output
    assert res.stderr.splitlines() == [f"cgavs: error: {cfg}: {message}"]
    assert caught == []
    assert (out / "trajectory.csv").read_text() == "old"      # not lost


@pytest.mark.parametrize("spec, message", [
    # before: 'unexpected OverflowError: (34, 'Numerical result out of range')'
    ("controller.damping=1e200", "controller.damping: must be > 0 and at most 1e+06, got "
                                 "1e+200 (from --sweep controller.damping=1e200)"),
    # before: 'unexpected MemoryError'
    ("reachability.samples=1000000000000",
     "reachability.samples: must be between 2 and 100,000, got 1000000000000 (from --sweep "
     "reachability.samples=1000000000000)"),
])
def test_a_bad_sweep_value_is_one_line(tmp_path, spec, message):
    cfg = write_cfg(tmp_path)
    res, caught = simulate(cfg, "-o", tmp_path / "o", "-q", "--sweep", spec)
    assert res.exit_code == 1, res.output
    assert res.stderr.splitlines() == [f"cgavs: error: {cfg}: {message}"]
    assert caught == [] and not (tmp_path / "o").exists()


@pytest.mark.parametrize("over", [
    # before: 'unexpected OverflowError' from np.arange (every beyond the run: first and last)
    {"output.every": HUGE},
    # before: exit 0 with numpy 'overflow encountered in multiply'; a direction of any length
    {"reference.direction": [1e300, 1e300, 0]},
])
def test_huge_values_that_make_sense_run_without_warnings(tmp_path, over):
    res, caught = simulate(write_cfg(tmp_path, **over), "-o", tmp_path / "o", "-q")
    assert res.exit_code == 0, res.output
    assert caught == []


@pytest.mark.parametrize("over", [
    {"disturbance.kind": "random", "disturbance.amplitude": 0.1, "disturbance.hold": 0.001,
     "disturbance.seed": 2 ** 64 - 1},
    {"controller.damping": 1e6, "controller.damping_max": 1e6},
    {"disturbance.kind": "constant", "disturbance.amplitude": 1e6},
    {"reachability.samples": 100_000},
    # a hold shorter than dt is only refused for random disturbances (it is unused otherwise)
    {"disturbance.hold": 1e-100},
])
def test_values_at_the_new_bounds_still_run(tmp_path, over):
    """A guard, not a regression test (these ran before too): the bounds are inclusive."""
    res, caught = simulate(write_cfg(tmp_path, **over), "-o", tmp_path / "o", "-q")
    assert res.exit_code == 0, res.output
    assert caught == []


def test_an_every_beyond_the_run_writes_the_first_and_last_samples(tmp_path):
    res, _ = simulate(write_cfg(tmp_path, **{"output.every": HUGE}), "-o", tmp_path / "o", "-q")
    assert res.exit_code == 0
    rows = (tmp_path / "o" / "trajectory.csv").read_text().splitlines()
    assert len(rows) == 3 and rows[1].startswith("0,") and rows[2].startswith("0.02,")


def test_a_huge_reference_direction_is_its_unit_vector():
    t = np.array([0.0, 0.5, 1.0])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # before: 'overflow encountered in multiply'
        ref = expression_reference(t, [0, 0, 0], [1e300, 1e300, 0])
    assert np.allclose(ref.x[:, 3:], [np.sqrt(0.5), np.sqrt(0.5), 0.0], atol=0, rtol=1e-15)
    assert np.array_equal(ref.xdot[:, 3:], np.zeros((3, 3)))


def test_expressions_refuse_integers_beyond_the_float_range():
    with pytest.raises(ExpressionError, match="401 digits is beyond the float range"):
        compile_expression(HUGE)  # before: OverflowError
    with pytest.raises(ExpressionError, match="401 digits is beyond the float range"):
        compile_expression("t + " + str(HUGE))


def test_a_disturbance_refuses_a_bad_hold_or_seed():
    """The core object says what is wrong (before: the IndexError / numpy ValueError above)."""
    with pytest.raises(ValueError, match="hold must be a positive number"):
        Disturbance("random", 0.1, hold=0.0)
    with pytest.raises(ValueError, match=r"seed must be >= 0"):
        Disturbance("random", 0.1, seed=-1)
