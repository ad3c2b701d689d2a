"""Calibration against synthetic truth: a known rig renders chessboard and ChArUco views.

Targets (issue 4): focal lengths and principal point within 0.5 %, baseline within 0.5 %,
rotation within 0.1 degrees, stereo RMS below 0.3 px.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from test_calibrate_render import (
    charuco_texture,
    chessboard_outline,
    chessboard_texture,
    default_rig,
    random_poses,
    render,
    truth_corners,
)

from cgavs.errors import InputError
from cgavs.pipelines.calibrate import (
    CalibrateOptions,
    PairDetection,
    calibrate_detections,
    detect_pairs,
)
from cgavs.pipelines.calibrate_solve import View, find_outliers, solve
from cgavs.vision.board import BoardDetection, BoardSpec, charuco_board

RIG = default_rig()


class Frame:
    """The fields of a StereoFrame the pipeline reads."""

    def __init__(self, index: int, left: np.ndarray, right: np.ndarray) -> None:
        self.index, self.left, self.right = index, left, right
        self.left_name, self.right_name = f"l{index:02d}.png", f"r{index:02d}.png"
        self.error = None
        self.ok = True


def _frames(tex, outline, n: int, seed: int) -> list[Frame]:
    poses = random_poses(RIG, outline, n, seed=seed)
    return [Frame(k, render(RIG, "left", tex, R, t, seed=2 * k),
                  render(RIG, "right", tex, R, t, seed=2 * k + 1))
            for k, (R, t) in enumerate(poses)]


@pytest.fixture(scope="module")
def chess() -> tuple[BoardSpec, list[PairDetection], tuple[int, int]]:
    spec = BoardSpec("chessboard", 9, 6, 0.025)
    frames = _frames(chessboard_texture(9, 6, 0.025), chessboard_outline(9, 6, 0.025), 12, 7)
    found = detect_pairs(frames, spec, jobs=1)
    return spec, list(found.pairs), found.image_size


def _rotation_error_deg(R: np.ndarray, R_true: np.ndarray) -> float:
    return float(np.degrees(np.linalg.norm(cv2.Rodrigues(R @ R_true.T)[0])))


def _check_truth(calib, rms_limit: float = 0.3) -> None:
    for cam, K_true in ((calib.left, RIG.K_left), (calib.right, RIG.K_right)):
        rel = np.abs(cam.K[[0, 1, 0, 1], [0, 1, 2, 2]] / K_true[[0, 1, 0, 1], [0, 1, 2, 2]] - 1)
        assert rel.max() < 0.005, rel
    base_true = float(np.linalg.norm(RIG.T))
    assert abs(calib.baseline / base_true - 1) < 0.005
    assert _rotation_error_deg(calib.R, RIG.R) < 0.1
    assert calib.extra["rms"] < rms_limit
    # the right camera centre in the left frame, -R^T T, against the rig's truth
    np.testing.assert_allclose(calib.right_centre, -RIG.R.T @ RIG.T, atol=0.005 * base_true)


def test_chessboard_recovers_the_rig(chess) -> None:
    spec, dets, size = chess
    assert size == RIG.size
    assert all(not p.skip for p in dets)
    calib, solution, skipped = calibrate_detections(dets, size, spec, CalibrateOptions())
    _check_truth(calib)
    assert skipped == [] and solution.warnings == ()
    assert calib.extra["views"]["used"] == 12 - len(solution.dropped)
    # the joint refinement never loses against fixed intrinsics
    assert calib.extra["rms"] <= calib.extra["rms_fixed_intrinsics"] + 1e-12


def test_rational_model_also_recovers_the_rig(chess) -> None:
    spec, dets, size = chess
    calib, _, _ = calibrate_detections(dets, size, spec, CalibrateOptions(dist_model="rational"))
    assert calib.left.dist.size == 8 and calib.right.dist.size == 8
    _check_truth(calib)


def test_outlier_view_is_dropped_with_its_reason(chess) -> None:
    spec, dets, size = chess
    rng = np.random.default_rng(0)
    bad = dets[4]
    noisy = BoardDetection(bad.right.corners + rng.normal(0, 1.0, bad.right.corners.shape),
                           bad.right.ids, bad.right.method, bad.right.image_size)
    dets = [*dets[:4], PairDetection(bad.index, bad.name, bad.left, noisy), *dets[5:]]
    calib, solution, _ = calibrate_detections(dets, size, spec, CalibrateOptions())
    assert [d.name for d in solution.dropped] == [bad.name]
    assert "right" in solution.dropped[0].reason and "median" in solution.dropped[0].reason
    assert calib.extra["views"]["dropped"][0]["pair"] == bad.name
    _check_truth(calib)


def test_swapped_cameras_are_reported(chess) -> None:
    spec, dets, size = chess
    swapped = [PairDetection(p.index, p.name, p.right, p.left) for p in dets]
    calib, solution, _ = calibrate_detections(swapped, size, spec, CalibrateOptions())
    assert calib.T[0] > 0 and calib.right_centre[0] < 0
    assert len(solution.warnings) == 1 and "swapped" in solution.warnings[0]
    assert calib.extra["warnings"] == list(solution.warnings)


def test_find_outliers_threshold() -> None:
    errors = np.array([[0.2, 0.2], [0.21, 0.19], [0.19, 0.7], [0.2, 0.2], [0.2, 0.21]])
    (row, reason, ratio), = find_outliers(errors, factor=3.0)
    assert row == 2 and reason.startswith("right camera 0.70 px > 3 x median 0.20 px")
    assert find_outliers(errors * 0.1, factor=3.0) == []  # all below the 0.1 px floor


def test_charuco_partial_views_recover_the_rig() -> None:
    """ChArUco 7x5 squares; the poses let up to a third of the board leave the image, so
    many views are partial and the cameras see different corner subsets."""
    spec = BoardSpec("charuco", 7, 5, 0.04, marker=0.03, dictionary="DICT_4X4_50")
    tex = charuco_texture(charuco_board(spec), 0.04)
    # an outline smaller than the board: views may cut off the board's edges
    outline = np.array([[0.07, 0.06, 0], [0.21, 0.06, 0], [0.21, 0.14, 0], [0.07, 0.14, 0]])
    frames = _frames(tex, outline, 10, 11)
    found = detect_pairs(frames, spec, jobs=1)
    dets, size = found.pairs, found.image_size
    full = spec.n_corners
    used = [p for p in dets if not p.skip]
    assert len(used) >= 8
    partial = [p for p in used if p.left.n < full or p.right.n < full]
    assert len(partial) >= 2, [(p.left.n, p.right.n) for p in used]
    calib, _, _ = calibrate_detections(dets, size, spec, CalibrateOptions())
    _check_truth(calib)
    assert calib.extra["board"]["type"] == "charuco"


def test_degenerate_views_give_an_error_not_a_calibration() -> None:
    """Five copies of one fronto-parallel, perspective-free view: OpenCV 'converges' to an
    absurd camera (RMS ~1e11 px); that must be refused."""
    spec = BoardSpec("chessboard", 9, 6, 1.0)
    obj = spec.object_points()
    img = obj[:, :2] * 30 + 100
    views = [View(f"v{k}", obj, img, obj, img + [50, 0], obj, img, img + [50, 0])
             for k in range(5)]
    with pytest.raises(InputError, match="stereo RMS .* px over 2 px"):
        solve(views, (640, 480))


def test_views_from_cgavs_synth_calibration_recover_their_truth(tmp_path) -> None:
    """A second, independent renderer (owner 6's ``cgavs synth calibration``, with uneven
    lighting and partly visible boards): calibrate its views and compare with truth.yaml;
    the only pairs skipped are the ones truth.yaml marks as partial."""
    from click.testing import CliRunner

    from cgavs.cli import cli
    from cgavs.io.calibration import calibration_from_dict, read_calibration
    from cgavs.io.config import load_yaml

    runner = CliRunner()
    rig, views, out = tmp_path / "rig.yaml", tmp_path / "views", tmp_path / "calib.yaml"
    assert runner.invoke(cli, ["synth", "rig", str(rig), "--quiet"]).exit_code == 0
    result = runner.invoke(cli, ["synth", "calibration", str(views), "--rig", str(rig),
                                 "--views", "8", "--seed", "1", "--quiet"])
    assert result.exit_code == 0, result.output
    result = runner.invoke(cli, ["calibrate", str(views), "--cols", "9", "--rows", "6",
                                 "--square", "0.025", "--jobs", "1", "--quiet", "-o", str(out)])
    assert result.exit_code == 0, result.output
    truth = load_yaml(views / "truth.yaml")
    true_rig = calibration_from_dict(truth["rig"])
    calib = read_calibration(out)
    for cam, ref in ((calib.left, true_rig.left), (calib.right, true_rig.right)):
        idx = ([0, 1, 0, 1], [0, 1, 2, 2])
        assert np.abs(cam.K[idx] / ref.K[idx] - 1).max() < 0.005
    assert abs(calib.baseline / true_rig.baseline - 1) < 0.005
    assert _rotation_error_deg(calib.R, true_rig.R) < 0.1
    assert calib.extra["rms"] < 0.3
    partial = {Path(v["left_image"]).name for v in truth["views"] if v["partial"]}
    skipped = {s["pair"].split("|")[0] for s in calib.extra["views"]["skipped"]}
    assert skipped <= partial
    assert calib.extra["views"]["used"] >= 5


@pytest.mark.parametrize(("cols", "rows"), [(9, 6), (7, 7)])
def test_align_pair_undoes_every_re_reading_of_the_grid(cols: int, rows: int) -> None:
    """The right view read from another corner (turned or mirrored id grid; quarter turns
    only for a square board) is put back in the left view's order."""
    from cgavs.vision.board import _grid_orders, align_pair

    spec = BoardSpec("chessboard", cols, rows, 0.025)
    (R_b, t_b), = random_poses(RIG, chessboard_outline(cols, rows, 0.025), 1, seed=9)
    obj = spec.object_points()
    left = BoardDetection(truth_corners(RIG, "left", obj, R_b, t_b), np.arange(obj.shape[0]),
                          "classic", RIG.size)
    right_true = truth_corners(RIG, "right", obj, R_b, t_b)
    orders = _grid_orders(cols, rows)
    assert len(orders) == (8 if cols == rows else 4)
    for k, order in enumerate(orders):
        right = BoardDetection(right_true[order], left.ids, "classic", RIG.size)
        fixed, changed = align_pair(left, right, spec)
        np.testing.assert_array_equal(fixed.corners, right_true)
        assert changed == (k != 0)


