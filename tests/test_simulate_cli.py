"""``cgavs simulate`` end to end: output folder contract, references files, sweeps, bad input."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from cgavs.cli import cli

ROOT = Path(__file__).resolve().parent.parent
ARM7 = str(ROOT / "configs" / "robots" / "arm7.yaml")
PTU_R = [[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]   # ptu.yaml's camera at q = 0


def write_cfg(tmp_path: Path, name="cfg.yaml", **over) -> Path:
    cfg = {"robot": ARM7, "initial_q": [1.0, -1.3, 1.0, 1.7, 0.8, 0.6, 0.0], "duration": 0.4,
           "dt": 0.002, "output": {"plots": False}}
    for k, v in over.items():
        cfg[k] = v
    p = tmp_path / name
    p.write_text(yaml.safe_dump(cfg), encoding="utf-8")
    return p


def invoke(*args):
    return CliRunner().invoke(cli, ["simulate", *map(str, args)], catch_exceptions=False)


def one_error_line(res) -> str:
    assert res.exit_code == 1, res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("cgavs: error: "), res.output
    return lines[0]


def test_help_has_an_example():
    res = CliRunner().invoke(cli, ["simulate", "--help"])
    assert res.exit_code == 0 and "cgavs simulate configs/paper_section6.yaml" in res.output


def test_output_folder_contract_and_determinism(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    res = invoke(write_cfg(tmp_path, output={"plots": True}), "-o", a)
    assert res.exit_code == 0, res.output
    res = invoke(write_cfg(tmp_path, "nop.yaml"), "-o", b)
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in a.iterdir()) == [
        "errors.png", "joint_angles.png", "joint_velocities.png", "metrics.json", "pose.png",
        "trajectory.csv"]
    for name in ("errors.png", "joint_angles.png", "joint_velocities.png", "pose.png"):
        assert (a / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (a / "trajectory.csv").read_bytes() == (b / "trajectory.csv").read_bytes()
    ma, mb = (json.loads((d / "metrics.json").read_text()) for d in (a, b))
    assert ma["config"] != mb["config"]
    ma["config"] = mb["config"]
    assert ma == mb                                         # same input, same numbers
    with open(a / "trajectory.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    n = 7
    expect = (["t"] + [f"q{j}" for j in range(1, n + 1)] + [f"u{j}" for j in range(1, n + 1)]
              + ["px", "py", "pz", "dx", "dy", "dz", "ref_px", "ref_py", "ref_pz", "ref_dx",
                 "ref_dy", "ref_dz"] + [f"s{i}" for i in range(1, 7)])
    assert rows[0][:len(expect)] == expect
    data = np.array(rows[1:], float)
    assert data.shape[0] == 201
    np.testing.assert_allclose(data[:, 0], np.arange(201) * 0.002, atol=1e-12)
    # s = x - ref, and the reference columns are eq. (43) (up to the tracked sign of d)
    np.testing.assert_allclose(data[:, 27:33], data[:, 15:21] - data[:, 21:27], atol=1e-8)
    np.testing.assert_allclose(data[:, 21], -0.3 + 0.1 * np.cos(2 * data[:, 0]), atol=1e-9)
    m = json.loads((a / "metrics.json").read_text())
    for key in ("stability", "reachability", "metrics", "warnings"):
        assert key in m
    for key in ("position_error", "direction_error", "chattering", "peak_joint_speed",
                "limit_hits"):
        assert key in m["metrics"]


def test_sweep_writes_one_folder_each_and_a_table(tmp_path):
    cfg = write_cfg(tmp_path, duration=0.3)
    out = tmp_path / "sweep"
    res = invoke(cfg, "-o", out, "--sweep", "controller.epsilon=10,80",
                 "--sweep", "controller.K=3,7.5")
    assert res.exit_code == 0, res.output
    dirs = sorted(p.name for p in out.iterdir() if p.is_dir())
    assert dirs == ["epsilon=10_K=3", "epsilon=10_K=7.5", "epsilon=80_K=3", "epsilon=80_K=7.5"]
    with open(out / "comparison.csv", newline="") as fh:
        table = list(csv.DictReader(fh))
    assert [r["run"] for r in table] == ["epsilon=10_K=3", "epsilon=10_K=7.5",
                                         "epsilon=80_K=3", "epsilon=80_K=7.5"]
    # the batched runs equal a single run of the same settings
    single = invoke(write_cfg(tmp_path, "one.yaml", duration=0.3,
                              controller={"epsilon": 80.0, "K": 3.0}), "-o", tmp_path / "one")
    assert single.exit_code == 0
    a = np.loadtxt(out / "epsilon=80_K=3" / "trajectory.csv", delimiter=",", skiprows=1)
    b = np.loadtxt(tmp_path / "one" / "trajectory.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(a, b, atol=1e-8)


def write_refs(path: Path, view_cam: np.ndarray, bad_rows: int = 2, valid: bool = True):
    cols = ["frame", "stamp", "status", "mass_x", "mass_y", "mass_z", "axis_dx", "axis_dy",
            "axis_dz", "view_dx", "view_dy", "view_dz"]
    lines = [",".join(cols)]
    for k in range(20):
        st = "ok" if valid and k >= bad_rows else "no_object_left"
        nums = ([0.1, 0.0, 1.0, 0.0, 1.0, 0.0, *view_cam] if st == "ok" else [""] * 9)
        lines.append(",".join([str(k), f"{5 + 0.1 * k:.1f}", st, *map(str, nums)]))
    path.write_text("\n".join(lines) + "\n")


def test_ptu_optical_axis_converges_to_view_line_from_references(tmp_path):
    view = np.array([0.3, -0.2, 1.0])
    view /= np.linalg.norm(view)
    refs = tmp_path / "refs.csv"
    write_refs(refs, view)
    cfg = tmp_path / "ptu.yaml"
    cfg.write_text(yaml.safe_dump({
        "robot": str(ROOT / "configs" / "robots" / "ptu.yaml"), "duration": 1.0, "dt": 0.002,
        "controller": {"task": "direction", "oriented": True},
        "reference": {"kind": "file", "file": "unused.csv", "direction_columns": "view",
                      "rotation": PTU_R, "translation": [0.03, 0.06, 0.12]},
        "output": {"plots": False}}))
    res = invoke(cfg, "--references", refs, "-o", tmp_path / "out")
    assert res.exit_code == 0, res.output
    data = np.loadtxt(tmp_path / "out" / "trajectory.csv", delimiter=",", skiprows=1)
    d_final = data[-1, 8:11]                   # t, q1, q2, u1, u2, px, py, pz, dx, dy, dz
    np.testing.assert_allclose(d_final, np.array(PTU_R) @ view, atol=1e-5)
    m = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert m["reference"]["valid_rows"] == 18


def test_shipped_ptu_config_converges():
    from cgavs.io.simulate_config import load_config
    from cgavs.pipelines.simulate import run_group

    cfg = load_config(ROOT / "configs" / "ptu_tracking.yaml",
                      overrides=[("duration", 3.0), ("output.plots", False)])
    run = run_group([cfg])[0][0]
    assert run.report["reference"]["valid_rows"] == 77           # 4 failed frames skipped
    assert run.report["metrics"]["direction_error"]["max_after_deg"] < 0.5
    assert run.report["reachability"]["reachable"]
    # the optical axis (p, d) passes through the object's mass point: it is L_Vref
    p, d, m = run.x[:, :3], run.x[:, 3:], run.ref[:, :3]
    dist = np.linalg.norm(np.cross(m - p, d), axis=1)
    assert dist[run.t >= 1.0].max() < 1e-3 and dist[0] > 0.05


def test_quiet_prints_only_warnings(tmp_path):
    """--quiet hides the bar and the summary, never a warning (one rule for every command,
    docs/cli.md); this run binds the joint speed limits, which is a warning."""
    loud = invoke(write_cfg(tmp_path, duration=0.1), "-o", tmp_path / "l")
    res = invoke(write_cfg(tmp_path, duration=0.1), "-o", tmp_path / "q", "--quiet")
    assert res.exit_code == 0 and loud.exit_code == 0
    warnings = [ln for ln in loud.output.splitlines() if ln.startswith("cgavs: warning: ")]
    assert warnings and loud.output.splitlines()[-1].startswith("simulate: ")
    assert res.output.splitlines() == warnings


@pytest.mark.parametrize("over,needle", [
    ({"colour": 1}, "colour: unknown key"),
    ({"duration": "long"}, "duration: expected a number"),
    ({"duration": 0.001, "dt": 0.01}, "dt: step 0.01 s is larger than the duration"),
    ({"controller": {"law": "pid"}}, "controller.law: must be one of"),
    ({"controller": {"K": [1, 2]}}, "controller.K: expected a number or a list of 6"),
    ({"initial_q": [0, 0]}, "initial_q: expected 7 values"),
    ({"reference": {"kind": "expressions", "position": ["sin(t", "0", "0"],
                    "direction": ["0", "1", "0"]}}, "reference.position[0]: syntax error"),
    ({"reference": {"kind": "expressions", "position": ["__import__('os')", "0", "0"],
                    "direction": ["0", "1", "0"]}}, "reference.position[0]: function"),
    ({"reference": {"kind": "expressions", "position": ["t", "0", "0"],
                    "direction": ["0", "0", "x"]}}, "reference.direction[2]: unknown name 'x'"),
    ({"reference": {"kind": "expressions", "position": ["0", "0", "0"],
                    "direction": ["0", "0", "0"]}}, "reference: reference direction has zero length"),
    ({"robot": "nowhere.yaml"}, "no such file"),
])
def test_bad_config_one_line_error(tmp_path, over, needle):
    cfg = write_cfg(tmp_path, **over)
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("old")
    line = one_error_line(invoke(cfg, "-o", out))
    assert needle in line, line
    assert (out / "keep.txt").read_text() == "old"         # nothing already written is lost


def test_references_without_valid_rows(tmp_path):
    refs = tmp_path / "refs.csv"
    write_refs(refs, np.array([0, 0, 1.0]), valid=False)
    line = one_error_line(invoke(write_cfg(tmp_path), "--references", refs, "-o", tmp_path / "o"))
    assert str(refs) in line and "no valid rows" in line


def test_bad_sweep_and_missing_config(tmp_path):
    cfg = write_cfg(tmp_path)
    line = one_error_line(invoke(cfg, "-o", tmp_path / "o", "--sweep", "controller.gain=1,2"))
    assert "controller.gain: unknown key" in line
    line = one_error_line(invoke(tmp_path / "none.yaml", "-o", tmp_path / "o"))
    assert "none.yaml: no such file" in line


def test_robot_with_zero_length_axis(tmp_path):
    robot = tmp_path / "bad_robot.yaml"
    robot.write_text(yaml.safe_dump({
        "name": "bad", "joints": [
            {"name": "j1", "type": "revolute", "axis": {"point": [0, 0, 0], "direction": [0, 0, 1]}},
            {"name": "j2", "type": "revolute", "axis": {"point": [0, 0, 0.3],
                                                        "direction": [0, 0, 0]}}],
        "end_effector": {"point": [0.5, 0, 0.3], "direction": [1, 0, 0]}}))
    cfg = write_cfg(tmp_path, robot=str(robot), initial_q=[0.0, 0.0])
    line = one_error_line(invoke(cfg, "-o", tmp_path / "o"))
    assert "bad_robot.yaml" in line and "joints[1]" in line and "zero" in line


def _ptu_cfg(tmp_path: Path) -> Path:
    cfg = tmp_path / "ptu.yaml"
    cfg.write_text(yaml.safe_dump({
        "robot": str(ROOT / "configs" / "robots" / "ptu.yaml"), "duration": 0.2, "dt": 0.002,
        "controller": {"task": "direction", "oriented": True},
        "reference": {"kind": "file", "file": "unused.csv", "direction_columns": "view",
                      "rotation": PTU_R, "translation": [0.03, 0.06, 0.12]},
        "output": {"plots": False}}))
    return cfg


def test_references_with_a_duplicate_frame_refused(tmp_path):
    """As cgavs evaluate does: a frame given twice is one line naming the file and the frame."""
    refs = tmp_path / "refs.csv"
    write_refs(refs, np.array([0, 0, 1.0]))
    lines = refs.read_text().splitlines()
    lines[8] = "4" + lines[8][lines[8].index(","):]     # row of frame 7 now says frame 4
    refs.write_text("\n".join(lines) + "\n")
    line = one_error_line(invoke(_ptu_cfg(tmp_path), "--references", refs, "-o", tmp_path / "o"))
    assert line.startswith(f"cgavs: error: {refs}: ") and "frame 4 appears twice" in line
    assert not (tmp_path / "o").exists()


def test_references_with_non_finite_stamps_are_reported(tmp_path):
    """ok rows without a usable stamp are left out, and said so (stderr, also with --quiet,
    which hides only the bar and the summary; and metrics.json), not dropped silently."""
    refs = tmp_path / "refs.csv"
    write_refs(refs, np.array([0, 0, 1.0]))
    lines = refs.read_text().splitlines()
    for k, stamp in ((5, "nan"), (9, ""), (12, "inf")):          # data rows: frame k at line k+1
        f = lines[k + 1].split(",")
        f[1] = stamp
        lines[k + 1] = ",".join(f)
    refs.write_text("\n".join(lines) + "\n")
    for quiet in ((), ("--quiet",)):
        out = tmp_path / f"o{len(quiet)}"
        res = invoke(_ptu_cfg(tmp_path), "--references", refs, "-o", out, *quiet)
        assert res.exit_code == 0, res.output
        warned = [ln for ln in res.output.splitlines() if ln.startswith("cgavs: warning:")]
        assert any("3 ok row(s)" in ln and str(refs) in ln and "stamp" in ln for ln in warned), \
            res.output
        m = json.loads((out / "metrics.json").read_text())
        assert m["reference"]["nonfinite_stamps"] == 3 and m["reference"]["valid_rows"] == 15
        assert any("3 ok row(s)" in w for w in m["warnings"])
        assert any(ln.startswith("simulate: ") for ln in res.output.splitlines()) == (not quiet)


def test_references_out_of_order_and_repeated_stamps_are_reported(tmp_path):
    """Rows whose stamps go backwards are sorted, repeated stamps keep the first row: both said
    in a warning and in metrics.json (they used to be handled silently)."""
    refs = tmp_path / "refs.csv"
    write_refs(refs, np.array([0, 0, 1.0]))
    lines = refs.read_text().splitlines()
    swap = [ln.split(",") for ln in (lines[4], lines[5])]   # frames 3 and 4: swap their stamps
    swap[0][1], swap[1][1] = swap[1][1], swap[0][1]
    lines[4], lines[5] = ",".join(swap[0]), ",".join(swap[1])
    f = lines[9].split(",")
    f[1] = lines[8].split(",")[1]                          # frame 8 repeats frame 7's stamp
    lines[9] = ",".join(f)
    refs.write_text("\n".join(lines) + "\n")
    out = tmp_path / "o"
    res = invoke(_ptu_cfg(tmp_path), "--references", refs, "-o", out)
    assert res.exit_code == 0, res.output
    warned = [ln for ln in res.output.splitlines() if ln.startswith("cgavs: warning:")]
    assert any("earlier than the row before" in ln and str(refs) in ln for ln in warned), res.output
    assert any("repeat" in ln and str(refs) in ln for ln in warned), res.output
    m = json.loads((out / "metrics.json").read_text())
    assert m["reference"]["out_of_order_stamps"] == 1 and m["reference"]["repeated_stamps"] == 1
    clean = tmp_path / "clean.csv"
    write_refs(clean, np.array([0, 0, 1.0]))
    res = invoke(_ptu_cfg(tmp_path), "--references", clean, "-o", tmp_path / "c")
    assert "earlier than" not in res.output and "repeat" not in res.output


def test_a_steady_state_window_after_the_end_is_a_warning(tmp_path):
    """metrics.after at or beyond the duration leaves only the last sample for the 'after'
    figures: said in one warning line (a review found it silent); a window inside the run is not."""
    late = invoke(write_cfg(tmp_path, duration=0.4), "-o", tmp_path / "late")
    cfg = write_cfg(tmp_path, "c2.yaml", duration=0.4, metrics={"after": 0.2})
    inside = invoke(cfg, "-o", tmp_path / "in")
    assert late.exit_code == 0 and inside.exit_code == 0
    warned = [ln for ln in late.output.splitlines() if "metrics.after (1 s)" in ln]
    assert len(warned) == 1 and warned[0].startswith("cgavs: warning: ") and "0.4 s" in warned[0]
    assert "metrics.after" not in inside.output
