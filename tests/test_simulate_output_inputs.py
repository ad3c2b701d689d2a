"""``cgavs simulate -o DIR`` where DIR holds a file the config reads (its reference file or its
robot model): a usage error before any run, the file kept. The tests failed on the code before
the fix (the rerun replaced DIR and deleted the config's reference file, exit 0)."""

from __future__ import annotations

import shutil
from pathlib import Path

import yaml
from click.testing import CliRunner

from cgavs.cli import cli

ROOT = Path(__file__).resolve().parents[1]
PTU = ROOT / "configs" / "robots" / "ptu.yaml"
REFS = ROOT / "configs" / "data" / "ptu_refs.csv"


def _config(tmp_path: Path, robot: Path, refs: Path) -> Path:
    data = yaml.safe_load((ROOT / "configs" / "ptu_tracking.yaml").read_text())
    data.update(robot=str(robot), duration=0.05, dt=0.01, output={"plots": False})
    data["reference"]["file"] = str(refs)
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text(yaml.safe_dump(data))
    return cfg


def _simulate(cfg: Path, out: Path, *args: str):
    return CliRunner(env={"CGAVS_DEBUG": None}).invoke(
        cli, ["simulate", str(cfg), "-o", str(out), "-q", *args])


def test_an_output_folder_holding_the_reference_file_is_refused(tmp_path):
    run = tmp_path / "run"
    assert _simulate(_config(tmp_path, PTU, REFS), run).exit_code == 0  # an earlier run
    shutil.copy(REFS, run / "refs.csv")  # the user keeps the references with the run
    cfg = _config(tmp_path, PTU, run / "refs.csv")
    res = _simulate(cfg, run)
    assert res.exit_code == 2, res.output
    assert f"Error: -o '{run}' holds the reference file '{run / 'refs.csv'}'; give another " \
           "folder" in res.stderr
    assert (run / "refs.csv").read_bytes() == REFS.read_bytes()


def test_an_output_folder_holding_a_swept_robot_model_is_refused(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    robot = run / "ptu.yaml"
    shutil.copy(PTU, robot)
    res = _simulate(_config(tmp_path, PTU, REFS), run, "--sweep", f"robot={PTU},{robot}")
    assert res.exit_code == 2, res.output
    assert f"Error: -o '{run}' holds the robot model of sweep run 2 '{robot}'; give another " \
           "folder" in res.stderr
    assert robot.read_bytes() == PTU.read_bytes()


def test_files_next_to_the_output_folder_are_fine(tmp_path):
    shutil.copy(REFS, tmp_path / "refs.csv")
    res = _simulate(_config(tmp_path, PTU, tmp_path / "refs.csv"), tmp_path / "run")
    assert res.exit_code == 0, res.output
