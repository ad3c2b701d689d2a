"""``cgavs triangulate`` with the calibration of another rig: rows whose ``x_Mref`` lies behind
the cameras are still ``ok`` (the geometry is consistent), so the command warns. The test
failed on the code before the fix (exit 0, no word)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml
from click.testing import CliRunner
from test_evaluate import _line

from cgavs.cli import cli
from cgavs.io.calibration import read_calibration
from cgavs.io.results import write_results

RIG = Path(__file__).resolve().parents[1] / "sample_data" / "rig.yaml"


def _pixel(K: np.ndarray, X: np.ndarray) -> np.ndarray:
    x = K @ X
    return x[:2] / x[2]


def _features(n: int = 3) -> list[dict]:
    """2D rows of an axis 0.6 m in front of the sample rig (undistorted pixels)."""
    calib = read_calibration(RIG)
    rows = []
    for i in range(n):
        ends = np.array([[0.02 * i, -0.05, 0.6], [0.02 * i + 0.01, 0.05, 0.62]])
        row = {"frame": i, "stamp": float(i), "status": "ok"}
        for side, cam in (("left", calib.left), ("right", calib.right)):
            pts = ends if side == "left" else ends @ calib.R.T + calib.T
            p1, p2 = (_pixel(cam.K, X) for X in pts)
            theta, r = _line(p1, p2)
            cx, cy = (p1 + p2) / 2
            row.update({f"{side}_theta": theta, f"{side}_r": r, f"{side}_score": 1.0,
                        f"{side}_cx": float(cx), f"{side}_cy": float(cy)})
        rows.append(row)
    return rows


def _triangulate(tmp_path: Path, calib: Path):
    refs = tmp_path / "refs.csv"
    write_results(refs, _features())
    return CliRunner().invoke(cli, ["triangulate", str(refs), "--calib", str(calib),
                                    "-o", str(tmp_path / "out.csv"), "-q"])


def test_the_right_rig_gives_no_warning(tmp_path):
    res = _triangulate(tmp_path, RIG)
    assert res.exit_code == 0 and res.stderr == "", res.stderr
    assert (tmp_path / "out.csv").read_text().count(",ok,") == 3


def test_a_rig_with_the_baseline_reversed_warns(tmp_path):
    data = yaml.safe_load(RIG.read_text())
    data["T"] = [-t for t in data["T"]]
    flipped = tmp_path / "flipped.yaml"
    flipped.write_text(yaml.safe_dump(data))
    res = _triangulate(tmp_path, flipped)
    assert res.exit_code == 0
    assert res.stderr.strip() == (
        "cgavs: warning: 3 of 3 ok rows put x_Mref behind the cameras (mass_z <= 0; frames "
        f"0, 1, 2): is {flipped} the rig of these images (the sign of T, left and right "
        "swapped)?")
