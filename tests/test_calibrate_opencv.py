"""Real data no one here made: OpenCV's 13 stereo chessboard pairs (tests/data/opencv_stereo),
and six pairs of the Barry-Liang set whose left/right look swapped (tests/data/barryliang_stereo).

Oracle: plain OpenCV (``calibrateCamera`` per camera, then ``stereoCalibrate`` with fixed
intrinsics) on the same detections, computed in the test, and the reference figures of
../shared/data/README.md (fx 533.3 / 538.1 px, baseline 3.33 squares).
"""

from __future__ import annotations

from itertools import islice
from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from cgavs.cli import cli
from cgavs.io.calibration import dump_calibration, read_calibration
from cgavs.io.sources import open_stereo_source
from cgavs.pipelines.calibrate import CalibrateOptions, calibrate_detections, detect_pairs
from cgavs.vision.board import BoardSpec

DATA = Path(__file__).parent / "data" / "opencv_stereo"
SWAPPED = Path(__file__).parent / "data" / "barryliang_stereo"
SPEC = BoardSpec("chessboard", 9, 6, 1.0)


@pytest.fixture(scope="module")
def detections():
    with open_stereo_source(DATA) as source:
        found = detect_pairs(source, SPEC, jobs=2, expected=len(source))
    return found.pairs, found.image_size


def _plain_opencv(dets, size):
    obj = [SPEC.object_points().astype(np.float32)] * len(dets)
    left = [p.left.corners.astype(np.float32) for p in dets]
    right = [p.right.corners.astype(np.float32) for p in dets]
    _, K1, d1, _, _ = cv2.calibrateCamera(obj, left, size, None, None)
    _, K2, d2, _, _ = cv2.calibrateCamera(obj, right, size, None, None)
    rms, K1, d1, K2, d2, R, T, _, _ = cv2.stereoCalibrate(
        obj, left, right, K1, d1, K2, d2, size, flags=cv2.CALIB_FIX_INTRINSIC)
    return rms, K1, K2, R, T.ravel()


def test_all_pairs_detected_in_two_processes(detections) -> None:
    dets, size = detections
    assert size == (640, 480) and len(dets) == 13
    assert all(not p.skip and p.left.n == 54 and p.right.n == 54 for p in dets)
    # the same corners in one process
    with open_stereo_source(DATA) as source:
        frames = list(islice(source, 3))
    serial = detect_pairs(frames, SPEC, jobs=1).pairs
    for a, b in zip(serial, dets[:3], strict=False):
        np.testing.assert_array_equal(a.left.corners, b.left.corners)
        np.testing.assert_array_equal(a.right.corners, b.right.corners)


def test_no_worse_than_plain_opencv_on_the_same_detections(detections) -> None:
    dets, size = detections
    rms_cv, K1, K2, R_cv, T_cv = _plain_opencv(dets, size)
    calib, solution, _ = calibrate_detections(dets, size, SPEC, CalibrateOptions())
    assert calib.extra["rms"] <= rms_cv + 1e-9
    assert abs(calib.baseline / np.linalg.norm(T_cv) - 1) < 0.01
    assert np.degrees(np.linalg.norm(cv2.Rodrigues(calib.R @ R_cv.T)[0])) < 0.5
    # the published reference figures (plain OpenCV, classic detector)
    assert calib.left.fx == pytest.approx(533.3, rel=0.005)
    assert calib.right.fx == pytest.approx(538.1, rel=0.005)
    assert calib.baseline == pytest.approx(3.33, rel=0.01)
    assert calib.right_centre[0] > 0 and solution.warnings == ()


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    """One ``cgavs calibrate`` run in one process, with a report."""
    tmp = tmp_path_factory.mktemp("cli")
    out, report = tmp / "calib.yaml", tmp / "report"
    result = CliRunner().invoke(cli, ["calibrate", str(DATA), "--cols", "9", "--rows", "6",
                                      "--square", "0.025", "--jobs", "1", "--report",
                                      str(report), "-o", str(out)])
    return result, out, report


