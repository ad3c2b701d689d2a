"""``cgavs calibrate`` from the command line: inputs, skips, and bad input.

Bad input ends with exit 1 and exactly one line ``cgavs: error: ...`` on stderr, and a file
already at the output path is left as it was; a bad pair inside a good input is skipped and
reported. Images are rendered from a known rig (tests/test_calibrate_render.py).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from click.testing import CliRunner
from test_calibrate_render import (
    chessboard_outline,
    chessboard_texture,
    default_rig,
    random_poses,
    render,
)

from cgavs.cli import cli
from cgavs.io.calibration import read_calibration

OLD = "old calibration, must survive\n"
BOARD = ["--cols", "9", "--rows", "6", "--square", "0.025", "--jobs", "1"]
QBOARD = [*BOARD, "--quiet"]
REPO_SAMPLE_RIG = Path(__file__).resolve().parents[1] / "sample_data" / "rig.yaml"


@pytest.fixture(scope="module")
def pairs() -> list[tuple[np.ndarray, np.ndarray]]:
    """Eight rendered pairs of a 9x6 chessboard."""
    rig = default_rig()
    tex = chessboard_texture(9, 6, 0.025)
    poses = random_poses(rig, chessboard_outline(9, 6, 0.025), 8, seed=5)
    return [(render(rig, "left", tex, R, t, seed=k), render(rig, "right", tex, R, t, seed=k + 50))
            for k, (R, t) in enumerate(poses)]


def _folder(root: Path, pairs, blank_right: tuple[int, ...] = (), blank_both: tuple[int, ...] = ()
            ) -> Path:
    """``root/left/NN.png`` and ``root/right/NN.png``."""
    for side in ("left", "right"):
        (root / side).mkdir(parents=True, exist_ok=True)
    blank = np.full_like(pairs[0][0], 128)
    for k, (left, right) in enumerate(pairs):
        cv2.imwrite(str(root / "left" / f"{k:02d}.png"), blank if k in blank_both else left)
        cv2.imwrite(str(root / "right" / f"{k:02d}.png"),
                    blank if k in blank_right or k in blank_both else right)
    return root


def _run(args: list[str], out: Path):
    out.write_text(OLD)
    return CliRunner().invoke(cli, ["calibrate", *args, "-o", str(out)])


def _assert_one_line_error(result, out: Path, *fragments: str) -> str:
    """(Runs use --quiet: without a terminal, tqdm's bar would add lines of its own.)"""
    assert result.exit_code == 1, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith("cgavs: error: ")
    assert "Traceback" not in result.output
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    assert out.read_text() == OLD
    return lines[0]


def test_folder_calibrates_and_reports_a_one_sided_pair(tmp_path, pairs) -> None:
    data = _folder(tmp_path / "in", pairs[:7], blank_right=(3,))
    (data / "left" / "notes.txt").write_text("not an image")       # ignored
    cv2.imwrite(str(data / "left" / "99.png"), pairs[7][0])         # no partner: a warning
    out = tmp_path / "calib.yaml"
    result = _run([str(data), *BOARD, "--quiet"], out)
    assert result.exit_code == 0, result.output
    calib = read_calibration(out)
    assert calib.extra["views"]["used"] == 6
    assert calib.extra["views"]["skipped"] == [
        {"pair": "03.png|03.png", "reason": "board in the left image only"}]
    assert calib.extra["warnings"] == ["1 left and 0 right images had no partner and were not used"]
    # without --quiet the skip is reported on stderr, then the summary line
    result = _run([str(data), *BOARD], out)
    err = result.stderr.strip().splitlines()
    assert "cgavs: skipped 03.png|03.png: board in the left image only" in err
    assert err[-1].startswith("calibrated 6 pairs (0 dropped as outliers, 1 skipped)")


def test_globs_and_truncated_or_fake_images(tmp_path, pairs) -> None:
    data = _folder(tmp_path / "in", pairs[:7])
    png = data / "right" / "02.png"
    png.write_bytes(png.read_bytes()[: png.stat().st_size // 2])   # truncated
    (data / "left" / "05.png").write_text("this is text, not a PNG")  # fake image
    out = tmp_path / "calib.yaml"
    result = _run(["--left", str(data / "left" / "*.png"), "--right",
                   str(data / "right" / "*.png"), *BOARD, "--min-pairs", "5"], out)
    assert result.exit_code == 0, result.output
    skipped = read_calibration(out).extra["views"]["skipped"]
    assert [s["pair"] for s in skipped] == ["02.png|02.png", "05.png|05.png"]
    assert "02.png unreadable or corrupt" in skipped[0]["reason"]
    assert "05.png unreadable or corrupt" in skipped[1]["reason"]


def test_no_board_in_any_pair(tmp_path, pairs) -> None:
    small = [(cv2.resize(a, (160, 120)), cv2.resize(b, (160, 120))) for a, b in pairs[:3]]
    data = _folder(tmp_path / "in", small, blank_both=(0, 1, 2))  # small: fast to search
    out = tmp_path / "calib.yaml"
    _assert_one_line_error(_run([str(data), *QBOARD], out), out,
                           "no 9x6 chessboard found in any of the 3 pairs")


def test_no_charuco_board_in_any_pair_names_the_charuco_options(tmp_path, pairs) -> None:
    """The hint names what a ChArUco search depends on beyond --cols/--rows: what they
    count, the dictionary (the one used) and the marker size (before: only '(check --board,
    --cols/--rows)', though a board of another dictionary is never found)."""
    small = [(cv2.resize(a, (160, 120)), cv2.resize(b, (160, 120))) for a, b in pairs[:3]]
    data = _folder(tmp_path / "in", small, blank_both=(0, 1, 2))
    out = tmp_path / "calib.yaml"
    line = _assert_one_line_error(_run([str(data), "--board", "charuco", "--cols", "10", "--rows", "7",
                                        "--square", "0.025", "--marker", "0.018", "--quiet"], out), out)
    assert line == (f"cgavs: error: {data}: no 10x7 ChArUco board found in any of the 3 pairs "
                    "(check --board, --cols/--rows (squares for ChArUco), --dictionary "
                    "(DICT_4X4_50 used), --marker and --legacy (boards of OpenCV < 4.6 with an "
                    "even number of rows))")


def test_too_few_usable_pairs(tmp_path, pairs) -> None:
    data = _folder(tmp_path / "in", pairs[:6], blank_right=(0, 1, 2))
    out = tmp_path / "calib.yaml"
    _assert_one_line_error(_run([str(data), *QBOARD], out), out,
                           "only 3 usable pairs of 6, need at least 5",
                           "board in the left image only")


def test_image_sizes_differ(tmp_path, pairs) -> None:
    data = _folder(tmp_path / "in", pairs[:6])
    small = cv2.resize(pairs[4][1], (320, 240))
    cv2.imwrite(str(data / "right" / "04.png"), small)
    out = tmp_path / "calib.yaml"
    _assert_one_line_error(_run([str(data), *QBOARD], out), out,
                           "04.png: image size 320x240 differs from 640x480")


def test_mcap_input(tmp_path, pairs) -> None:
    from cgavs.io.mcap_write import open_image_mcap

    log = tmp_path / "pairs.mcap"
    with open_image_mcap(log) as w:
        for k, (left, right) in enumerate(pairs[:6]):
            stamp = 1_700_000_000_000_000_000 + k * 100_000_000
            w.write_raw("/cam/left", stamp, left)
            w.write_compressed("/cam/right", stamp, right, fmt="png")
    out = tmp_path / "calib.yaml"
    result = _run([str(log), "--left-topic", "/cam/left", "--right-topic", "/cam/right", *BOARD,
                   "--quiet"], out)
    assert result.exit_code == 0, result.output
    assert read_calibration(out).extra["views"]["used"] == 6
    # an unknown topic is one line
    result = _run([str(log), "--left-topic", "/nope", "--right-topic", "/cam/right", *QBOARD], out)
    _assert_one_line_error(result, out, "/nope")


def test_board_config_file(tmp_path, pairs) -> None:
    data = _folder(tmp_path / "in", pairs[:6])
    cfg = tmp_path / "board.yaml"
    cfg.write_text("type: chessboard\ncols: 9\nrows: 6\nsquare: 0.025\n")
    out = tmp_path / "calib.yaml"
    result = _run([str(data), "--board-config", str(cfg), "--jobs", "1", "--quiet"], out)
    assert result.exit_code == 0, result.output
    board = read_calibration(out).extra["board"]
    assert (board["type"], board["cols"], board["rows"], board["square"]) == (
        "chessboard", 9, 6, 0.025)
    cfg.write_text("type: chessboard\ncols: 9\nrows: 6\nsquare: 0.025\nsqare: 1\n")
    _assert_one_line_error(_run([str(data), "--board-config", str(cfg), "--quiet"], out), out,
                           "board.yaml: sqare: unknown key")
    cfg.write_text("type: charuco\ncols: 7\nrows: 5\nsquare: 0.04\n")
    _assert_one_line_error(_run([str(data), "--board-config", str(cfg), "--quiet"], out), out,
                           "board.yaml: marker: a ChArUco board needs a marker size")
    cfg.write_text("type: checkers\ncols: 7\nrows: 5\nsquare: 0.04\n")
    _assert_one_line_error(_run([str(data), "--board-config", str(cfg), "--quiet"], out), out,
                           "board.yaml: board: unknown board type 'checkers'")


def test_usage_and_missing_input(tmp_path) -> None:
    out = tmp_path / "calib.yaml"
    result = _run(["somewhere", "--rows", "6", "--square", "0.025"], out)
    assert result.exit_code == 2 and "--cols" in result.output
    assert out.read_text() == OLD
    _assert_one_line_error(_run([str(tmp_path / "missing"), *QBOARD], out), out, "missing")
    empty = tmp_path / "empty"
    empty.mkdir()
    _assert_one_line_error(_run([str(empty), *QBOARD], out), out)
    shutil.rmtree(empty)


def test_truncated_mcap_calibrates_from_the_frames_before_the_cut(tmp_path, pairs) -> None:
    from cgavs.io.mcap_write import open_image_mcap

    log = tmp_path / "pairs.mcap"
    with open_image_mcap(log) as w:
        for k, (left, right) in enumerate(pairs):
            stamp = 1_700_000_000_000_000_000 + k * 100_000_000
            w.write_raw("/cam/left", stamp, left)
            w.write_raw("/cam/right", stamp, right)
    data = log.read_bytes()
    log.write_bytes(data[: int(len(data) * 0.85)])       # the last pair(s) and the index lost
    out = tmp_path / "calib.yaml"
    result = _run([str(log), *QBOARD], out)
    assert result.exit_code == 0, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("cgavs: warning: ") and "truncated" in lines[0]
    # the warning names the log (before: 'truncated or corrupt MCAP: ...' without it)
    assert lines[0].startswith(f"cgavs: warning: {log}: truncated or corrupt MCAP"), lines
    calib = read_calibration(out)
    assert 5 <= calib.extra["views"]["used"] < len(pairs)
    assert "truncated" in calib.extra["warnings"][0]
    # cut so early that too few pairs remain: an error, and the old file stays
    log.write_bytes(data[: int(len(data) * 0.3)])
    _assert_one_line_error(_run([str(log), *QBOARD], out), out, "need at least 5", "truncated")


@pytest.mark.parametrize("args, message", [
    (["--left", "l/*.png"], "give INPUT (a folder or an .mcap log) or both --left and --right"),
    ([], "give INPUT (a folder or an .mcap log) or both --left and --right"),
    (["pairs", "--left", "l/*.png", "--right", "r/*.png"], "give INPUT or --left/--right, not both"),
    (["a", "b"], "give one INPUT (a folder of pairs or an .mcap log), got 2: 'a', 'b'"),
])
def test_input_option_mistakes_are_usage_errors(tmp_path, args, message) -> None:
    """Before: exit 1 ('cgavs: error: ...', the code of a bad file), estimate says exit 2."""
    out = tmp_path / "calib.yaml"
    result = _run([*args, *QBOARD], out)
    assert result.exit_code == 2, result.output
    assert f"Error: {message}" in result.stderr
    assert out.read_text() == OLD


@pytest.mark.parametrize("args", [["--square", "1e-300"], ["--square", "1e300"]])
def test_a_square_no_board_has_is_a_usage_error(tmp_path, args, monkeypatch) -> None:
    """Before: exit 1 after the detection, 'OpenCV could not calibrate ... (degenerate board
    poses?)', with numpy overflow warnings (float32 board points)."""
    import cgavs.pipelines.calibrate as pipeline

    def no_work(*a, **k):
        raise AssertionError("detected before the board was checked")

    monkeypatch.setattr(pipeline, "detect_pairs", no_work)
    out = tmp_path / "calib.yaml"
    result = _run(["pairs", "--cols", "9", "--rows", "6", *args, "--quiet"], out)
    assert result.exit_code == 2, result.output
    assert "Error: --square: must be between 1e-06 and 1e+06 (the unit of T, usually metres)" \
        in result.stderr
    assert out.read_text() == OLD


@pytest.mark.parametrize(("extra", "message"), [
    # a square no board has
    ("square: 1.0e+308\n", "square: must be between 1e-06 and 1e+06 (the unit of T, usually "
                           "metres), got 1e+308"),
    # counts must match the board type
    ("square: 0.025\ncounts: squares\n", "counts: cols/rows of a chessboard count inner corners, "
                                         "got 'squares'"),
])
def test_a_bad_board_config_value_names_the_file(tmp_path, extra: str, message: str) -> None:
    cfg = tmp_path / "board.yaml"
    cfg.write_text("type: chessboard\ncols: 9\nrows: 6\n" + extra)
    out = tmp_path / "calib.yaml"
    line = _assert_one_line_error(_run(["pairs", "--board-config", str(cfg), "--quiet"], out), out)
    assert line == f"cgavs: error: {cfg}: {message}"


@pytest.mark.parametrize(("text", "message"), [
    # synth's ChArUco board: cols/rows inner corners, squares_x/y squares; they must agree
    ("type: charuco\ncols: 9\nrows: 6\nsquare: 0.025\nmarker: 0.018\nsquares_x: 10\n"
     "squares_y: 8\n", "squares_y: 8 squares do not go with rows: 6 inner corners (squares_y "
                       "is rows + 1)"),
    ("type: chessboard\ncols: 9\nrows: 6\nsquare: 0.025\nsquares_x: 10\nsquares_y: 7\n",
     "squares_x: squares_x/squares_y describe a ChArUco board (type: charuco), got type chessboard"),
    ("type: charuco\nsquare: 0.025\nmarker: 0.018\nsquares_x: 10\n",
     "squares_y: missing (squares_x is given)"),
])
def test_a_bad_synth_style_charuco_board_config_names_the_file(tmp_path, text: str, message: str
                                                               ) -> None:
    cfg = tmp_path / "truth.yaml"
    cfg.write_text("board:\n" + "".join(f"  {line}\n" for line in text.splitlines()))
    out = tmp_path / "calib.yaml"
    line = _assert_one_line_error(_run(["pairs", "--board-config", str(cfg), "--quiet"], out), out)
    assert line == f"cgavs: error: {cfg}: {message}"


def test_a_charuco_board_config_in_squares_x_y_alone(tmp_path, pairs) -> None:
    """``squares_x/y`` without cols/rows are calibrate's cols/rows (squares); --cols/--rows on
    the command line still win. Checked through the no-board error, which names the size."""
    small = [(cv2.resize(a, (160, 120)), cv2.resize(b, (160, 120))) for a, b in pairs[:3]]
    data = _folder(tmp_path / "in", small, blank_both=(0, 1, 2))
    cfg = tmp_path / "board.yaml"
    cfg.write_text("type: charuco\nsquare: 0.04\nmarker: 0.03\nsquares_x: 7\nsquares_y: 5\n"
                   "dictionary: 5x5_100\n")
    out = tmp_path / "calib.yaml"
    line = _assert_one_line_error(_run([str(data), "--board-config", str(cfg), "--quiet"], out), out)
    assert "no 7x5 ChArUco board found in any of the 3 pairs" in line
    assert "(DICT_5X5_100 used)" in line
    line = _assert_one_line_error(_run([str(data), "--board-config", str(cfg), "--cols", "8",
                                        "--quiet"], out), out)
    assert "no 8x5 ChArUco board found in any of the 3 pairs" in line


def test_an_earlier_calibration_is_a_board_config(tmp_path, pairs) -> None:
    """Before: the calibration file itself ('R: unknown key') and its board: section alone
    ('counts: unknown key', the note calibrate writes) were refused, though docs/calibrate.md
    says a calibration's board: section works."""
    data = _folder(tmp_path / "in", pairs[:6])
    first = tmp_path / "first.yaml"
    assert _run([str(data), *QBOARD], first).exit_code == 0
    section = tmp_path / "section.yaml"
    section.write_text(yaml.safe_dump({"board": read_calibration(first).extra["board"]}))
    for cfg in (first, section):
        out = tmp_path / "again.yaml"
        result = _run([str(data), "--board-config", str(cfg), "--jobs", "1", "--quiet"], out)
        assert result.exit_code == 0, result.output
        assert read_calibration(out).extra["board"] == read_calibration(first).extra["board"]


def test_a_calibration_without_a_board_as_board_config(tmp_path) -> None:
    """Before: 'R: unknown key (known keys: cols, ...)', as if the file were a bad board config."""
    rig = REPO_SAMPLE_RIG
    out = tmp_path / "calib.yaml"
    line = _assert_one_line_error(_run(["pairs", "--board-config", str(rig), "--quiet"], out), out)
    assert line == (f"cgavs: error: {rig}: board: a calibration without a board: section (from "
                    "'cgavs synth rig'?); give a board config or --cols/--rows/--square")


def test_the_same_images_for_both_cameras_are_refused(tmp_path, pairs) -> None:
    """``--left`` and ``--right`` naming the same images give a rig of no baseline (4.9e-10 m):
    before, exit 0 with that calibration (only a 'looks swapped' warning), which estimate and
    triangulate then accepted."""
    data = _folder(tmp_path / "in", pairs[:6])
    glob = str(data / "left" / "*.png")
    out = tmp_path / "calib.yaml"
    res = _run(["--left", glob, "--right", glob, *QBOARD], out)
    _assert_one_line_error(res, out, "the two cameras are", "m apart (less than 1 % of a 0.025 m board "
                           "square)", "the same images for both cameras?")


@pytest.mark.parametrize("px", [2, 8, 12])
@pytest.mark.parametrize("board", [[], ["--board", "charuco", "--cols", "10", "--rows", "7",
                                           "--marker", "0.018"]])
def test_images_too_small_for_a_board_are_a_clean_error(tmp_path, pairs, px, board) -> None:
    """Before: 'unexpected error: OpenCV ... (-215:Assertion failed) blockSize % 2 == 1 &&
    blockSize > 1 in function 'adaptiveThreshold'' for images under 16 px."""
    small = [(cv2.resize(a, (px, px)), cv2.resize(b, (px, px))) for a, b in pairs[:5]]
    data = _folder(tmp_path / "in", small)
    out = tmp_path / "calib.yaml"
    res = _run([str(data), *QBOARD, *board], out)
    _assert_one_line_error(res, out, "found in any of the 5 pairs")


def test_a_log_damaged_before_its_first_pair_says_so(tmp_path):
    """Before: 'no image pairs found' for a log whose only chunk fails its CRC (estimate said
    'truncated or corrupt MCAP ... CRCValidationError' for the same file)."""
    log = tmp_path / "flip.mcap"
    data = bytearray((Path(__file__).parent / "data" / "io_sources" / "opencv_stereo_jpeg_2pairs.mcap")
                     .read_bytes())
    data[len(data) // 2:len(data) // 2 + 4] = b"\xde\xad\xbe\xef"
    log.write_bytes(bytes(data))
    out = tmp_path / "calib.yaml"
    res = CliRunner(env={"CGAVS_DEBUG": None}).invoke(
        cli, ["calibrate", str(log), "--cols", "9", "--rows", "6", "--square", "0.025", "-o", str(out)])
    assert res.exit_code == 1
    lines = res.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"cgavs: error: {log}: truncated or corrupt MCAP: read "
                                                   "stopped after 0 frames"), lines
    assert not out.exists()


def test_a_square_given_in_millimetres_gets_a_warning(tmp_path, pairs) -> None:
    """Before: '--square 25' (mm for m) calibrated a 114 m baseline without a word, and every
    3D result downstream was 1000x too large."""
    data = _folder(tmp_path / "in", pairs[:6])
    out = tmp_path / "calib.yaml"
    res = _run([str(data), "--cols", "9", "--rows", "6", "--square", "25", "--quiet"], out)
    assert res.exit_code == 0, res.output
    warning = ("a board square of 25 m: --square is in metres (a 25 mm square is 0.025); the baseline "
               "and every 3D result scale with it")
    assert res.stderr.splitlines() == [f"cgavs: warning: {warning}"]
    assert read_calibration(out).extra["warnings"] == [warning]
    res = _run([str(data), "--cols", "9", "--rows", "6", "--square", "0.025", "--quiet"], out)
    assert res.exit_code == 0 and res.stderr == ""
