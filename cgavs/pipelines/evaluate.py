"""``cgavs evaluate``: score estimate results (CSV/JSONL) against a ``truth.json``.

Truth: a ``truth.json`` (:mod:`cgavs.io.truth`: its format, and the checks of every value,
including the numbers no rig can produce). A truth ``image_size`` must equal the matched row's
``image_w, image_h`` where both are given (:func:`check_image_sizes`).

Result numbers no rig can produce are refused too (a damaged or hand-edited file; they
overflowed into numpy warnings and frames left out of a metric without a word): a 3D value
(``mass_*``, ``axis_*``) beyond :data:`cgavs.io.truth.MAX_COORDINATE_M`, and a 2D value
outside any image of the frame's size, with ``triangulate``'s bounds
(:func:`cgavs.io.results.image_limits`: a line's ``r`` within two image diagonals, a point
within one image size of the image). The size is the results' ``image_w, image_h``, else the
truth's ``image_size``, else the largest image a calibration may have
(:data:`cgavs.io.calibration.MAX_IMAGE_SIDE` a side).

Matching (``match``):

* ``frame`` -- result ``frame`` == truth ``frame``. Every result frame must be in the truth
  and appear once; the result must cover every truth frame unless ``allow_missing`` (a
  missing frame then counts as not detected).
* ``stamp`` -- result ``stamp`` (seconds) to the nearest truth ``mcap_left_stamp`` (else
  ``stamp``) within half the smallest truth frame spacing; for results of an MCAP log, whose
  frame indices skip dropped pairs. Truth frames marked ``mcap_dropped`` are not expected.
* ``auto`` -- ``stamp`` when the truth has MCAP stamps and the result stamps are absolute
  (> 1e6 s), else ``frame``.

A frame is *detected* when its ``status`` is ``ok``. Rates are over the expected truth
frames; the error statistics over the detected frames (see :mod:`cgavs.synth.metrics` for
every definition). Units in the report: degrees, pixels, millimetres. A detected frame whose
row lacks the 3D axis, x_Mref or a line (empty, or an all-zero axis) stays detected, fails that
success rule and is left out of those statistics, with a warning naming the frames
(:func:`incomplete_warnings`; in the table's stderr and in ``--json``'s ``warnings``).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from cgavs.errors import InputError
from cgavs.io.calibration import MAX_IMAGE_SIDE
from cgavs.io.results import NotResultsError, ResultsTruncated, position_problem, unknown_status_warning
from cgavs.io.truth import implausible, load_truth
from cgavs.synth import metrics as M
from cgavs.text import counted, input_name

RESULT_REQUIRED = ("frame", "stamp", "status", "left_theta", "left_r", "right_theta", "right_r",
                   "mass_x", "mass_y", "mass_z", "axis_dx", "axis_dy", "axis_dz")
_RESULT_3D = {"mass_x": "m", "mass_y": "m", "mass_z": "m", "axis_dx": "", "axis_dy": "", "axis_dz": ""}


def _row_image_size(row: dict, truth: dict, path: Any) -> tuple[float, float]:
    """The size of the images ``row`` was measured in: its ``image_w, image_h``, else the
    truth frame's ``image_size``, else the largest image a calibration may have."""
    w, h = row.get("image_w"), row.get("image_h")
    if w is None or h is None:
        return tuple(float(v) for v in truth.get("image_size", (MAX_IMAGE_SIDE, MAX_IMAGE_SIDE)))
    for key, v in (("image_w", w), ("image_h", h)):
        if not 1 <= v <= MAX_IMAGE_SIDE:
            raise InputError(path, f"frame {row['frame']}: {key} = {v:g} px is not the size of a "
                                   f"camera image (allowed 1..{MAX_IMAGE_SIDE})")
    return float(w), float(h)


