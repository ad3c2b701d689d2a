"""``cgavs triangulate`` on 2D columns no image can have given (a hand-edited or damaged file).
Before: ``left_cx = 1e308`` triangulated into an ``ok`` row of nonsense (mass 0.58 m off the
axis), and ``left_r = 1e308`` printed numpy overflow warnings."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from click.testing import CliRunner
from test_triangulate_warnings import RIG, _features

from cgavs.cli import cli
from cgavs.io.calibration import read_calibration
from cgavs.io.results import write_results
from cgavs.vision.stereo import StereoRig, triangulate


@pytest.mark.parametrize("key, value, allowed", [
    ("left_cx", 1e308, "-640..1280"), ("right_cy", -500.0, "-480..960"),
    ("left_r", 1e308, "-1600..1600"), ("right_r", -1700.0, "-1600..1600"),
])
def test_positions_outside_any_image_are_refused(tmp_path, key, value, allowed):
    rows = _features()
    rows[1][key] = value
    refs, out = tmp_path / "refs.csv", tmp_path / "out.csv"
    write_results(refs, rows)
    out.write_text("earlier\n")
    res = CliRunner(env={"CGAVS_DEBUG": None}).invoke(
        cli, ["triangulate", str(refs), "--calib", str(RIG), "-o", str(out), "-q"])
    assert res.exit_code == 1
    assert res.stderr.splitlines() == [f"cgavs: error: {refs}: frame 1: {key} = {value:g} px is outside "
                                       f"any 640x480 image (allowed {allowed})"]
    assert out.read_text() == "earlier\n"


def test_positions_near_the_border_still_triangulate(tmp_path):
    rows = _features()
    rows[0]["left_cx"], rows[0]["left_cy"] = -600.0, 900.0  # off the image, within one size of it
    refs, out = tmp_path / "refs.csv", tmp_path / "out.csv"
    write_results(refs, rows)
    res = CliRunner().invoke(cli, ["triangulate", str(refs), "--calib", str(RIG), "-o", str(out), "-q"])
    assert res.exit_code == 0, res.output


def test_the_geometry_of_a_line_at_the_float_limit_has_no_warnings():
    """The library call (no range check there): an overflowing line is degenerate, silently."""
    rig = StereoRig.from_calibration(read_calibration(RIG))
    rows = _features(1)[0]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ref = triangulate(rig, [[rows["left_theta"], 1e308]], [[rows["right_theta"], rows["right_r"]]],
                          [[rows["left_cx"], rows["left_cy"]]], [[rows["right_cx"], rows["right_cy"]]])
    assert ref.status[0] == "degenerate_planes" and np.isnan(ref.axis[0]).all()


@pytest.mark.parametrize("stamp", [1.7e18, 1e300, 1.845e10])
def test_stamps_beyond_an_mcap_log_time_are_refused_for_mcap_output(tmp_path, stamp):
    """Before: 'unexpected error: argument out of range' (mcap's uint64 writer) for stamps in
    nanoseconds, 'unexpected OverflowError' for 1e300. CSV output keeps any finite stamp."""
    rows = _features()
    rows[1]["stamp"] = stamp
    refs, out = tmp_path / "refs.csv", tmp_path / "out.mcap"
    write_results(refs, rows)
    out.write_bytes(b"earlier")
    res = CliRunner(env={"CGAVS_DEBUG": None}).invoke(
        cli, ["triangulate", str(refs), "--calib", str(RIG), "-o", str(out), "-q"])
    assert res.exit_code == 1
    assert res.stderr.splitlines() == [
        f"cgavs: error: {refs}: frame 1: stamp {stamp:g} s is beyond an MCAP log time (at most 1.845e+10 s: "
        "uint64 nanoseconds; stamps in nanoseconds?); write CSV or JSONL, or convert the stamps to seconds"]
    assert out.read_bytes() == b"earlier"
    csv_out = tmp_path / "o.csv"
    res = CliRunner().invoke(cli, ["triangulate", str(refs), "--calib", str(RIG), "-o", str(csv_out), "-q"])
    assert res.exit_code == 0, res.output


def test_the_largest_mcap_stamp_is_written(tmp_path):
    rows = _features()
    rows[-1]["stamp"] = 1.8e10  # the last row: the stamps stay in order
    refs, out = tmp_path / "refs.csv", tmp_path / "out.mcap"
    write_results(refs, rows)
    res = CliRunner().invoke(cli, ["triangulate", str(refs), "--calib", str(RIG), "-o", str(out), "-q"])
    assert res.exit_code == 0, res.output


def test_an_unknown_status_gets_a_warning(tmp_path):
    """Before: a status cgavs does not write ('garbage') silently made the row a failure and
    emptied its 3D columns (exit 0, no word)."""
    rows = _features()
    rows[1]["status"] = "garbage"
    refs, out = tmp_path / "refs.csv", tmp_path / "out.csv"
    write_results(refs, rows)
    res = CliRunner().invoke(cli, ["triangulate", str(refs), "--calib", str(RIG), "-o", str(out), "-q"])
    assert res.exit_code == 0, res.output
    assert res.stderr.splitlines() == [
        f"cgavs: warning: {refs}: 1 row with a status cgavs does not write (e.g. 'garbage' in frame 1): "
        "counted as failed frames, their 3D columns unused"]


@pytest.mark.parametrize("change, message", [
    ({1: -10.0}, "frame 1: stamp -10 s is negative: an MCAP log time is at least 0; write CSV or JSONL"),
    ({1: None}, "frame 1: no stamp; an MCAP output needs one per row (its log time): write CSV or JSONL"),
    ({0: 5.0, 1: 4.0}, "frame 1: stamp 4 s is before the previous row's (5 s, frame 0): an MCAP log is in "
                       "time order; sort the rows by stamp, or write CSV or JSONL"),
])
def test_stamps_that_cannot_be_mcap_log_times_are_refused(tmp_path, change, message):
    """Before: negative or empty stamps became log times of a few nanoseconds (the frame
    number), and rows out of stamp order came back sorted through the index (another order
    than the CSV of the same run); exit 0 each time."""
    rows = _features()
    for k, stamp in change.items():
        rows[k]["stamp"] = stamp
    refs, out = tmp_path / "refs.csv", tmp_path / "out.mcap"
    write_results(refs, rows)
    res = CliRunner(env={"CGAVS_DEBUG": None}).invoke(
        cli, ["triangulate", str(refs), "--calib", str(RIG), "-o", str(out), "-q"])
    assert res.exit_code == 1
    assert res.stderr.splitlines() == [f"cgavs: error: {refs}: {message}"]
    assert not out.exists()