def test_charuco_views_from_cgavs_synth_calibrate_with_their_truth_as_board_config(tmp_path) -> None:
    """The documented round trip for ChArUco (as for chessboards): ``calibrate VIEWS
    --board-config VIEWS/truth.yaml``. synth's ``board:`` section counts inner corners
    (cols 9, rows 6) and gives ``squares_x/y`` (10 x 7) and its dictionary (5x5_100); it was
    refused with ``squares_x: unknown key``, and calibrate's own defaults (DICT_4X4_50) find
    no board in these views."""
    from click.testing import CliRunner

    from cgavs.cli import cli
    from cgavs.io.calibration import calibration_from_dict, read_calibration
    from cgavs.io.config import load_yaml

    runner = CliRunner()
    rig, views, out = tmp_path / "rig.yaml", tmp_path / "views", tmp_path / "calib.yaml"
    assert runner.invoke(cli, ["synth", "rig", str(rig), "--quiet"]).exit_code == 0
    result = runner.invoke(cli, ["synth", "calibration", str(views), "--rig", str(rig),
                                 "--board", "charuco", "--views", "6", "--seed", "5", "--quiet"])
    assert result.exit_code == 0, result.output
    result = runner.invoke(cli, ["calibrate", str(views), "--board-config", str(views / "truth.yaml"),
                                 "--jobs", "1", "--quiet", "-o", str(out)])
    assert result.exit_code == 0, result.output
    calib = read_calibration(out)
    assert calib.extra["board"] == {"type": "charuco", "cols": 10, "rows": 7, "square": 0.025,
                                    "counts": "squares", "marker": 0.018,
                                    "dictionary": "DICT_5X5_100", "legacy": False}
    true_rig = calibration_from_dict(load_yaml(views / "truth.yaml")["rig"])
    for cam, ref in ((calib.left, true_rig.left), (calib.right, true_rig.right)):
        idx = ([0, 1, 0, 1], [0, 1, 2, 2])
        assert np.abs(cam.K[idx] / ref.K[idx] - 1).max() < 0.01
    assert abs(calib.baseline / true_rig.baseline - 1) < 0.01
    assert _rotation_error_deg(calib.R, true_rig.R) < 0.2
    assert calib.extra["views"]["used"] >= 5