def check_result_image_columns(rows: list[dict], path: Any) -> None:
    """Refuse a row whose ``image_w, image_h`` are no camera image's size: one given without
    the other, not a whole number, or outside ``1..MAX_IMAGE_SIDE``. That is the results
    file's fault (named ``path``); before, ``check_image_sizes`` named the truth file
    (``truth.json: frame 2: truth image 640x480, the results measured in 0x480 images``)."""
    for r in rows:
        values = {c: r.get(c) for c in ("image_w", "image_h")}
        given = [c for c, v in values.items() if v is not None]
        if len(given) == 1:
            other = "image_h" if given[0] == "image_w" else "image_w"
            raise InputError(path, f"frame {r['frame']}: {given[0]} = {values[given[0]]:g} but {other} is "
                                   "empty (give both image_w and image_h, or neither)")
        for key, v in values.items():
            if v is not None and not 1 <= v <= MAX_IMAGE_SIDE:
                raise InputError(path, f"frame {r['frame']}: {key} = {v:g} px is not the size of a "
                                       f"camera image (allowed 1..{MAX_IMAGE_SIDE})")
            if v is not None and not float(v).is_integer():
                raise InputError(path, f"frame {r['frame']}: {key} = {v:g} px is not a whole number "
                                       "of pixels")


def check_image_sizes(pairs: list[tuple[dict, dict | None]], truth_path: Any) -> None:
    """Refuse a truth frame whose ``image_size`` differs from its result row's ``image_w,
    image_h`` (when both are given): the lines are relative to the image centre ``((w-1)/2,
    (h-1)/2)``, so the 2D offsets would change silently (``triangulate`` refuses the same
    against a calibration). Rows without those columns (older or hand-made files) and truth
    frames without ``image_size`` are not checked."""
    for t, r in pairs:
        if r is None or "image_size" not in t or (r.get("image_w") is None and r.get("image_h") is None):
            continue
        w, h = (float(v) for v in t["image_size"])
        rw, rh = r.get("image_w"), r.get("image_h")
        if rw != w or rh != h:
            def size(v: Any) -> str:
                return "?" if v is None else f"{v:g}"
            raise InputError(truth_path, f"frame {t['frame']}: truth image {w:g}x{h:g}, the results "
                                         f"measured in {size(rw)}x{size(rh)} images (image_w, image_h)")


def check_result_values(pairs: list[tuple[dict, dict | None]], path: Any) -> None:
    """Refuse result rows with a number no rig can produce (see the module docstring): a 3D
    column beyond :data:`cgavs.io.truth.MAX_COORDINATE_M` or a 2D column outside any image of the row's size
    (``triangulate``'s check). Every row is checked, whatever its status."""
    for t, r in pairs:
        if r is None:
            continue
        w, h = _row_image_size(r, t, path)
        problem = position_problem(r, w, h)
        for key, unit in _RESULT_3D.items():
            if problem is None and r.get(key) is not None:
                problem = implausible(key, r[key], unit)
        if problem:
            raise InputError(path, f"frame {r['frame']}: {problem}")


def load_results(path: str | os.PathLike[str]) -> list[dict]:
    """Rows of an estimate results file (CSV, JSONL or MCAP; ``-``: standard input) via
    :func:`cgavs.io.results.read_results`."""
    from cgavs.io.results import read_results
    from cgavs.io.stdin import PIPE_EXAMPLES

    return read_results(path, required=RESULT_REQUIRED, pipe_example=PIPE_EXAMPLES["evaluate"])


def _truth_stamp(rec: dict) -> float | None:
    """``mcap_left_stamp``, or ``stamp`` where that is missing or null."""
    v = rec.get("mcap_left_stamp")
    if v is None:
        v = rec.get("stamp")
    return None if v is None else float(v)


