"""Messages that named the wrong file, the wrong command or nothing useful (red-team s10,
F5 items 1, 3, 5, 6, 7, 8, 9). Each test failed on the code before the fix, except the two
that guard against over-reach (``one_side_word_file...``, ``a_real_glob_still_globs``)."""

from __future__ import annotations

import io
import json
import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner
from test_evaluate import _files, _row, _truth
from test_evaluate_bad_numbers import _sized

from cgavs.cli import cli
from cgavs.errors import InputError
from cgavs.io.image_pairs import find_image_pairs
from cgavs.io.results import read_results

ROBOT = Path(__file__).resolve().parents[1] / "configs" / "robots" / "ptu.yaml"


def _stderr(res) -> list[str]:
    return res.stderr.strip().splitlines()


# --- F5.1: a bad image_w in the results names the results file -------------------------------

@pytest.mark.parametrize("w, h, problem", [
    (0.0, 480.0, "image_w = 0 px is not the size of a camera image (allowed 1..100000)"),
    (-640.0, 480.0, "image_w = -640 px is not the size of a camera image (allowed 1..100000)"),
    (640.5, 480.0, "image_w = 640.5 px is not a whole number of pixels"),
    (None, 480.0, "image_h = 480 but image_w is empty (give both image_w and image_h, or neither)"),
])
def test_a_bad_image_size_in_the_results_names_the_results_file(tmp_path, w, h, problem):
    """Before: 'truth.json: frame 2: truth image 640x480, the results measured in 0x480 images'."""
    truth = _truth(4)
    rows = _sized([_row(x) for x in truth])
    rows[2]["image_w"], rows[2]["image_h"] = w, h
    r, t = _files(tmp_path, truth, rows)
    res = CliRunner().invoke(cli, ["evaluate", r, t, "-q"])
    assert res.exit_code == 1
    assert _stderr(res) == [f"cgavs: error: {r}: frame 2: {problem}"]


# --- F5.3: --match stamp of folder results against MCAP truth stamps --------------------------

def test_match_stamp_of_folder_stamps_says_they_are_matched_to_the_mcap_stamps(tmp_path):
    """Before: 'stamp 0.0 matches no truth frame within 0.05 s; wrong truth file?' (the truth
    was right: the stamps are matched to its mcap_left_stamp, 1.7e9 s)."""
    truth = _truth(4)
    r, t = _files(tmp_path, truth, [_row(x) for x in truth])  # stamps i * 0.1 s, as --fps 10
    res = CliRunner().invoke(cli, ["evaluate", r, t, "--match", "stamp", "-q"])
    assert res.exit_code == 1
    (line,) = _stderr(res)
    assert "wrong truth file" not in line
    assert "matched to the truth's mcap_left_stamp" in line and "--match frame" in line


# --- F5.5: folder layouts ---------------------------------------------------------------------

def _png(path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"\x89PNG\r\n\x1a\n")


def test_a_folder_with_both_layouts_is_an_error_naming_both(tmp_path):
    """Before: the left/, right/ sub-folders were used and the 4 flat pairs ignored silently."""
    for side in ("left", "right"):
        _png(tmp_path / side / "00.png")
        for i in range(4):
            _png(tmp_path / f"{side}{i:02d}.png")
    with pytest.raises(InputError, match="holds left/ and right/ sub-folders and also 4 left and 4 right "
                                         "image files of its own: which are the pairs"):
        find_image_pairs(tmp_path)


def test_one_side_word_file_next_to_the_sub_folders_is_still_fine(tmp_path):
    for side in ("left", "right"):
        _png(tmp_path / side / "00.png")
    _png(tmp_path / "left_preview.png")
    assert len(find_image_pairs(tmp_path).pairs) == 1


def test_a_folder_of_cam0_cam1_is_not_called_empty(tmp_path):
    """Before: 'cam: empty folder'."""
    for cam in ("cam0", "cam1"):
        _png(tmp_path / "cam" / cam / "000.png")
    with pytest.raises(InputError) as err:
        find_image_pairs(tmp_path / "cam")
    msg = err.value.message
    assert msg.startswith("holds only 2 sub-folders (cam0/, cam1/), no files; expected left/ and right/")
    assert f"--left '{tmp_path / 'cam' / 'cam0'}/*' --right '{tmp_path / 'cam' / 'cam1'}/*'" in msg


# --- F5.6: an existing file whose name looks like a glob ---------------------------------------

def test_an_existing_path_with_brackets_is_taken_as_it_is(tmp_path):
    """Before: 'no files match this pattern' ('[1]' read as a character class)."""
    for side in ("L", "R"):
        for i in range(3):
            _png(tmp_path / side / f"img[{i}].png")
    pairs = find_image_pairs(left=str(tmp_path / "L" / "img[1].png"),
                             right=str(tmp_path / "R" / "img[1].png"))
    assert pairs.pairs == ((tmp_path / "L" / "img[1].png", tmp_path / "R" / "img[1].png"),)


def test_a_real_glob_still_globs(tmp_path):
    for side in ("L", "R"):
        for i in range(3):
            _png(tmp_path / side / f"img{i}.png")
    pairs = find_image_pairs(left=str(tmp_path / "L" / "img[01].png"),
                             right=str(tmp_path / "R" / "img[01].png"))
    assert len(pairs.pairs) == 2


# --- F5.7: triangulate --help names dist ----------------------------------------------------------

def test_triangulate_help_says_dist_is_read():
    """Before: '(image_size, K, R, T are used)', while a calibration without dist is refused."""
    text = " ".join(CliRunner().invoke(cli, ["triangulate", "--help"]).output.split())
    assert "image_size, K, dist, R, T" in text


# --- F5.8 / F5.9: stdin ----------------------------------------------------------------------------

class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_evaluate_dash_at_a_terminal_suggests_the_evaluate_pipeline(tmp_path, monkeypatch):
    """Before: '(cgavs estimate ... -o - | cgavs triangulate - ...)', triangulate's hint."""
    truth = _truth(2)
    _r, t = _files(tmp_path, truth, [_row(x) for x in truth])
    monkeypatch.setattr("sys.stdin", _Terminal(""))
    from cgavs.pipelines.evaluate import evaluate_files

    with pytest.raises(InputError, match=r"\| cgavs evaluate - TRUTH\)$"):
        evaluate_files("-", t)
    with pytest.raises(InputError, match=r"\| cgavs triangulate - --calib \.\.\.\)$"):
        read_results("-")


def test_kinematics_reads_q_file_from_stdin(tmp_path):
    """Before: '-: no such file'."""
    shutil.copy(ROBOT, tmp_path / "ptu.yaml")
    res = CliRunner().invoke(cli, ["kinematics", str(tmp_path / "ptu.yaml"), "--q-file", "-", "--json"],
                             input="0.1,0.2\n# a comment\n0.3 0.4\n")
    assert res.exit_code == 0, res.stderr
    objs = json.loads(res.stdout)
    assert [o["q"] for o in objs] == [[0.1, 0.2], [0.3, 0.4]]


def test_kinematics_q_file_errors_from_stdin_name_stdin(tmp_path):
    res = CliRunner().invoke(cli, ["kinematics", str(ROBOT), "--q-file", "-"], input="0.1\n")
    assert res.exit_code == 1
    assert _stderr(res) == ["cgavs: error: stdin: line 1: expected 2 joint values, got 1"]
