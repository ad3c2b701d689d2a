"""``cgavs synth calibration``: OpenCV's own board detectors find the corners where the truth says.

The truth corners are ``cv2.projectPoints`` of the board corners with the rig's distortion;
the images are ray cast through ``cv2.undistortPoints`` rays of every subpixel. The
detectors (``findChessboardCorners`` + ``cornerSubPix``, ``CharucoDetector``) know neither.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from cgavs.cli import cli
from cgavs.io.calibration import calibration_from_dict, write_calibration
from cgavs.synth.rig import random_rig

CRIT = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 50, 1e-4)


@pytest.fixture(scope="module")
def rig_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("rig") / "rig.yaml"
    write_calibration(p, random_rig(4))
    return p


def _render(tmp_path, rig_file, board, views):
    out = tmp_path / board
    res = CliRunner().invoke(cli, ["synth", "calibration", str(out), "--rig", str(rig_file),
                                   "--board", board, "--views", str(views), "--seed", "2", "-q"])
    assert res.exit_code == 0, res.output
    return out, yaml.safe_load((out / "truth.yaml").read_text())


def test_chessboard_corners_within_0_3_px(tmp_path, rig_file):
    out, truth = _render(tmp_path, rig_file, "chessboard", 3)   # one of them partial
    assert truth["board"] == {"type": "chessboard", "cols": 9, "rows": 6, "square": 0.025}
    rig = calibration_from_dict(truth["rig"])
    assert np.allclose(rig.T, random_rig(4).T)
    found = 0
    for view in truth["views"]:
        for side in ("left", "right"):
            grey = cv2.imread(str(out / view[f"{side}_image"]), cv2.IMREAD_GRAYSCALE)
            ok, corners = cv2.findChessboardCorners(grey, (9, 6))
            if view["partial"]:
                assert min(view["left_visible"], view["right_visible"]) < 54
                continue
            assert ok, (view["index"], side)
            corners = cv2.cornerSubPix(grey, corners, (5, 5), (-1, -1), CRIT).reshape(-1, 2)
            want = np.array(view[f"{side}_corners"], float)
            err = min(np.abs(corners - want).max(), np.abs(corners[::-1] - want).max())  # 180 deg order
            assert err < 0.3, (view["index"], side, err)
            found += 1
    assert found >= 4


def test_charuco_corners_within_0_3_px(tmp_path, rig_file):
    out, truth = _render(tmp_path, rig_file, "charuco", 2)
    b = truth["board"]
    board = cv2.aruco.CharucoBoard((b["squares_x"], b["squares_y"]), b["square"], b["marker"],
                                   cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_5X5_100))
    assert np.allclose(board.getChessboardCorners(), truth["object_points"])
    errors = []
    for view in truth["views"]:
        for side in ("left", "right"):
            grey = cv2.imread(str(out / view[f"{side}_image"]), cv2.IMREAD_GRAYSCALE)
            corners, ids, _, _ = cv2.aruco.CharucoDetector(board).detectBoard(grey)
            assert ids is not None and len(ids) >= 10
            corners = cv2.cornerSubPix(grey, corners.astype(np.float32), (3, 3), (-1, -1), CRIT)
            for c, i in zip(corners.reshape(-1, 2), ids.ravel(), strict=True):
                want = view[f"{side}_corners"][int(i)]
                assert want is not None
                errors.append(np.abs(c - want).max())
    errors = np.array(errors)
    assert np.percentile(errors, 95) < 0.3 and np.median(errors) < 0.1, (np.median(errors), errors.max())
