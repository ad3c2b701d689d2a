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
