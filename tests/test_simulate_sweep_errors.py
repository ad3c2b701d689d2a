"""``cgavs simulate --sweep``: an error a swept value causes names the ``--sweep`` value, not
just the config file (which is fine); an output folder ``simulate`` would refuse is refused
before the runs. Each test failed on the code before the fix."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from click.testing import CliRunner

from cgavs.cli import cli

ROOT = Path(__file__).resolve().parent.parent
ARM7 = str(ROOT / "configs" / "robots" / "arm7.yaml")


@pytest.fixture()
def photos(tmp_path: Path) -> Path:
    """A folder of the user's own files (not a cgavs output): one PNG holding b"mine"."""
    folder = tmp_path / "photos"
    folder.mkdir()
    (folder / "beach.png").write_bytes(b"mine")
    return folder


@pytest.fixture()
def cfg(tmp_path: Path) -> Path:
    """A valid two-step arm7 config without plots."""
    p = tmp_path / "cfg.yaml"
    p.write_text(yaml.safe_dump({"robot": ARM7, "initial_q": [1.0, -1.3, 1.0, 1.7, 0.8, 0.6, 0.0],
                                 "duration": 0.004, "dt": 0.002, "output": {"plots": False},
                                 "reachability": {"check": False}}), encoding="utf-8")
    return p


def error_line(*args: str | Path) -> str:
    """The one ``cgavs: error:`` line of a failed ``cgavs simulate ARGS`` (exit 1)."""
    res = CliRunner(env={"CGAVS_DEBUG": None}).invoke(cli, ["simulate", *map(str, args)])
    assert res.exit_code == 1, (res.exit_code, res.output)
    lines = res.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("cgavs: error: "), lines
    return lines[0]


@pytest.mark.parametrize("spec, message", [
    # before: "... got 'abc' (from --sweep)", without the value
    ("controller.epsilon=10,abc", "controller.epsilon: expected a number, got 'abc' "
                                  "(from --sweep controller.epsilon=abc)"),
    ("controller.epsilon=-5", "controller.epsilon: must be a positive number, got -5.0 "
                              "(from --sweep controller.epsilon=-5)"),
    # before: no note at all (the unknown section is a prefix of the swept key)
    ("nosuch.key=1", "nosuch: unknown key (known keys: controller, disturbance, dt, duration, "
                     "initial_q, integrator, limits, metrics, output, reachability, reference, "
                     "robot) (from --sweep nosuch.key=1)"),
    # before: no note ('epsilon' is not a section)
    ("duration.x=1", "duration.x: 'duration' is not a section (from --sweep duration.x=1)"),
    # before: no note (the robot's joint count is checked when the run is built)
    ("initial_q=[0,0];[0,0,0,0,0,0,0]", "initial_q: expected 7 values (the robot has 7 joints), "
                                        "got 2 (from --sweep initial_q=[0,0])"),
    ("controller.posture=[0]", "controller.posture: expected 7 values (the robot has 7 joints), "
                               "got 1 (from --sweep controller.posture=[0])"),
])
def test_a_bad_sweep_value_is_named(cfg, tmp_path, spec, message):
    line = error_line(cfg, "--sweep", spec, "-o", tmp_path / "o")
    assert line == f"cgavs: error: {cfg}: {message}"
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("spec, message", [
    # before: "(from --sweep controller.epsilon=true)", "=inf", "=16": the parsed value, not
    # what was typed
    ("controller.epsilon=yes", "controller.epsilon: expected a number, got True "
                               "(from --sweep controller.epsilon=yes)"),
    ("controller.epsilon=1e999", "controller.epsilon: expected a finite number, got inf "
                                 "(from --sweep controller.epsilon=1e999)"),
    ("controller.epsilon= 0x10 ,-3", "controller.epsilon: must be a positive number, got -3.0 "
                                     "(from --sweep controller.epsilon=-3)"),
    ("nosuch.key=1e1", "nosuch: unknown key (known keys: controller, disturbance, dt, duration, "
                       "initial_q, integrator, limits, metrics, output, reachability, reference, "
                       "robot) (from --sweep nosuch.key=1e1)"),
])
def test_the_note_quotes_the_value_as_typed(cfg, tmp_path, spec, message):
    line = error_line(cfg, "--sweep", spec, "-o", tmp_path / "o")
    assert line == f"cgavs: error: {cfg}: {message}"