def _stamp_hint(rows: list[dict], truth_spacing: np.ndarray, truth_stamps: np.ndarray | None = None,
                mcap_stamps: bool = False) -> str:
    """What to check when a row's stamp matches no truth frame: stamps matched against the
    truth's MCAP log times (``mcap_left_stamp``, ``mcap_stamps``) that are not log times
    (an image folder's ``frame / fps``: ``--match frame``); a frame period that differs from
    the truth's (an image folder estimated without, or with another, ``--fps``: its stamps are
    ``frame / fps``), else the truth file itself."""
    stamps = [float(r["stamp"]) for r in rows if r.get("stamp") is not None]
    if mcap_stamps and truth_stamps is not None and stamps and truth_stamps.size:
        lo, hi = min(stamps), max(stamps)
        t_lo, t_hi = float(truth_stamps.min()), float(truth_stamps.max())
        if hi < t_lo - 1.0 or lo > t_hi + 1.0:  # not the log's times at all
            return (f"the stamps are matched to the truth's mcap_left_stamp (its MCAP log times, "
                    f"{t_lo:.10g}..{t_hi:.10g} s), the rows' are {lo:.4g}..{hi:.4g} s (results of the image "
                    "folder, frame / fps?): use --match frame, or evaluate the results of the log")
    got = np.diff(np.sort(stamps))
    got, want = got[got > 0], truth_spacing[truth_spacing > 0]
    if got.size and want.size:
        a, b = float(np.median(got)), float(np.median(want))
        if abs(a - b) > 0.1 * b:
            return (f"the rows are {a:.4g} s apart, the truth frames {b:.4g} s: for an image folder, "
                    f"rerun cgavs estimate with --fps {1.0 / b:.4g}")
    return "wrong truth file?"


def match(rows: list[dict], truth: list[dict], how: str = "auto", allow_missing: bool = False,
          results_path: Any = None, truth_path: Any = None
          ) -> tuple[str, list[tuple[dict, dict | None]]]:
    """Pair every expected truth frame with its result row (``None`` when missing); errors
    name ``results_path`` or ``truth_path``."""
    if how == "auto":
        stamps = [r.get("stamp") for r in rows if r.get("stamp") is not None]
        absolute = bool(stamps) and min(stamps) > 1e6
        how = "stamp" if absolute and all("mcap_left_stamp" in t for t in truth) else "frame"
    by_frame = {int(t["frame"]): t for t in truth}
    found: dict[int, dict] = {}
    if how == "frame":
        expected = truth
        for r in rows:
            f = int(r["frame"])
            if f not in by_frame:
                lo, hi = min(by_frame), max(by_frame)
                raise InputError(results_path, f"frame {f} is not in the truth (truth frames {lo}..{hi},"
                                               f" {counted(len(truth), 'frame')}); wrong truth file?")
            if f in found:
                raise InputError(results_path, f"frame {f} appears twice")
            found[f] = r
    elif how == "stamp":
        expected = [t for t in truth if not t.get("mcap_dropped")]
        where = truth_path if truth_path is not None else "truth"
        if not expected:
            raise InputError(where, "every frame is marked mcap_dropped: no frame to match by stamp")
        ts = np.array([_truth_stamp(t) if _truth_stamp(t) is not None else np.nan for t in expected])
        mcap_stamps = any(t.get("mcap_left_stamp") is not None for t in expected)
        if np.isnan(ts).any():
            raise InputError(where, "matching by stamp needs 'mcap_left_stamp' or 'stamp' "
                                    "in every frame")
        spacing = np.diff(np.sort(ts))
        tol = 0.5 * float(spacing.min()) if spacing.size else 0.05
        for r in rows:
            if r.get("stamp") is None:
                raise InputError(results_path, f"frame {r['frame']}: no stamp to match by")
            k = int(np.argmin(np.abs(ts - r["stamp"])))
            if abs(ts[k] - r["stamp"]) > tol:
                raise InputError(results_path, f"frame {r['frame']}: stamp {r['stamp']!r} matches no truth "
                                               f"frame within {tol:.4g} s; "
                                               f"{_stamp_hint(rows, spacing, ts, mcap_stamps)}")
            f = int(expected[k]["frame"])
            if f in found:
                raise InputError(results_path, f"frames {found[f]['frame']} and {r['frame']} both match "
                                               f"truth frame {f} by stamp")
            found[f] = r
    else:
        raise ValueError(f"unknown match mode {how!r}")
    missing = [int(t["frame"]) for t in expected if int(t["frame"]) not in found]
    if missing and not allow_missing:
        raise InputError(results_path, f"{len(rows)} result rows but {len(expected)} truth frames "
                                       f"(missing {', '.join(map(str, missing[:5]))}"
                                       f"{'...' if len(missing) > 5 else ''}); wrong truth file? "
                                       "(--allow-missing counts them as not detected)")
    return how, [(t, found.get(int(t["frame"]))) for t in expected]


