"""``metrics.json`` figures recomputed from ``trajectory.csv`` and the robot file (independent of
the metrics code): the demand ratio with the speed limits off, and the part of the pose a task
leaves free (red-team round 3, V1-V3)."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from cgavs.cli import cli

ROOT = Path(__file__).resolve().parent.parent
ARM7 = ROOT / "configs" / "robots" / "arm7.yaml"
Q0 = [1.0, -1.3, 1.0, 1.7, 0.8, 0.6, 0.0]


def write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def config_text(extra: str = "", duration: float = 0.3) -> str:
    return (f"robot: {ARM7}\ninitial_q: {Q0}\nduration: {duration}\ndt: 0.002\n"
            f"output: {{plots: false}}\n{extra}")


def run(*args) -> tuple[int, str]:
    res = CliRunner().invoke(cli, ["simulate", *map(str, args)], catch_exceptions=False)
    return res.exit_code, res.output


def table(folder: Path) -> dict[str, np.ndarray]:
    with open(folder / "trajectory.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    data = np.array(rows[1:], float)
    return {name: data[:, k] for k, name in enumerate(rows[0])}


def arm7_speed_limits() -> np.ndarray:
    """qd_max of arm7.yaml in rad/s, read from the robot file itself (its angles are in deg)."""
    doc = yaml.safe_load(ARM7.read_text())
    assert doc["units"]["angle"] == "deg"
    return np.radians([float(j["limits"]["velocity"]) for j in doc["joints"]])


def test_demand_ratio_is_reported_with_the_speed_limits_off(tmp_path):
    """Before: 0.0 with ``limits.velocity: off`` although the law asked 12x the limits."""
    cfg = write(tmp_path, "off.yaml", config_text("limits: {velocity: 'off'}\n"))
    code, out = run(cfg, "-o", tmp_path / "off")
    assert code == 0, out
    met = json.loads((tmp_path / "off" / "metrics.json").read_text())["metrics"]
    tab = table(tmp_path / "off")
    u = np.stack([tab[f"u{j}"] for j in range(1, 8)], axis=1)
    qd = arm7_speed_limits()
    expect = float((np.abs(u) / qd).max())   # nothing limits u: the recorded u is the demand
    assert expect > 2
    got = met["peak_joint_speed"]["demand_ratio_to_limit"]
    assert got == pytest.approx(expect, rel=1e-6)
    assert "joint speed limits are off" in out and f"{got:.3g}x" in out


def test_demand_ratio_with_limits_off_in_a_batched_sweep(tmp_path):
    """The batched loop (a sweep over a batchable key) reports it as the scalar loop does."""
    cfg = write(tmp_path, "off.yaml", config_text("limits: {velocity: 'off'}\n"))
    code, out = run(cfg, "--sweep", "controller.K=5,7.5", "-o", tmp_path / "sw")
    assert code == 0, out
    qd = arm7_speed_limits()
    for sub in ("K=5", "K=7.5"):
        met = json.loads((tmp_path / "sw" / sub / "metrics.json").read_text())
        assert met["metrics"]["peak_joint_speed"]["demand_ratio_to_limit"] is not None
        tab = table(tmp_path / "sw" / sub)
        u = np.stack([tab[f"u{j}"] for j in range(1, 8)], axis=1)
        assert met["metrics"]["peak_joint_speed"]["demand_ratio_to_limit"] == \
            pytest.approx(float((np.abs(u) / qd).max()), rel=1e-6)
        assert met["loop_path"] == "batched"


def test_bare_off_is_the_off_velocity_mode(tmp_path):
    """Before: ``velocity: off`` (YAML false) was 'expected a string, got False'."""
    quoted = write(tmp_path, "q.yaml", config_text("limits: {velocity: 'off'}\n", 0.1))
    bare = write(tmp_path, "b.yaml", config_text("limits: {velocity: off}\n", 0.1))
    assert run(quoted, "-o", tmp_path / "q", "-q")[0] == 0
    code, out = run(bare, "-o", tmp_path / "b", "-q")
    assert code == 0, out
    assert (tmp_path / "q" / "trajectory.csv").read_bytes() == \
        (tmp_path / "b" / "trajectory.csv").read_bytes()
    plain = write(tmp_path, "p.yaml", config_text("", 0.1))
    code, out = run(plain, "--sweep", "limits.velocity=scale,off", "-o", tmp_path / "sw", "-q")
    assert code == 0, out
    runs = sorted(p.name for p in (tmp_path / "sw").iterdir() if p.is_dir())
    assert len(runs) == 2
    off = [r for r in runs if "scale" not in r]
    assert (tmp_path / "sw" / off[0] / "trajectory.csv").read_bytes() == \
        (tmp_path / "q" / "trajectory.csv").read_bytes()


@pytest.mark.parametrize("task, free, column, key", [
    ("position", "direction_error", "dir_err_deg", "rms_after_deg"),
    ("direction", "position_error", "pos_err", "rms_after_m"),
])
def test_the_free_part_of_the_pose_is_measured_and_flagged(tmp_path, task, free, column, key):
    """Before: the rows a task leaves free were zeroed, so metrics.json said 0 error, settled at
    0 s, while trajectory.csv said 20 deg / 0.1 m."""
    cfg = write(tmp_path, "t.yaml", config_text(f"controller: {{task: {task}}}\n", 1.5)
                + "metrics: {after: 0.5}\n")
    code, out = run(cfg, "-o", tmp_path / "t", "-q")
    assert code == 0, out
    met = json.loads((tmp_path / "t" / "metrics.json").read_text())["metrics"]
    tab = table(tmp_path / "t")
    win = tab["t"] >= 0.5
    expect = math.sqrt(float(np.mean(tab[column][win] ** 2)))
    assert expect > 1e-3
    assert met[free]["controlled"] is False
    assert met[free][key] == pytest.approx(expect, rel=1e-6)
    other = "position_error" if free == "direction_error" else "direction_error"
    assert met[other]["controlled"] is True


def test_comparison_leaves_the_free_part_empty(tmp_path):
    cfg = write(tmp_path, "t.yaml", config_text("controller: {task: position}\n", 0.2))
    code, out = run(cfg, "--sweep", "controller.K=5,7.5", "-o", tmp_path / "sw", "-q")
    assert code == 0, out
    with open(tmp_path / "sw" / "comparison.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 2
    for r in rows:
        assert r["dir_err_rms_after_deg"] == "" and r["dir_settled_s"] == ""
        assert float(r["pos_err_rms_after_m"]) > 0


def test_a_signed_constant_disturbance_is_lambda_itself(tmp_path):
    """Before: 'disturbance.amplitude: must be >= 0' for a constant lambda pointing along -y.
    The run's lambda columns are the signed amplitude; sinusoidal/random still need >= 0."""
    amp = [0.05, -0.02, 0.0, 0.0, 0.0, 0.0]
    cfg = write(tmp_path, "c.yaml",
                config_text(f"disturbance: {{kind: constant, amplitude: {amp}}}\n", 0.1))
    code, out = run(cfg, "-o", tmp_path / "c", "-q")
    assert code == 0, out
    tab = table(tmp_path / "c")
    np.testing.assert_array_equal(np.stack([tab[f"lambda{i}"] for i in range(1, 7)], 1),
                                  np.broadcast_to(amp, (tab["t"].size, 6)))
    met = json.loads((tmp_path / "c" / "metrics.json").read_text())
    assert met["disturbance"]["bound"] == pytest.approx(math.hypot(0.05, 0.02))
    sin = write(tmp_path, "s.yaml",
                config_text(f"disturbance: {{kind: sinusoidal, amplitude: {amp}}}\n", 0.1))
    code, out = run(sin, "-o", tmp_path / "s", "-q")
    assert code == 1
    assert out.strip() == (f"cgavs: error: {sin}: disturbance.amplitude: must be >= 0 for kind "
                           "'sinusoidal', got -0.02 (a signed lambda is kind 'constant')")