def test_a_swept_robot_file_that_is_missing_is_named(cfg, tmp_path):
    """Before: 'cgavs: error: .../none.yaml: no such file', a file the config never names."""
    line = error_line(cfg, "--sweep", "robot=none.yaml", "-o", tmp_path / "o")
    assert line == f"cgavs: error: {tmp_path / 'none.yaml'}: no such file (from --sweep robot=none.yaml)"


def test_an_error_of_the_file_itself_gets_no_note(cfg, tmp_path):
    data = yaml.safe_load(cfg.read_text())
    data["controller"] = {"epsilon": "abc"}
    cfg.write_text(yaml.safe_dump(data))
    line = error_line(cfg, "--sweep", "controller.K=1,2", "-o", tmp_path / "o")
    assert line == f"cgavs: error: {cfg}: controller.epsilon: expected a number, got 'abc'"


def test_a_foreign_output_folder_is_refused_before_the_runs(cfg, photos, monkeypatch):
    """Before: a folder of the user's PNGs was refused only after every run of the sweep."""
    import cgavs.pipelines.simulate as pipeline

    def no_run(*args, **kwargs):
        raise AssertionError("simulated before the output folder was checked")

    monkeypatch.setattr(pipeline, "run_group", no_run)
    line = error_line(cfg, "--sweep", "controller.K=1,2", "-o", photos)
    assert line == (f"cgavs: error: {photos}: exists and holds 'beach.png', which this output "
                    "would not replace; remove the folder or choose a new one")
    assert (photos / "beach.png").read_bytes() == b"mine"


def test_a_bad_config_is_reported_before_a_foreign_output_folder(cfg, photos):
    line = error_line(cfg, "--sweep", "controller.K=abc", "-o", photos)
    assert "controller.K: expected a number or a list" in line
    assert (photos / "beach.png").read_bytes() == b"mine"


def test_an_earlier_sweep_folder_is_still_replaced(cfg, tmp_path):
    out = tmp_path / "o"
    runner = CliRunner()
    for values in ("1,2", "3"):
        res = runner.invoke(cli, ["simulate", str(cfg), "-q", "-o", str(out), "--sweep",
                                  f"controller.K={values}"])
        assert res.exit_code == 0, res.output
    assert sorted(p.name for p in out.iterdir()) == ["K=3", "comparison.csv"]


def test_a_config_error_the_robot_reveals_comes_before_a_foreign_output_folder(cfg, photos):
    """initial_q's length is checked against the robot before the output folder is."""
    line = error_line(cfg, "--sweep", "initial_q=[0,0];[1,1]", "-o", photos)
    assert "initial_q: expected 7 values" in line
    assert (photos / "beach.png").read_bytes() == b"mine"


def _bad_robot(tmp_path: Path) -> Path:
    data = yaml.safe_load(Path(ARM7).read_text())
    data["joints"][1]["axis"]["direction"] = [0, 0, 0]
    robot = tmp_path / "bad7.yaml"
    robot.write_text(yaml.safe_dump(data))
    return robot


def test_an_error_in_a_swept_robot_file_is_named(cfg, tmp_path):
    """Before: the robot file's own error, with no word of the --sweep that chose it."""
    robot = _bad_robot(tmp_path)
    line = error_line(cfg, "--sweep", f"robot={robot}", "-o", tmp_path / "o")
    assert line == (f"cgavs: error: {robot}: joints[1].axis.direction: axis has zero length "
                    f"(from --sweep robot={robot})")


def test_an_error_in_the_robot_file_is_not_blamed_on_another_sweep(cfg, tmp_path):
    data = yaml.safe_load(cfg.read_text())
    data["robot"] = str(_bad_robot(tmp_path))
    cfg.write_text(yaml.safe_dump(data))
    line = error_line(cfg, "--sweep", "controller.K=1,2", "-o", tmp_path / "o")
    assert line.endswith("joints[1].axis.direction: axis has zero length")


# --------------------------------------------------------------------------------------------
# a key swept twice, a value given twice, an empty value: usage errors (exit 2) before any run


def usage_error(*args: str | Path) -> str:
    """The last line (click's ``Error: ...``) of a ``cgavs simulate ARGS`` usage error (exit 2)."""
    res = CliRunner(env={"CGAVS_DEBUG": None}).invoke(cli, ["simulate", *map(str, args)])
    assert res.exit_code == 2, (res.exit_code, res.output)
    return res.stderr.strip().splitlines()[-1]