def _arr(pairs, key, n, default=np.nan) -> np.ndarray:
    out = np.full((len(pairs),) + n, default, float)
    for i, (t, _r) in enumerate(pairs):
        if key in t:
            out[i] = t[key]
    return out


def _res(pairs, keys) -> np.ndarray:
    out = np.full((len(pairs), len(keys)), np.nan)
    for i, (_t, r) in enumerate(pairs):
        if r is not None:
            out[i] = [np.nan if r.get(k) is None else r[k] for k in keys]
    return out


def evaluate_pairs(pairs: list[tuple[dict, dict | None]]) -> dict:
    """The report (JSON-ready) for matched ``(truth, result)`` pairs."""
    n = len(pairs)
    detected = np.array([r is not None and r.get("status") == "ok" for _t, r in pairs])
    frame_rows: list[dict] = []
    per: dict[str, np.ndarray] = {}
    success2d: dict[str, np.ndarray] = {}
    # an ok row may hold inf (a hand-edited file): its errors are inf/nan, not a warning
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        for side in ("left", "right"):
            est = _res(pairs, [f"{side}_theta", f"{side}_r"])
            tru = _arr(pairs, f"{side}_line", (2,))
            seg = _arr(pairs, f"{side}_segment", (2, 2))
            size = _arr(pairs, "image_size", (2,))
            ang = M.line_angle_error_deg(est[:, 0], tru[:, 0])
            off_r = M.line_offset_px(est[:, 0], est[:, 1], tru[:, 0], tru[:, 1])
            c0 = (size - 1) / 2
            mid = seg.mean(axis=1)
            n_e = np.stack([np.cos(est[:, 0]), np.sin(est[:, 0])], -1)
            off_seg = np.abs((n_e * (mid - c0)).sum(-1) - est[:, 1])
            has_seg = np.isfinite(off_seg)
            off = np.where(has_seg, off_seg, off_r)
            seg_len = np.linalg.norm(seg[:, 1] - seg[:, 0], axis=-1)
            ok2 = detected & (ang <= M.SUCCESS_ANGLE_DEG) & (off <= M.SUCCESS_FRACTION * seg_len)
            per[f"{side}_angle_deg"] = np.where(detected, ang, np.nan)
            per[f"{side}_offset_px"] = np.where(detected, off, np.nan)
            success2d[side] = np.where(np.isfinite(seg_len), ok2, np.nan)
    mass = _res(pairs, ["mass_x", "mass_y", "mass_z"])
    axis = _res(pairs, ["axis_dx", "axis_dy", "axis_dz"])
    p_true = _arr(pairs, "axis_point", (3,))
    d_true = _arr(pairs, "axis_dir", (3,))
    c_true = _arr(pairs, "mass_centre", (3,))
    ends = _arr(pairs, "axis_ends", (2, 3))
    length = _arr(pairs, "axis_length", ())
    # a zero axis is nan; values beyond the file checks (a library call) overflow to inf or nan
    with np.errstate(all="ignore"):
        ang3 = M.axis_angle_error_deg(axis, d_true)
        to_axis = M.point_line_distance(mass, p_true, d_true)
        to_mass = np.linalg.norm(mass - c_true, axis=-1)
        centre_off = M.point_line_distance(ends.mean(axis=1), mass, axis)
        ok3 = detected & (ang3 <= M.SUCCESS_ANGLE_DEG) & (centre_off <= M.SUCCESS_FRACTION * length)
        per["axis_angle_deg"] = np.where(detected, ang3, np.nan)
        per["mass_to_axis_mm"] = np.where(detected, to_axis * 1000, np.nan)
        per["mass_to_centre_mm"] = np.where(detected, to_mass * 1000, np.nan)
    has_len = np.isfinite(length) & np.isfinite(ends).all(axis=(1, 2))
    for i, (t, r) in enumerate(pairs):
        row = {"frame": int(t["frame"]), "result_frame": None if r is None else int(r["frame"]),
               "status": "missing" if r is None else r.get("status"), "detected": bool(detected[i]),
               "success_3d": bool(ok3[i]) if has_len[i] else None}
        for k, v in per.items():
            row[k] = None if not np.isfinite(v[i]) else float(v[i])
        frame_rows.append(row)

    def rate(mask: np.ndarray, valid: np.ndarray | None = None) -> float | None:
        if valid is not None and not valid.all():
            return None
        return float(np.mean(mask)) if n else None

    return {
        "frames": n,
        "results": int(sum(r is not None for _t, r in pairs)),
        "detected": int(detected.sum()),
        "detection_rate": rate(detected),
        "success_rate": rate(ok3, has_len),
        "success_rate_left_2d": rate(np.nan_to_num(success2d["left"]) > 0,
                                     np.isfinite(success2d["left"])),
        "success_rate_right_2d": rate(np.nan_to_num(success2d["right"]) > 0,
                                      np.isfinite(success2d["right"])),
        "success_rule": (f"axis angle <= {M.SUCCESS_ANGLE_DEG:g} deg and the true axis midpoint within "
                         f"{M.SUCCESS_FRACTION:g} x axis length of the detected axis (2D: of the "
                         "detected line, in pixels of the projected axis length)"),
        "metrics": {k: M.percentile_summary(v) for k, v in per.items()},
        "per_frame": frame_rows,
    }


