"""``cgavs evaluate`` on numbers no rig can produce, a truth of another image size, a truth
file given as RESULTS and ``ok`` rows without usable values (red team, session 8: V7, V8,
V11, V12, V13). Each test failed on the code before the fix."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import pytest
from click.testing import CliRunner
from test_evaluate import _files, _row, _truth
from test_evaluate_bad_truth import _error

from cgavs.cli import cli
from cgavs.errors import InputError
from cgavs.io.results import read_results
from cgavs.pipelines.evaluate import evaluate_pairs, format_table

#: A numpy warning is an error here (pytest would otherwise catch it before stderr does).
pytestmark = pytest.mark.filterwarnings("error")


def _invoke(*args: str):
    return CliRunner(env={"CGAVS_DEBUG": None}).invoke(cli, ["evaluate", *args])


def _sized(rows: list[dict], w: float = 640.0, h: float = 480.0) -> list[dict]:
    """``rows`` with ``image_w, image_h`` as estimate writes them."""
    return [{**r, "image_w": w, "image_h": h} for r in rows]


# --- V7: implausible truth numbers ------------------------------------------------------------

@pytest.mark.parametrize("key, value, message", [
    # before: exit 0, numpy 'overflow encountered in multiply', frame 0 left out of x_Mref's n
    ("axis_point", [1e200, 0.0, 0.6],
     "frame 0: axis_point[0] = 1e+200 m is not plausible for any rig (allowed -1e+06..1e+06 m)"),
    ("mass_centre", [1e308, 1e308, 1e308],
     "frame 0: mass_centre[0] = 1e+308 m is not plausible for any rig (allowed -1e+06..1e+06 m)"),
    ("axis_dir", [0.0, 1e308, 1e308],
     "frame 0: axis_dir[1] = 1e+308 is not plausible for any rig (allowed -1e+06..1e+06)"),
    ("axis_ends", [[0.0, 0.0, 0.6], [0.0, 0.0, -2e6]],
     "frame 0: axis_ends[1][2] = -2e+06 m is not plausible for any rig (allowed -1e+06..1e+06 m)"),
    ("axis_length", 1e300,
     "frame 0: axis_length = 1e+300 m is not plausible for any rig (allowed 0..1e+06 m)"),
    # the same bounds as triangulate's for 2D columns (a 640x480 truth)
    ("left_line", [1.0, 1e300],
     "frame 0: left_line[1] = 1e+300 px is outside any 640x480 image (allowed -1600..1600)"),
    ("right_segment", [[300.0, 100.0], [300.0, 1000.0]],
     "frame 0: right_segment[1][1] = 1000 px is outside any 640x480 image (allowed -480..960)"),
])
def test_implausible_truth_numbers_are_refused(tmp_path, key, value, message):
    truth = _truth(4)
    truth[0][key] = value
    assert _error(tmp_path, truth) == message


def test_a_truth_without_image_size_is_bounded_by_the_largest_image(tmp_path):
    """No ``image_size``: the largest image a calibration may have (100000 px a side)."""
    truth = _truth(3)
    for t in truth:
        del t["image_size"]
    truth[1]["left_line"] = [1.0, -1e9]
    assert _error(tmp_path, truth) == ("frame 1: left_line[1] = -1e+09 px is outside any "
                                       "100000x100000 image (allowed -282843..282843)")


# --- V7 / V8: implausible results numbers ---------------------------------------------------

@pytest.mark.parametrize("key, value, message", [
    # before: exit 0, numpy overflow warnings, frame 0 left out of a metric
    ("mass_x", 1e300, "frame 0: mass_x = 1e+300 m is not plausible for any rig "
                      "(allowed -1e+06..1e+06 m)"),
    ("axis_dz", -1e300, "frame 0: axis_dz = -1e+300 is not plausible for any rig "
                        "(allowed -1e+06..1e+06)"),
    # before: exit 0, a 300-digit p95 in the table
    ("left_r", 1e300, "frame 0: left_r = 1e+300 px is outside any 640x480 image "
                      "(allowed -1600..1600)"),
    ("right_cx", 5000.0, "frame 0: right_cx = 5000 px is outside any 640x480 image "
                         "(allowed -640..1280)"),
])
def test_implausible_result_numbers_are_refused(tmp_path, key, value, message):
    truth = _truth(4)
    rows = _sized([_row(t) for t in truth])
    rows[0][key] = value
    r, t = _files(tmp_path, truth, rows)
    report = tmp_path / "report.txt"
    report.write_text("earlier\n")
    res = _invoke(r, t, "-q", "-o", str(report))
    assert res.exit_code == 1
    assert res.stderr.splitlines() == [f"cgavs: error: {r}: {message}"]
    assert report.read_text() == "earlier\n"


def test_results_without_image_size_take_the_truth_image_size(tmp_path):
    truth = _truth(3)
    rows = [_row(t) for t in truth]  # (no image_w, image_h columns)
    rows[2]["right_r"] = -2000.0
    r, t = _files(tmp_path, truth, rows)
    res = _invoke(r, t, "-q")
    assert res.exit_code == 1
    assert res.stderr.splitlines() == [f"cgavs: error: {r}: frame 2: right_r = -2000 px is outside "
                                       "any 640x480 image (allowed -1600..1600)"]


def test_an_implausible_image_size_of_the_results_is_refused(tmp_path):
    truth = _truth(3)
    for t in truth:
        del t["image_size"]
    rows = _sized([_row(t) for t in truth])
    rows[1]["image_w"] = 1e300
    r, t = _files(tmp_path, truth, rows)
    res = _invoke(r, t, "-q")
    assert res.exit_code == 1
    assert res.stderr.splitlines() == [f"cgavs: error: {r}: frame 1: image_w = 1e+300 px is not the "
                                       "size of a camera image (allowed 1..100000)"]


def test_the_metrics_never_print_numpy_warnings():
    """The library call (no range checks there): overflowing values give no value, silently."""
    truth = _truth(2)
    rows = [_row(t) for t in truth]
    rows[0].update(mass_x=1e300, axis_dx=1e300)
    truth[1]["axis_point"] = [1e200, 0.0, 0.0]
    truth[1]["mass_centre"] = [1e308, 1e308, 1e308]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        report = evaluate_pairs(list(zip(truth, rows, strict=True)))
    assert report["detected"] == 2


def _report(median: float, p95: float) -> dict:
    """A report as :func:`evaluate_pairs` returns it, with every metric ``(4, median, p95)``."""
    keys = ("left_angle_deg", "left_offset_px", "right_angle_deg", "right_offset_px",
            "axis_angle_deg", "mass_to_axis_mm", "mass_to_centre_mm")
    return {"frames": 4, "results": 4, "matched_by": "frame", "detected": 4, "detection_rate": 1.0,
            "success_rate": 1.0, "success_rate_left_2d": 1.0, "success_rate_right_2d": 1.0,
            "success_rule": "rule", "metrics": {k: {"n": 4, "median": median, "p95": p95} for k in keys}}


def test_the_table_never_prints_hundreds_of_digits():
    """Before: ``left line offset (px)  4  0.532  8499999999999997472256...`` (300 digits)."""
    table = format_table(_report(0.532, 8.5e299))
    assert "left line offset (px)             4      0.532 8.500e+299" in table.splitlines()
    ordinary = format_table(_report(0.5321, 999999.9994))
    assert "left line offset (px)             4      0.532 999999.999" in ordinary.splitlines()
    assert "left line offset (px)             4 -1.000e+06  1.000e+06" in \
        format_table(_report(-1e6, 1e6)).splitlines()


# --- V11: a truth file given as RESULTS ----------------------------------------------------

@pytest.mark.parametrize("indent", [None, 1])
def test_a_truth_file_given_as_results_says_so(tmp_path, indent):
    """Before: 'line 1: invalid JSON: Expecting value' (pretty-printed, as synth writes it) or
    'line 1: expected a JSON object' (on one line)."""
    truth = _truth(3)
    r, t = _files(tmp_path, truth, [_row(x) for x in truth])
    Path(t).write_text(json.dumps(truth, indent=indent))
    res = _invoke(t, r, "-q")
    assert res.exit_code == 1
    assert res.stderr.splitlines() == [
        f"cgavs: error: {t}: a JSON list, not a results file (one JSON object per line); is it a "
        "truth file? (evaluate takes RESULTS, then TRUTH)"]


def test_a_truth_file_as_simulate_references_says_so(tmp_path):
    from test_simulate_cli import _ptu_cfg

    truth = tmp_path / "truth.json"
    truth.write_text(json.dumps(_truth(2), indent=1))
    res = CliRunner(env={"CGAVS_DEBUG": None}).invoke(
        cli, ["simulate", str(_ptu_cfg(tmp_path)), "--references", str(truth), "-o", str(tmp_path / "o")])
    assert res.exit_code == 1
    assert res.stderr.splitlines() == [f"cgavs: error: {truth}: a JSON list, not a results file "
                                       "(one JSON object per line); is it a truth file?"]


@pytest.mark.parametrize("text, message", [
    ("[\n 1,\n 2\n]\n", "a JSON list, not a results file (one JSON object per line)"),
    ('{\n "frame": 0,\n "status": "ok"\n}\n',
     "a JSON object over 4 lines, not a results file (one JSON object per line)"),
    # still as before: not one JSON document
    ('{"frame": 0, "stamp": 0}\n{"frame": 1,\n', "line 2: invalid JSON: Expecting property name "
                                                 "enclosed in double quotes"),
    ("[\n 1,\n", "line 1: invalid JSON: Expecting value"),
])
def test_one_json_document_is_not_read_as_a_bad_line(tmp_path, text, message):
    p = tmp_path / "r.jsonl"
    p.write_text(text)
    with pytest.raises(InputError) as err:
        read_results(p, required=("frame",))
    assert err.value.message == message


# --- V12: image sizes -------------------------------------------------------------------------

def test_a_truth_of_another_image_size_is_refused(tmp_path):
    """Before: exit 0, frame 0's left offset 63 px instead of 0 (another image centre)."""
    truth = _truth(4)
    truth[1]["image_size"] = [320, 240]
    r, t = _files(tmp_path, truth, _sized([_row(x) for x in _truth(4)]))
    res = _invoke(r, t, "-q")
    assert res.exit_code == 1
    assert res.stderr.splitlines() == [f"cgavs: error: {t}: frame 1: truth image 320x240, the results "
                                       "measured in 640x480 images (image_w, image_h)"]