@pytest.mark.parametrize("given", ["dict_6x6_250", "DICT_6X6_250", "6x6_250", "Dict_6x6_250"])
def test_dictionary_names_in_any_letter_case(given) -> None:
    """Before: 'dict_6x6_250' became 'DICT_DICT_6X6_250' (unknown ArUco dictionary)."""
    import cv2

    spec = BoardSpec("charuco", 7, 5, 0.04, marker=0.03, dictionary=given)
    assert spec.dictionary == "DICT_6X6_250" and hasattr(cv2.aruco, spec.dictionary)


def test_spread_subset_is_evenly_spaced() -> None:
    from cgavs.pipelines.calibrate import spread_subset

    assert spread_subset(list(range(10)), 4) == [0, 3, 6, 9]
    assert spread_subset(list(range(5)), 9) == [0, 1, 2, 3, 4]
    assert spread_subset(list(range(200)), 100)[::33] == [0, 66, 133, 199]
    assert len(spread_subset(list(range(250)), 100)) == 100


def test_max_pairs_solves_from_an_evenly_spaced_subset(tmp_path) -> None:
    """Red-team round 5: the solve grows with the cube of the views (208 views: 56 s), with no
    cap. --max-pairs (100 by default) solves from an evenly spaced subset and says so; the
    calibration still recovers the truth."""
    from click.testing import CliRunner

    from cgavs.cli import cli
    from cgavs.io.calibration import calibration_from_dict, read_calibration
    from cgavs.io.config import load_yaml

    runner = CliRunner()
    rig, views = tmp_path / "rig.yaml", tmp_path / "views"
    assert runner.invoke(cli, ["synth", "rig", str(rig), "--quiet"]).exit_code == 0
    res = runner.invoke(cli, ["synth", "calibration", str(views), "--rig", str(rig), "--views", "12",
                              "--seed", "3", "--quiet"])
    assert res.exit_code == 0, res.output
    out = tmp_path / "calib.yaml"
    res = runner.invoke(cli, ["calibrate", str(views), "--cols", "9", "--rows", "6", "--square", "0.025",
                              "--jobs", "1", "--max-pairs", "6", "-q", "-o", str(out)])
    assert res.exit_code == 0, res.output
    calib = read_calibration(out)
    assert calib.extra["views"]["used"] <= 6
    note = [w for w in calib.extra["warnings"] if "evenly spaced" in w]
    assert len(note) == 1 and note[0].startswith("solved from 6 of the ")
    assert f"cgavs: warning: {note[0]}" in res.stderr.splitlines()
    truth = calibration_from_dict(load_yaml(views / "truth.yaml")["rig"])
    assert abs(calib.baseline / truth.baseline - 1) < 0.01
    res = runner.invoke(cli, ["calibrate", str(views), "--cols", "9", "--rows", "6", "--square", "0.025",
                              "--max-pairs", "4", "-o", str(tmp_path / "x.yaml")])
    assert res.exit_code == 1 and "--max-pairs 4 is below --min-pairs 5" in res.stderr