def evaluate_files(results: str | os.PathLike[str], truth: str | os.PathLike[str], *,
                   match_by: str = "auto", allow_missing: bool = False) -> dict:
    """Read both files, match the frames and score (see the module docstring). ``results``
    ``-`` is standard input (named ``stdin`` in messages, ``-`` in the report's
    ``results_file``)."""
    name = input_name(results)
    truncated = None
    try:
        rows = load_results(results)
    except NotResultsError as exc:  # the two arguments swapped, a common slip
        if not exc.truth_like:
            raise
        raise InputError(exc.path, f"{exc.message} (evaluate takes RESULTS, then TRUTH)") from None
    except ResultsTruncated as exc:  # a cut results MCAP: score the rows before the damage
        if not exc.rows:
            raise
        rows, truncated = exc.rows, exc
    tr = load_truth(truth)
    if not rows:
        raise InputError(name, "no result rows")
    check_result_image_columns(rows, name)
    how, pairs = match(rows, tr, match_by, allow_missing, name, _truth_file(truth))
    check_image_sizes(pairs, _truth_file(truth))
    check_result_values(pairs, name)
    report = evaluate_pairs(pairs)
    report["matched_by"] = how
    report["results_file"] = str(results)
    report["truth_file"] = str(truth)
    odd = unknown_status_warning(rows, name)
    report["warnings"] = [*getattr(rows, "warnings", ()), *([odd] if odd else []),
                          *incomplete_warnings(report, name), *mismatch_warnings(report, truth)]
    if truncated is not None:
        text = f"{truncated}; scored the {counted(len(rows), 'row')} before it"
        report["warnings"].insert(0, text)
        report["results_truncated"] = text
    return report


def _truth_file(truth: str | os.PathLike[str]) -> Path:
    """The truth file ``truth`` names (the folder's ``truth.json`` for a folder)."""
    p = Path(truth)
    return p / "truth.json" if p.is_dir() else p


#: The values an ``ok`` row may lack (what the warning names, the per-frame errors they give,
#: the success they count against, and the statistics they are left out of).
_INCOMPLETE = (
    ("3D axis (axis_dx, axis_dy, axis_dz", ("axis_angle_deg",), "3D", "3D axis angle error"),
    ("x_Mref (mass_x, mass_y, mass_z", ("mass_to_axis_mm", "mass_to_centre_mm"), "3D", "x_Mref distance"),
    ("left line (left_theta, left_r", ("left_angle_deg", "left_offset_px"), "left 2D", "left line error"),
    ("right line (right_theta, right_r", ("right_angle_deg", "right_offset_px"), "right 2D",
     "right line error"),
)