def test_results_of_another_image_size_are_refused(tmp_path):
    truth = _truth(4)
    rows = [_row(x) for x in truth]
    rows = _sized(rows[:2]) + _sized(rows[2:], 320.0, 240.0)
    r, t = _files(tmp_path, truth, rows)
    res = _invoke(r, t, "-q")
    assert res.exit_code == 1
    assert res.stderr.splitlines() == [f"cgavs: error: {t}: frame 2: truth image 640x480, the results "
                                       "measured in 320x240 images (image_w, image_h)"]


def test_results_without_image_columns_are_not_checked(tmp_path):
    truth = _truth(4)
    truth[0]["image_size"] = [320, 240]
    r, t = _files(tmp_path, truth, [_row(x) for x in _truth(4)])
    res = _invoke(r, t, "-q")
    assert res.exit_code == 0, res.output


# --- V13: ok rows without usable values ---------------------------------------------------------

def test_ok_rows_without_usable_3d_values_get_a_warning(tmp_path):
    """Before: 'detection 100.0 % (4/4)' and '3D axis angle (deg)  3 ...' without a word."""
    truth = _truth(5)
    rows = [_row(t) for t in truth]
    rows[1].update(axis_dx=0.0, axis_dy=0.0, axis_dz=0.0)
    rows[0]["mass_y"] = None
    rows[3]["mass_x"] = None
    rows[4]["status"] = "no_object_left"
    rows[4]["mass_x"] = None  # (not ok: not expected to have 3D values)
    r, t = _files(tmp_path, truth, rows)
    expected = [
        f"{r}: 1 frame with status ok has no usable 3D axis (axis_dx, axis_dy, axis_dz; frame 1): "
        "counted as detected, not as 3D successes, left out of the 3D axis angle error statistics",
        f"{r}: 2 frames with status ok have no usable x_Mref (mass_x, mass_y, mass_z; frames 0, 3): "
        "counted as detected, not as 3D successes, left out of the x_Mref distance statistics"]
    for args in ((), ("--json",)):
        res = _invoke(r, t, "-q", *args)
        assert res.exit_code == 0, res.output
        assert res.stderr.splitlines() == [f"cgavs: warning: {w}" for w in expected]
    report = json.loads(res.stdout)
    assert report["warnings"] == expected
    assert report["detected"] == 4 and report["success_rate"] == pytest.approx(1 / 5)
    m = report["metrics"]
    assert (m["axis_angle_deg"]["n"], m["mass_to_axis_mm"]["n"], m["left_angle_deg"]["n"]) == (3, 2, 4)


def test_ok_rows_without_a_line_get_a_warning(tmp_path):
    truth = _truth(8)
    rows = [_row(t) for t in truth]
    for i in range(7):
        rows[i]["right_r"] = None
    r, t = _files(tmp_path, truth, rows)
    res = _invoke(r, t, "-q")
    assert res.exit_code == 0, res.output
    assert res.stderr.splitlines() == [
        f"cgavs: warning: {r}: 7 frames with status ok have no usable right line (right_theta, "
        "right_r; frames 0, 1, 2, 3, 4, ...): counted as detected, not as right 2D successes, left "
        "out of the right line error statistics"]