def test_a_time_constant_longer_than_the_run_is_a_warning(tmp_path):
    """Before: epsilon 1e-6 ran without a word (eq. 38 holds) and the arm barely moved."""
    cfg = write(tmp_path, "e.yaml", config_text("controller: {epsilon: 1.0e-6}\n", 0.2))
    code, out = run(cfg, "-o", tmp_path / "e")
    assert code == 0, out
    met = json.loads((tmp_path / "e" / "metrics.json").read_text())
    assert met["stability"]["time_constant_s"] == pytest.approx(1 / (7.5 * 1e-6))
    assert "time constant 1 / (K_min * epsilon) = 1.33e+05 s is longer than the run (0.2 s)" in out
    tab = table(tmp_path / "e")
    u = np.stack([tab[f"u{j}"] for j in range(1, 8)], axis=1)
    assert np.abs(u).max() < 1e-4    # indeed: the arm barely moves (rad/s)
    ok = write(tmp_path, "ok.yaml", config_text("", 0.2))
    code, out = run(ok, "-o", tmp_path / "ok")
    assert code == 0 and "time constant" not in out


def singular_look_at(tmp_path: Path) -> Path:
    """A pan-tilt config whose look-at point is the camera centre (the end-effector point at
    q = 0): ``r = |m - p| = 0``, so the control is non-finite at once."""
    from cgavs.io.robot_model import load_model

    ptu = ROOT / "configs" / "robots" / "ptu.yaml"
    p0 = [float(v) for v in load_model(ptu).ee_point]
    text = (f"robot: {ptu}\nduration: 0.1\ndt: 0.002\noutput: {{plots: false}}\n"
            f"controller: {{task: look_at}}\nreachability: {{check: false}}\n"
            f"reference: {{kind: expressions, position: {[str(v) for v in p0]}, "
            "direction: ['0', '0', '1']}\n")
    return write(tmp_path, "la.yaml", text)


def test_a_singular_look_at_names_the_config(tmp_path):
    """Before: 'cgavs: error: the control became non-finite ...' without the config file."""
    cfg = singular_look_at(tmp_path)
    code, out = run(cfg, "-o", tmp_path / "la")
    assert code == 1
    lines = [ln for ln in out.splitlines() if ln.startswith("cgavs: error:")]
    assert len(lines) == 1 and lines[0].startswith(f"cgavs: error: {cfg}: the control became non-finite")


def test_a_sweep_names_the_run_whose_control_went_non_finite(tmp_path):
    """Before: '(run 1 of 2)' (the batch position) or no run at all; now the sweep run."""
    cfg = singular_look_at(tmp_path)
    code, out = run(cfg, "--sweep", "controller.K=5,7.5", "-o", tmp_path / "la")
    assert code == 1
    line = [ln for ln in out.splitlines() if ln.startswith("cgavs: error:")][0]
    assert line.startswith(f"cgavs: error: {cfg}: the control became non-finite")
    assert line.endswith("(sweep run K=5)")


def test_a_swept_bare_off_names_its_folder_off(tmp_path):
    """Before: --sweep limits.velocity=scale,off wrote the run folder 'velocity=False'."""
    cfg = write(tmp_path, "p.yaml", config_text("", 0.05))
    code, out = run(cfg, "--sweep", "limits.velocity=scale,off", "-o", tmp_path / "sw", "-q")
    assert code == 0, out
    assert sorted(p.name for p in (tmp_path / "sw").iterdir() if p.is_dir()) == \
        ["velocity=off", "velocity=scale"]