def incomplete_warnings(report: dict, results: str | os.PathLike[str]) -> list[str]:
    """One warning per kind of value (:data:`_INCOMPLETE`) that detected frames (status ``ok``)
    lack or cannot be scored by (empty, or an all-zero axis): such a frame stays detected (its
    status says so, and its other errors count), fails that success rule and is left out of
    those error statistics, whose ``n`` is then smaller than ``detected``. Before, it was left
    out without a word; ``triangulate`` would mark such a row ``incomplete_features``."""
    out = []
    for what, keys, success, stats in _INCOMPLETE:
        frames = [f["result_frame"] for f in report["per_frame"]
                  if f["detected"] and any(f[k] is None for k in keys)]
        if frames:
            n = len(frames)
            listed = ", ".join(map(str, frames[:5])) + (", ..." if n > 5 else "")
            out.append(f"{results}: {counted(n, 'frame')} with status ok {'has' if n == 1 else 'have'} "
                       f"no usable {what}; {'frame' if n == 1 else 'frames'} {listed}): counted as "
                       f"detected, not as {success} successes, left out of the {stats} statistics")
    return out


#: Median 2D line angle error (degrees, both cameras) above which results and truth look unrelated.
MISMATCH_DEG = 20.0


def mismatch_warnings(report: dict, truth: str | os.PathLike[str]) -> list[str]:
    """A warning when the results do not look like estimates of this truth at all: at least 3
    detected frames and a median line angle error above :data:`MISMATCH_DEG` in both cameras
    (a chance match of unrelated lines has a median error of ~45 deg; a working estimate is well
    under 1 deg). The frames matched, so the count agreed: the truth of another run is the usual
    cause."""
    m = report["metrics"]
    med = [m[f"{side}_angle_deg"]["median"] for side in ("left", "right")]
    if report["detected"] < 3 or any(v is None or v <= MISMATCH_DEG for v in med):
        return []
    return [f"{truth}: the results' lines are {med[0]:.0f} / {med[1]:.0f} deg (median, left / right) "
            "from this truth's: is it the truth of these results?"]


_LABELS = {
    "left_angle_deg": "left line angle (deg)",
    "left_offset_px": "left line offset (px)",
    "right_angle_deg": "right line angle (deg)",
    "right_offset_px": "right line offset (px)",
    "axis_angle_deg": "3D axis angle (deg)",
    "mass_to_axis_mm": "x_Mref to true axis (mm)",
    "mass_to_centre_mm": "x_Mref to mass centre (mm)",
}


def format_table(report: dict) -> str:
    """The human-readable report. Error statistics with 3 decimals, from 1e6 on in exponent
    form (no value prints more digits than the column is wide)."""

    def pct(v: float | None) -> str:
        return "n/a" if v is None else f"{100 * v:5.1f} %"

    def num(v: float | None) -> str:
        if v is None:
            return "-"
        return f"{v:.3f}" if abs(v) < 1e6 else f"{v:.3e}"

    lines = [
        f"frames      {report['frames']} truth, {report['results']} results (matched by "
        f"{report.get('matched_by', 'frame')})",
        f"detection   {pct(report['detection_rate'])}  ({report['detected']}/{report['frames']})",
        f"success 3D  {pct(report['success_rate'])}   2D left {pct(report['success_rate_left_2d'])}"
        f"   right {pct(report['success_rate_right_2d'])}",
        f"            ({report['success_rule']})",
        "",
        f"{'metric (detected frames)':30s} {'n':>4s} {'median':>10s} {'p95':>10s}",
    ]
    for key, label in _LABELS.items():
        m = report["metrics"][key]
        lines.append(f"{label:30s} {m['n']:4d} {num(m['median']):>10s} {num(m['p95']):>10s}")
    return "\n".join(lines) + "\n"