def test_cli_writes_a_calibration_that_round_trips(cli_run) -> None:
    result, out, report = cli_run
    assert result.exit_code == 0, result.output
    summary = result.stderr.strip().splitlines()[-1]
    assert summary.startswith("calibrated 13 pairs") and "stereo" in summary
    text = out.read_text()
    calib = read_calibration(out)
    assert dump_calibration(calib) == text  # exact round trip, byte for byte
    assert calib.baseline == pytest.approx(3.33 * 0.025, rel=0.01)  # square size sets the unit
    assert calib.extra["views"]["used"] == 13
    assert len(calib.extra["per_view"]) == 13
    np.testing.assert_array_equal(calib.extra["right_centre"], calib.right_centre)
    for name in ("per_view_errors.png", "coverage.png", "rectified.png"):
        assert (report / name).stat().st_size > 1000


def test_motor_moves_right_camera_points_into_the_left_frame(tmp_path, cli_run) -> None:
    """The written motor M satisfies down(M up(x_r) ~M) = R^T (x_r - T), checked with the
    file's own R and T on points expressed first in the left frame (X_r = R X_l + T).
    The file comes from two worker processes and must equal the one-process file byte for
    byte (same input and options, same bytes)."""
    from cgavs import cga

    out = tmp_path / "calib.yaml"
    result = CliRunner().invoke(cli, ["calibrate", str(DATA), "--cols", "9", "--rows", "6",
                                      "--square", "0.025", "--jobs", "2", "--quiet", "-o",
                                      str(out)])
    assert result.exit_code == 0, result.output
    assert result.stderr == ""
    assert out.read_bytes() == cli_run[1].read_bytes()
    calib = read_calibration(out)
    motor = calib.extra["motor"]
    values = np.zeros(32)
    for blade, c in zip(motor["blades"], motor["coefficients"], strict=True):
        values[cga.BLADE_INDEX[blade]] = c
    M = cga.Multivector(values)
    rng = np.random.default_rng(1)
    X_l = rng.uniform(-0.5, 0.5, (20, 3)) + [0, 0, 1.0]
    X_r = X_l @ calib.R.T + calib.T
    back = cga.down(M(cga.up(X_r)))
    np.testing.assert_allclose(back, X_l, atol=1e-9)
    # and the right camera centre (origin of the right frame) lands at -R^T T
    np.testing.assert_allclose(cga.down(M(cga.up(np.zeros(3)))), calib.right_centre, atol=1e-12)


def test_swapped_real_rig_is_reported(tmp_path) -> None:
    out = tmp_path / "calib.yaml"
    result = CliRunner().invoke(cli, ["calibrate", str(SWAPPED), "--cols", "9", "--rows", "6",
                                      "--square", "1", "--quiet", "-o", str(out)])
    assert result.exit_code == 0, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("cgavs: warning: the right camera is to the "
                                                   "LEFT") and "swapped" in lines[0]
    calib = read_calibration(out)
    assert calib.T[0] > 0 and calib.right_centre[0] < 0
    assert calib.extra["warnings"] == [lines[0].removeprefix("cgavs: warning: ")]
    assert calib.extra["rms"] < 0.3


def test_a_board_that_never_moved_is_refused_and_the_earlier_file_kept(tmp_path) -> None:
    """Before: six noisy copies of one real pair calibrated with exit 0, RMS 0.11 px, no warning,
    and fx 296 px for the right camera (538 in truth), a baseline 2.3x too long. Poses that do
    not constrain the camera leave the focal length uncertain by several percent (the real 13
    pairs: 0.08 %); the result is refused."""
    rng = np.random.default_rng(0)
    frozen = tmp_path / "frozen"
    frozen.mkdir()
    for side in ("left", "right"):
        image = cv2.imread(str(DATA / f"{side}03.jpg")).astype(float)
        for i in range(1, 7):
            noisy = np.clip(image + rng.normal(0.0, 2.0, image.shape), 0, 255).astype(np.uint8)
            cv2.imwrite(str(frozen / f"{side}0{i}.png"), noisy)
    out = tmp_path / "calib.yaml"
    out.write_text("earlier\n")
    result = CliRunner(env={"CGAVS_DEBUG": None}).invoke(
        cli, ["calibrate", str(frozen), "--cols", "9", "--rows", "6", "--square", "0.025", "-o", str(out)])
    assert result.exit_code == 1
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"cgavs: error: {frozen}: "), lines
    assert "the 6 views do not pin down the focal length (+-" in lines[0]
    assert lines[0].endswith("%, more than 1 %): the board is in (almost) the same pose in every view; "
                             "tilt it and move it about between views"), lines
    assert out.read_text() == "earlier\n"
