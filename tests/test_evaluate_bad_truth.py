"""``cgavs evaluate`` with a hand-edited truth.json or results file: one error line naming the
file, never an 'unexpected' error, a silently wrong score or a numpy warning. Each test failed
on the code before the fix."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import pytest
from click.testing import CliRunner
from test_evaluate import _files, _row, _truth

from cgavs.cli import cli


def _error(tmp_path, truth, *args: str) -> str:
    """The one stderr line of ``evaluate`` on ``truth`` and matching results (exit 1)."""
    r, t = _files(tmp_path, truth, [_row(x) for x in _truth(len(truth))])
    res = CliRunner(env={"CGAVS_DEBUG": None}).invoke(cli, ["evaluate", r, t, "-q", *args])
    lines = res.stderr.splitlines()
    assert res.exit_code == 1 and len(lines) == 1, (res.exit_code, res.stderr)
    assert lines[0].startswith(f"cgavs: error: {t}: "), lines
    return lines[0].removeprefix(f"cgavs: error: {t}: ")


@pytest.mark.parametrize("key, value, message", [
    # before: 'unexpected ValueError: could not convert string to float'
    ("axis_length", "long", "frame 0: axis_length: expected a positive number, got 'long'"),
    # before: 'unexpected ValueError: setting an array element with a sequence'
    ("axis_length", [1, 2], "frame 0: axis_length: expected a positive number, got [1, 2]"),
    # before: exit 0, frame 0 scored a 3D failure (its threshold was negative)
    ("axis_length", -0.1, "frame 0: axis_length: expected a positive number, got -0.1"),
    # before: exit 0, true/false read as 1/0
    ("axis_dir", [True, False, False], "frame 0: axis_dir: expected 3 finite numbers, got true/false"),
    # before: exit 0, the 2D success of frame 0 silently failed
    ("image_size", [0, 0], "frame 0: image_size: expected [width, height] > 0, got [0, 0]"),
    # before: 'unexpected ValueError' with --match stamp
    ("mcap_left_stamp", "x", "frame 0: mcap_left_stamp: expected a number (seconds) or null, "
                             "got 'x'"),
    ("mcap_dropped", "no", "frame 0: mcap_dropped: expected true/false or null, got 'no'"),
])
def test_a_bad_truth_value_is_one_line(tmp_path, key, value, message):
    truth = _truth(3)
    truth[0][key] = value
    assert _error(tmp_path, truth, "--match", "stamp") == message


def test_a_null_axis_length_is_still_allowed(tmp_path):
    truth = _truth(3)
    truth[0]["axis_length"] = None
    r, t = _files(tmp_path, truth, [_row(x) for x in truth])
    res = CliRunner().invoke(cli, ["evaluate", r, t, "--json", "-q"])
    assert res.exit_code == 0 and json.loads(res.stdout)["success_rate"] is None


def test_every_frame_dropped_with_match_by_stamp(tmp_path):
    """Before: 'unexpected ValueError: attempt to get argmin of an empty sequence'."""
    truth = _truth(3)
    for t in truth:
        t["mcap_dropped"] = True
    assert _error(tmp_path, truth, "--match", "stamp") == (
        "every frame is marked mcap_dropped: no frame to match by stamp")


def test_no_stamps_to_match_by_names_the_truth_file(tmp_path):
    """Before: 'cgavs: error: truth: matching by stamp ...', not naming the file."""
    truth = _truth(3)
    for t in truth:
        del t["stamp"], t["mcap_left_stamp"]
    assert _error(tmp_path, truth, "--match", "stamp") == (
        "matching by stamp needs 'mcap_left_stamp' or 'stamp' in every frame")


def test_an_infinite_result_value_gives_no_numpy_warning(tmp_path):
    """Before: 'RuntimeWarning: invalid value encountered in cos' lines on stderr. (An inf is
    no value: since session 8 the frame left out of the left line statistics is named.)"""
    truth = _truth(3)
    rows = [_row(x) for x in truth]
    rows[1]["left_theta"] = float("inf")
    r, t = _files(tmp_path, truth, rows)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = CliRunner().invoke(cli, ["evaluate", r, t, "--json", "-q"])
    assert res.exit_code == 0
    assert res.stderr.splitlines() == [
        f"cgavs: warning: {r}: 1 frame with status ok has no usable left line (left_theta, left_r; "
        "frame 1): counted as detected, not as left 2D successes, left out of the left line error "
        "statistics"]
    assert [str(w.message) for w in caught] == []
    report = json.loads(res.stdout)  # strict JSON: no Infinity
    assert report["per_frame"][1]["left_angle_deg"] is None


def test_a_truth_file_with_a_byte_order_mark_reads(tmp_path):
    """Before: 'not a JSON truth file: Unexpected UTF-8 BOM (decode using utf-8-sig)'."""
    truth = _truth(3)
    r, t = _files(tmp_path, truth, [_row(x) for x in truth])
    Path(t).write_bytes(b"\xef\xbb\xbf" + Path(t).read_bytes())
    res = CliRunner().invoke(cli, ["evaluate", r, t, "--json", "-q"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["detected"] == 3


def test_null_optional_values_are_allowed(tmp_path):
    truth = _truth(3)
    truth[0].update(mcap_dropped=None, stamp=None, axis_length=None)
    r, t = _files(tmp_path, truth, [_row(x) for x in _truth(3)])
    res = CliRunner().invoke(cli, ["evaluate", r, t, "--json", "-q"])
    assert res.exit_code == 0, res.output


def _stamp_error(tmp_path, truth, stamps) -> str:
    r, t = _files(tmp_path, truth, [_row(x, stamp=s) for x, s in zip(truth, stamps, strict=True)])
    res = CliRunner(env={"CGAVS_DEBUG": None}).invoke(cli, ["evaluate", r, t, "-q", "--match", "stamp"])
    assert res.exit_code == 1 and len(res.stderr.splitlines()) == 1, res.stderr
    return res.stderr.strip().removeprefix(f"cgavs: error: {r}: ")


def test_folder_stamps_of_another_frame_rate_suggest_fps(tmp_path):
    """An image folder estimated without ``--fps`` has stamps ``frame / 1``; the truth's are 0.1 s
    apart. Before: '... matches no truth frame within 0.05 s; wrong truth file?'."""
    # a null mcap_left_stamp falls back to stamp (0, 0.1, 0.2, 0.3; before: "matching by stamp
    # needs 'mcap_left_stamp' or 'stamp' in every frame")
    truth = [{**t, "mcap_left_stamp": None} for t in _truth(4)]
    assert _stamp_error(tmp_path, truth, [0.0, 1.0, 2.0, 3.0]) == (
        "frame 1: stamp 1.0 matches no truth frame within 0.05 s; the rows are 1 s apart, the truth "
        "frames 0.1 s: for an image folder, rerun cgavs estimate with --fps 10")


def test_stamps_of_the_right_rate_but_shifted_blame_the_truth_file(tmp_path):
    truth = [{**t, "mcap_left_stamp": None} for t in _truth(4)]
    assert _stamp_error(tmp_path, truth, [5.0, 5.1, 5.2, 5.3]) == (
        "frame 0: stamp 5.0 matches no truth frame within 0.05 s; wrong truth file?")


@pytest.mark.parametrize("fmt", ["csv", "jsonl", "one-row jsonl"])
def test_a_results_file_given_as_truth_says_so(tmp_path, fmt):
    """Before: 'not a JSON truth file: Expecting value: line 1 column 1 (char 0)', which does not
    say that the arguments are most likely swapped (the mirror of a truth given as RESULTS)."""
    from cgavs.io.results import write_results

    rows = [_row(x) for x in _truth(2)]
    name = "r.csv" if fmt == "csv" else "r.jsonl"
    results = tmp_path / name
    write_results(results, rows[:1] if fmt == "one-row jsonl" else rows)
    res = CliRunner(env={"CGAVS_DEBUG": None}).invoke(cli, ["evaluate", str(results), str(results), "-q"])
    assert res.exit_code == 1
    [line] = res.stderr.splitlines()
    assert line.startswith(f"cgavs: error: {results}: not a JSON truth file: ")
    assert line.endswith("(evaluate takes RESULTS, then TRUTH)"), line


def test_an_unknown_status_in_the_results_gets_a_warning(tmp_path):
    """Before: 'garbage' statuses gave 0 % detection with no word."""
    rows = [_row(x) for x in _truth(2)]
    rows[0]["status"] = "garbage"
    r, t = _files(tmp_path, _truth(2), rows)
    res = CliRunner().invoke(cli, ["evaluate", r, t, "-q"])
    assert res.exit_code == 0, res.output
    assert (f"cgavs: warning: {r}: 1 row with a status cgavs does not write (e.g. 'garbage' in frame 0): "
            "counted as failed frames, their 3D columns unused") in res.stderr.splitlines()
