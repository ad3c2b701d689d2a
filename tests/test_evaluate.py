"""``cgavs evaluate`` on hand-made results with known errors, and its input checks."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from cgavs.cli import cli
from cgavs.io.results import write_results

W, H = 640, 480
C0 = np.array([(W - 1) / 2, (H - 1) / 2])


def _line(p1, p2):
    """(theta, r) through two pixels, written out here independently of cgavs.synth."""
    e = np.subtract(p2, p1)
    n = np.array([e[1], -e[0]]) / np.hypot(*e)
    if n[1] < 0 or (n[1] == 0 and n[0] < 0):
        n = -n
    return [float(np.arctan2(n[1], n[0])), float(n @ (np.asarray(p1) - C0))]


def _truth(n=4):
    out = []
    for i in range(n):
        seg = np.array([[300.0 + 10 * i, 100.0], [340.0 - 5 * i, 380.0]])
        ends = np.array([[0.01 * i, -0.08, 0.6], [0.01 * i + 0.02, 0.08, 0.62]])
        d = (ends[1] - ends[0]) / np.linalg.norm(ends[1] - ends[0])
        c = ends.mean(0) + 0.01 * d
        out.append({"frame": i, "stamp": i * 0.1, "mcap_left_stamp": 1.7e9 + i * 0.1,
                    "mcap_dropped": False, "axis_point": c.tolist(), "axis_dir": d.tolist(),
                    "mass_centre": c.tolist(), "axis_ends": ends.tolist(),
                    "axis_length": float(np.linalg.norm(ends[1] - ends[0])),
                    "left_line": _line(*seg), "right_line": _line(*(seg - [40, 0])),
                    "left_segment": seg.tolist(), "right_segment": (seg - [40, 0]).tolist(),
                    "image_size": [W, H]})
    return out


def _perp(d):
    p = np.cross(d, [0.0, 0.0, 1.0])
    return p / np.linalg.norm(p)


def _rot(d, axis, deg):
    """Rodrigues rotation of d about a unit axis."""
    a = np.radians(deg)
    return d * np.cos(a) + np.cross(axis, d) * np.sin(a) + axis * (axis @ d) * (1 - np.cos(a))


def _row(t, *, left_rot=0.0, right_flip=False, mass_shift=(0.0, 0.0), axis_rot=0.0,
         axis_flip=False, status="ok", stamp=None):
    th, _r = t["left_line"]
    m = np.mean(t["left_segment"], axis=0)
    th_l = th + np.radians(left_rot)               # turned about the segment midpoint
    r_l = float(np.array([np.cos(th_l), np.sin(th_l)]) @ (m - C0))
    th_r, r_r = t["right_line"]
    if right_flip:                                   # the same line, other representation
        th_r, r_r = th_r + np.pi, -r_r
    d = np.array(t["axis_dir"])
    q = _perp(d)
    x = np.array(t["mass_centre"]) + mass_shift[0] * q + mass_shift[1] * d
    a = _rot(d, q, axis_rot) * (-1 if axis_flip else 1)
    return {"frame": t["frame"], "stamp": t["stamp"] if stamp is None else stamp, "status": status,
            "left_theta": th_l, "left_r": r_l, "left_score": 1.0, "right_theta": th_r, "right_r": r_r,
            "right_score": 1.0, "mass_x": x[0], "mass_y": x[1], "mass_z": x[2],
            "axis_dx": a[0], "axis_dy": a[1], "axis_dz": a[2]}


def _files(tmp_path, truth, rows, fmt="csv"):
    tp = tmp_path / "truth.json"
    tp.write_text(json.dumps(truth))
    rp = tmp_path / f"refs.{fmt}"
    write_results(rp, rows, fmt)
    return str(rp), str(tp)


def _run(*args):
    return CliRunner().invoke(cli, ["evaluate", *args])


@pytest.mark.parametrize("fmt", ["csv", "jsonl"])
def test_known_errors_are_scored_exactly(tmp_path, fmt):
    truth = _truth(4)
    rows = [
        _row(truth[0], left_rot=2.0, right_flip=True, mass_shift=(0.005, 0.0), axis_rot=3.0),
        _row(truth[1], left_rot=-2.0, mass_shift=(0.0, 0.010), axis_rot=3.0, axis_flip=True),
        _row(truth[2], left_rot=2.0, right_flip=True, mass_shift=(0.005, 0.0), axis_rot=3.0),
        _row(truth[3], status="no_object_left"),
    ]
    res = _run(*_files(tmp_path, truth, rows, fmt), "--json", "-q")
    assert res.exit_code == 0, res.output
    rep = json.loads(res.output)
    assert rep["frames"] == 4 and rep["detected"] == 3
    assert rep["detection_rate"] == pytest.approx(0.75)
    m = rep["metrics"]
    assert m["left_angle_deg"]["n"] == 3
    assert m["left_angle_deg"]["median"] == pytest.approx(2.0, abs=1e-9)
    assert m["left_angle_deg"]["p95"] == pytest.approx(2.0, abs=1e-9)
    assert m["left_offset_px"]["p95"] == pytest.approx(0.0, abs=1e-9)
    assert m["right_angle_deg"]["p95"] == pytest.approx(0.0, abs=1e-6)     # (theta+pi, -r) is the same line
    assert m["right_offset_px"]["p95"] == pytest.approx(0.0, abs=1e-9)
    assert m["axis_angle_deg"]["median"] == pytest.approx(3.0, abs=1e-9)    # axis sign does not matter
    per = {f["frame"]: f for f in rep["per_frame"]}
    assert per[0]["mass_to_axis_mm"] == pytest.approx(5.0, abs=1e-9)
    assert per[0]["mass_to_centre_mm"] == pytest.approx(5.0, abs=1e-9)
    assert per[1]["mass_to_axis_mm"] == pytest.approx(0.0, abs=1e-9)
    assert per[1]["mass_to_centre_mm"] == pytest.approx(10.0, abs=1e-9)
    assert per[3]["detected"] is False and per[3]["left_angle_deg"] is None
    assert rep["success_rate"] == pytest.approx(0.75)
    # the table names the numbers too
    table = _run(*_files(tmp_path, truth, rows, fmt), "-q").output
    assert "detection    75.0 %" in table and "left line angle (deg)" in table


def test_success_rule_thresholds(tmp_path):
    truth = _truth(4)
    L = truth[0]["axis_length"]
    rows = [
        _row(truth[0], left_rot=9.5, axis_rot=9.5),                  # inside 10 deg
        _row(truth[1], left_rot=10.5, axis_rot=10.5),                # outside 10 deg
        _row(truth[2], mass_shift=(0.19 * L, 0.0)),                  # centre within 0.2 L
        _row(truth[3], mass_shift=(0.21 * L, 0.0)),                  # centre beyond 0.2 L
    ]
    rep = json.loads(_run(*_files(tmp_path, truth, rows), "--json", "-q").output)
    assert [f["success_3d"] for f in rep["per_frame"]] == [True, False, True, False]
    assert rep["success_rate_left_2d"] == pytest.approx(0.75)         # only frame 1 fails in 2D


def test_match_by_stamp_with_dropped_frame(tmp_path):
    truth = _truth(4)
    truth[2]["mcap_dropped"] = True
    rows = [_row(t, left_rot=1.0, stamp=t["mcap_left_stamp"] + 0.002) for t in truth if t["frame"] != 2]
    for k, r in enumerate(rows):
        r["frame"] = k                               # an MCAP source numbers the pairs it found
    rep = json.loads(_run(*_files(tmp_path, truth, rows), "--json", "-q").output)
    assert rep["matched_by"] == "stamp" and rep["frames"] == 3 and rep["detected"] == 3
    assert [f["frame"] for f in rep["per_frame"]] == [0, 1, 3]
    assert rep["metrics"]["left_angle_deg"]["median"] == pytest.approx(1.0, abs=1e-9)


def _one_line_error(res, *words):
    assert res.exit_code == 1
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("cgavs: error: "), res.output
    for w in words:
        assert w in lines[0], lines[0]


def test_mismatched_truth_gives_clear_errors(tmp_path):
    truth = _truth(4)
    rows = [_row(t) for t in truth]
    # fewer truth frames than results (wrong truth file)
    r, t = _files(tmp_path, truth[:3], rows)
    _one_line_error(_run(r, t), "frame 3 is not in the truth")
    # fewer results than truth frames
    r, t = _files(tmp_path, truth, rows[:3])
    _one_line_error(_run(r, t), "3 result rows but 4 truth frames", "missing 3")
    ok = _run(r, t, "--allow-missing", "--json", "-q")
    assert ok.exit_code == 0 and json.loads(ok.output)["detection_rate"] == pytest.approx(0.75)
    # a truth entry without a required key
    bad = [dict(x) for x in truth]
    del bad[1]["axis_dir"]
    r, t = _files(tmp_path, bad, rows)
    _one_line_error(_run(r, t), "truth.json", "entry 1", "axis_dir")
    # a truth line of the wrong shape
    bad = [dict(x) for x in truth]
    bad[0]["left_line"] = [0.1]
    r, t = _files(tmp_path, bad, rows)
    _one_line_error(_run(r, t), "left_line")
    # a results file without a required column
    (tmp_path / "short.csv").write_text("frame,stamp,status,left_theta\n0,0,ok,0.1\n")
    _one_line_error(_run(str(tmp_path / "short.csv"), t), "short.csv", "missing column")
    # not a truth file at all
    (tmp_path / "junk.json").write_text("{\"a\": 1}")
    _one_line_error(_run(r, str(tmp_path / "junk.json")), "junk.json")


def test_results_of_another_truth_get_a_warning(tmp_path):
    """Lines 40 deg off in both cameras on every frame: the frames match (same count) but the
    results cannot be estimates of this truth: one warning line, the scores still printed."""
    truth = _truth(4)
    rows = [_row(t, left_rot=40.0) for t in truth]
    for r in rows:
        r["right_theta"] += np.radians(40.0)
    files = _files(tmp_path, truth, rows)
    res = CliRunner().invoke(cli, ["evaluate", *files, "-o", str(tmp_path / "rep.txt")])
    assert res.exit_code == 0, res.output
    warns = [ln for ln in res.output.splitlines() if "warning" in ln]
    assert len(warns) == 1 and files[1] in warns[0] and "40 / 40 deg" in warns[0]
    good = _run(*_files(tmp_path, truth, [_row(t, left_rot=2.0) for t in truth]), "-o", str(tmp_path / "r2"))
    assert good.exit_code == 0 and "warning" not in good.output