@pytest.mark.parametrize("specs, message", [
    # before: exit 0, folders epsilon=1_epsilon=3 and epsilon=2_epsilon=3, both run with 3
    (["controller.epsilon=1,2", "controller.epsilon=3"], "controller.epsilon is swept twice"),
    ([" controller.epsilon =1", "controller.epsilon=1"], "controller.epsilon is swept twice"),
    # a whole section and a key inside it: the later one would override the earlier one
    (["controller={epsilon: 5}", "controller.epsilon=3"],
     "controller.epsilon is swept twice (also as part of controller)"),
    (["controller.epsilon=3", "controller={epsilon: 5}"],
     "controller.epsilon is swept twice (also as part of controller)"),
])
def test_a_key_swept_twice_is_a_usage_error(cfg, tmp_path, specs, message):
    args = [a for s in specs for a in ("--sweep", s)]
    line = usage_error(cfg, *args, "-o", tmp_path / "o")
    assert line == f"Error: Invalid value for '--sweep': {message}"
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("spec, message", [
    # before: 'cgavs: error: .o.<random>.tmp/epsilon=10: File exists' (an internal folder)
    ("controller.epsilon=10,10", "controller.epsilon: value 10 given twice"),
    # before: two identical runs, in folders epsilon=10 and epsilon=10.0
    ("controller.epsilon=10,20,1e1", "controller.epsilon: value 10 given twice (as 10 and 1e1)"),
    ("controller.law=sign,tanh,sign", "controller.law: value sign given twice"),
    ("initial_q=[0,0];[0.0,0]", "initial_q: value [0,0] given twice (as [0,0] and [0.0,0])"),
])
def test_a_value_given_twice_is_a_usage_error(cfg, tmp_path, spec, message):
    line = usage_error(cfg, "--sweep", spec, "-o", tmp_path / "o")
    assert line == f"Error: Invalid value for '--sweep': {message}"
    assert not (tmp_path / "o").exists()


def test_values_that_would_share_a_folder_are_a_usage_error(cfg, tmp_path):
    """Before: 'cgavs: error: .o.<random>.tmp/robot=a-x.yaml: File exists' after the runs
    (both names are written to the folder 'robot=a-x.yaml')."""
    line = usage_error(cfg, "--sweep", "robot=a/x.yaml,a-x.yaml", "-o", tmp_path / "o")
    assert line == ("Error: Invalid value for '--sweep': runs robot=a/x.yaml and robot=a-x.yaml "
                    "would share the folder 'robot=a-x.yaml'")


def test_true_and_1_are_different_values():
    """``True == 1`` in Python; as --sweep values they are not a repeat."""
    from cgavs.io.sweep import Sweep, parse_sweeps

    assert parse_sweeps(["disturbance.seed=1,true"]) == [
        Sweep("disturbance.seed", (1, True), ("1", "true"))]


@pytest.mark.parametrize("spec, message", [
    # before: read as controller.epsilon=1,2 (the empty value skipped without a word)
    ("controller.epsilon=1,,2", "controller.epsilon: empty value at position 2 in '1,,2'"),
    ("controller.epsilon=1,2,", "controller.epsilon: empty value at position 3 in '1,2,'"),
    ("initial_q=[0,0];;[1,1]", "initial_q: empty value at position 2 in '[0,0];;[1,1]'"),
])
def test_an_empty_sweep_value_is_a_usage_error(cfg, tmp_path, spec, message):
    line = usage_error(cfg, "--sweep", spec, "-o", tmp_path / "o")
    assert line == f"Error: Invalid value for '--sweep': {message}"


@pytest.mark.parametrize("key", ["reference.file=a.csv,b.csv", "reference.kind=file,paper"])
def test_references_and_a_sweep_of_the_references_are_a_usage_error(cfg, tmp_path, key):
    """Before: --references won silently, and the runs were labelled (folders, comparison.csv)
    by reference files they never read."""
    refs = tmp_path / "refs.csv"
    refs.write_text("frame,stamp,status\n")
    res = CliRunner(env={"CGAVS_DEBUG": None}).invoke(
        cli, ["simulate", str(cfg), "--references", str(refs), "--sweep", key, "-o", str(tmp_path / "o")])
    assert res.exit_code == 2, res.output
    name = key.split("=")[0]
    assert f"Error: --references and --sweep {name} both set the references of every run; drop one" \
        in res.stderr
    assert not (tmp_path / "o").exists()
