"""``cgavs estimate`` with the calibration of another rig (the baseline reversed): the planes
still meet and the rows are ``ok``, but x_Mref lies behind the cameras, so the run warns (the
same check as ``cgavs triangulate``, :mod:`cgavs.pipelines.rig_check`). Before: exit 0, no word."""

from __future__ import annotations

from pathlib import Path

import yaml
from click.testing import CliRunner

from cgavs.cli import cli
from cgavs.io.results import read_results
from cgavs.pipelines.rig_check import BehindCheck

SAMPLE = Path(__file__).resolve().parents[1] / "sample_data"


def _estimate(tmp_path: Path, calib: Path):
    out = tmp_path / "refs.csv"
    res = CliRunner().invoke(cli, ["estimate", str(SAMPLE / "scenes"), "--calib", str(calib),
                                   "--end", "3", "-q", "-o", str(out)])
    return res, out


def test_the_right_rig_gives_no_warning(tmp_path):
    res, out = _estimate(tmp_path, SAMPLE / "rig.yaml")
    assert res.exit_code == 0 and res.stderr == "", res.stderr
    rows = read_results(out)
    assert [r["status"] for r in rows] == ["ok"] * 3 and all(r["mass_z"] > 0 for r in rows)


def test_a_rig_with_the_baseline_reversed_warns(tmp_path):
    data = yaml.safe_load((SAMPLE / "rig.yaml").read_text())
    data["T"] = [-t for t in data["T"]]
    flipped = tmp_path / "flipped.yaml"
    flipped.write_text(yaml.safe_dump(data))
    res, out = _estimate(tmp_path, flipped)
    assert res.exit_code == 0
    rows = read_results(out)
    assert [r["status"] for r in rows] == ["ok"] * 3 and all(r["mass_z"] <= 0 for r in rows)
    assert res.stderr.strip() == (
        "cgavs: warning: 3 of 3 ok rows put x_Mref behind the cameras (mass_z <= 0; frames "
        f"0, 1, 2): is {flipped} the rig of these images (the sign of T, left and right "
        "swapped)?")


def test_the_check_counts_only_ok_rows_and_lists_five_frames():
    check = BehindCheck()
    for i in range(8):
        check.add({"frame": i, "status": "ok", "mass_z": -1.0 if i != 3 else 0.5})
    check.add({"frame": 9, "status": "inconsistent_planes", "mass_z": -2.0})
    check.add({"frame": 10, "status": "ok", "mass_z": None})
    assert (check.ok, check.behind, check.first) == (8, 7, [0, 1, 2, 4, 5])
    line = check.warning("rig.yaml")
    assert "7 of 8 ok rows" in line and "frames 0, 1, 2, 4, 5...)" in line
    assert BehindCheck().warning("rig.yaml") is None


def test_many_inconsistent_frames_get_one_warning_naming_the_option():
    from cgavs.pipelines.rig_check import inconsistent_warning

    got = inconsistent_warning({"ok": 5, "inconsistent_planes": 7, "no_object_left": 3}, 1.5)
    assert got is not None and got.startswith("7 of 12 frames with both lines are inconsistent_planes")
    assert "within ~42 deg of the viewing direction" in got and "--max-plane-ratio 0" in got
    assert "within ~19 deg" in inconsistent_warning({"inconsistent_planes": 4}, 3.0)
    assert "a ratio of 1 or less" in inconsistent_warning({"inconsistent_planes": 4}, 0.8)
    assert inconsistent_warning({"ok": 470, "inconsistent_planes": 8}, 1.5) is None  # 1.7 %: quiet
    assert inconsistent_warning({"ok": 1, "inconsistent_planes": 2}, 1.5) is None  # too few to say
    assert inconsistent_warning({"inconsistent_planes": 9}, None) is None  # the test is off


def test_triangulate_of_exact_steep_axes_warns_and_keeps_them_without_the_test(tmp_path):
    """Exact image lines of axes 30 deg from the viewing ray fail the plane-ratio test (a prior on
    the pose, docs/estimate.md); the run says so, and ``--max-plane-ratio 0`` keeps every frame
    with the true axis (independent projection of the 3D lines)."""
    import csv

    import numpy as np

    from cgavs.io.calibration import read_calibration

    res, base = _estimate(tmp_path, SAMPLE / "rig.yaml")
    assert res.exit_code == 0
    rows = list(csv.DictReader(base.open()))
    cal = read_calibration(SAMPLE / "rig.yaml")
    u0, v0 = (cal.image_size[0] - 1) / 2, (cal.image_size[1] - 1) / 2
    axes = []
    for k, row in enumerate(rows):
        X = np.array([0.02 * k - 0.02, 0.01, 0.65])
        ray = X / np.linalg.norm(X)
        side = np.cross(ray, [1.0, 0.0, 0.0])
        side /= np.linalg.norm(side)
        d = np.cos(np.radians(30)) * ray + np.sin(np.radians(30)) * side  # 30 deg from the ray
        axes.append(d)
        for name, K, R, T in (("left", cal.left.K, np.eye(3), np.zeros(3)),
                              ("right", cal.right.K, cal.R, cal.T)):
            p, q, c = ((K @ (R @ P + T)) for P in (X - 0.05 * d, X + 0.05 * d, X))
            p, q, c = p[:2] / p[2], q[:2] / q[2], c[:2] / c[2]
            n = np.array([q[1] - p[1], p[0] - q[0]])
            n /= np.linalg.norm(n)
            row[f"{name}_theta"] = repr(float(np.arctan2(n[1], n[0])))
            row[f"{name}_r"] = repr(float((p[0] - u0) * n[0] + (p[1] - v0) * n[1]))
            row[f"{name}_cx"], row[f"{name}_cy"] = repr(float(c[0])), repr(float(c[1]))
    steep = tmp_path / "steep.csv"
    with steep.open("w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=list(rows[0]))
        wr.writeheader()
        wr.writerows(rows)
    out = tmp_path / "tri.csv"
    res = CliRunner().invoke(cli, ["triangulate", str(steep), "--calib", str(SAMPLE / "rig.yaml"), "-q",
                                   "-o", str(out)])
    assert res.exit_code == 0 and "inconsistent_planes" in res.stderr and "--max-plane-ratio 0" in res.stderr
    assert {r["status"] for r in read_results(out)} == {"inconsistent_planes"}
    res = CliRunner().invoke(cli, ["triangulate", str(steep), "--calib", str(SAMPLE / "rig.yaml"), "-q",
                                   "--max-plane-ratio", "0", "-o", str(out)])
    assert res.exit_code == 0 and res.stderr == ""
    got = read_results(out)
    assert [r["status"] for r in got] == ["ok"] * len(rows)
    for r, d in zip(got, axes, strict=True):
        assert abs(float(np.dot([r["axis_dx"], r["axis_dy"], r["axis_dz"]], d))) > 1 - 1e-9
