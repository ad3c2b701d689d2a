"""``cgavs triangulate``: recompute the 3D columns of a results file from its 2D columns.

Reads a results file (CSV, JSONL or MCAP written by ``estimate``, or a hand-made CSV with at
least ``frame, stamp, status`` and the per-camera ``*_theta, *_r, *_score, *_cx, *_cy``
columns), checks the images' ``image_w, image_h`` (when present) against the calibration's
``image_size``, and runs :func:`cgavs.vision.stereo.triangulate` once over all frames (batched),
with a possibly new calibration (only ``K``, ``R``, ``T`` and ``image_size`` matter for the
3D: the 2D columns are undistorted pixels; ``dist``, which a calibration file always has,
only puts an MCAP output's image annotations in raw pixels).

Columns of the user's own (names cgavs does not write) are kept, after cgavs's columns, in
every output format (:func:`cgavs.io.results.extra_columns`), also in place (``-o`` the
input). A truncated results MCAP (:class:`cgavs.io.results.ResultsTruncated`) is
triangulated from the rows read before the damage, then :class:`TriangulateTruncated` says
how far the read got (as ``estimate`` does for a truncated log).

A row is recomputed when its status is ``ok``, ``degenerate_planes`` or ``inconsistent_planes``
(or empty, for a hand-made file) and both cameras' ``theta, r, cx, cy`` are present; its status
becomes the new geometry's. A row with an ``ok``-like status but missing
numbers becomes ``incomplete_features``. Every other row keeps its status and 2D columns, with
empty 3D columns.
"""

from __future__ import annotations

import math
import os
from collections import Counter
from dataclasses import dataclass
from typing import Any

import numpy as np

from cgavs.errors import InputError
from cgavs.io.calibration import StereoCalibration, read_calibration
from cgavs.io.results import (
    FEATURE_COLUMNS,
    GEOMETRY_COLUMNS,
    IMAGE_COLUMNS,
    REQUIRED_COLUMNS,
    ResultsTruncated,
    calibration_cameras,
    extra_columns,
    guess_format,
    position_problem,
    read_results,
    rows_to_arrays,
    unknown_status_warning,
    write_results,
)
from cgavs.io.source_types import MAX_TIME_S
from cgavs.pipelines.estimate_rows import failed_geometry_values, geometry_values
from cgavs.pipelines.rig_check import BehindCheck, inconsistent_warning
from cgavs.text import counted, input_name, output_name
from cgavs.vision.stereo import StereoParams, StereoRig, triangulate

GEOMETRY_STATUSES = frozenset({"ok", "degenerate_planes", "inconsistent_planes", ""})
_NEEDED = ("left_theta", "left_r", "left_cx", "left_cy", "right_theta", "right_r", "right_cx", "right_cy")


@dataclass(frozen=True)
class TriangulateSummary:
    """What the command reports: row count, statuses, the output and warnings."""

    rows: int
    statuses: dict[str, int]
    output: str
    warnings: tuple[str, ...] = ()

    def line(self) -> str:
        ok = self.statuses.get("ok", 0)
        failed = {k: v for k, v in sorted(self.statuses.items()) if k != "ok"}
        text = f"{counted(self.rows, 'row')}: {ok} ok, {sum(failed.values())} without 3D"
        if failed:
            text += " (" + ", ".join(f"{k}: {v}" for k, v in failed.items()) + ")"
        return text + f" -> {output_name(self.output)}"


class TriangulateTruncated(InputError):
    """The input was a truncated results MCAP: the rows read before the damage were
    triangulated and written; ``summary`` is the run's :class:`TriangulateSummary`."""

    def __init__(self, path: Any, message: str, summary: TriangulateSummary) -> None:
        super().__init__(path, message)
        self.summary = summary


def triangulate_rows(rows: list[dict[str, Any]], calib: StereoCalibration,
                     stereo: StereoParams = StereoParams()) -> list[dict[str, Any]]:
    """New rows: the 2D columns of ``rows`` with the 3D columns recomputed (see module
    docstring), then the user's own columns of each row (:func:`extra_columns`) as they were."""
    rig = StereoRig.from_calibration(calib)
    extra = extra_columns(rows)
    arr = rows_to_arrays(rows, _NEEDED)
    complete = np.all(np.stack([np.isfinite(arr[c]) for c in _NEEDED]), axis=0) if rows else np.zeros(0, bool)
    geo = np.array([r["status"] in GEOMETRY_STATUSES for r in rows], dtype=bool)
    idx = np.flatnonzero(complete & geo)
    ref = None
    if idx.size:
        ref = triangulate(
            rig,
            np.column_stack([arr["left_theta"][idx], arr["left_r"][idx]]),
            np.column_stack([arr["right_theta"][idx], arr["right_r"][idx]]),
            np.column_stack([arr["left_cx"][idx], arr["left_cy"][idx]]),
            np.column_stack([arr["right_cx"][idx], arr["right_cy"][idx]]),
            min_plane_angle=stereo.min_plane_angle, max_plane_ratio=stereo.max_plane_ratio)
    pos = {int(j): k for k, j in enumerate(idx)}
    out = []
    for i, r in enumerate(rows):
        row = {c: r.get(c) for c in REQUIRED_COLUMNS[:3] + FEATURE_COLUMNS}
        row.update({c: None for c in GEOMETRY_COLUMNS})
        row["image_w"], row["image_h"] = (float(v) for v in calib.image_size)
        if i in pos:
            k = pos[i]
            row["status"] = str(ref.status[k])
            row["redetected"] = r.get("redetected") if r.get("redetected") is not None else 0.0
            row["plate"] = r.get("plate") if r.get("plate") is not None else 0.0
            row.update(geometry_values(ref, k) if row["status"] == "ok" else failed_geometry_values(ref, k))
        elif geo[i]:
            row["status"] = "incomplete_features"
        row.update({c: r.get(c) for c in extra})
        out.append(row)
    return out


def check_image_size(rows: list[dict[str, Any]], calib: StereoCalibration, path: Any,
                     calib_name: str = "calibration") -> None:
    """Refuse rows measured in images of another size than ``calib.image_size``.

    The 2D lines are relative to the image centre ``(u0, v0) = ((w-1)/2, (h-1)/2)``, so a
    calibration for another size would move every line and give wrong 3D silently. Rows without
    ``image_w, image_h`` (older or hand-made files) are not checked."""
    w, h = (float(v) for v in calib.image_size)
    for r in rows:
        rw, rh = (r.get(c) for c in IMAGE_COLUMNS)
        if rw is None and rh is None:
            continue
        if rw != w or rh != h:
            def size(v: Any) -> str:
                return "?" if v is None else f"{v:g}"
            raise InputError(path, f"frame {r['frame']}: measured in {size(rw)}x{size(rh)} images "
                                   f"(image_w, image_h), the calibration is for {w:g}x{h:g} "
                                   f"({calib_name})")


def check_positions(rows: list[dict[str, Any]], calib: StereoCalibration, path: Any) -> None:
    """Refuse 2D columns no image of ``calib.image_size`` can have given
    (:func:`cgavs.io.results.position_problem`: a mass centre more than one image width or
    height outside the image, or a line farther than two image diagonals from its centre).
    Such numbers only come from a damaged or hand-edited file, and would triangulate into an
    ``ok`` row of nonsense."""
    w, h = (float(v) for v in calib.image_size)
    for row in rows:
        problem = position_problem(row, w, h)
        if problem:
            raise InputError(path, f"frame {row['frame']}: {problem}")


def check_stamps_for_mcap(rows: list[dict[str, Any]], path: Any) -> None:
    """Refuse stamps an MCAP output cannot hold as its messages' log times: a stamp must be
    given, ``0 <= stamp * 1e9 < 2**64`` (uint64 nanoseconds), and not smaller than the row
    before it (an MCAP log is in time order; read back through its index, rows out of order
    came back sorted, in another order than the CSV of the same run). A hand-made file whose
    stamps are in nanoseconds (1.7e18) had given 'unexpected error: argument out of range';
    negative or empty stamps had become log times of a few nanoseconds (the frame number).
    CSV and JSONL outputs keep any finite stamp."""
    last = None
    for row in rows:
        v, frame = row.get("stamp"), row["frame"]
        if v is None or not math.isfinite(v):
            raise InputError(path, f"frame {frame}: no stamp; an MCAP output needs one per row (its "
                                   "log time): write CSV or JSONL")
        if v < 0:
            raise InputError(path, f"frame {frame}: stamp {v:g} s is negative: an MCAP log time is at "
                                   "least 0; write CSV or JSONL")
        if v >= MAX_TIME_S:
            raise InputError(path, f"frame {frame}: stamp {v:g} s is beyond an MCAP log time "
                                   f"(at most {MAX_TIME_S:.4g} s: uint64 nanoseconds; stamps in "
                                   "nanoseconds?); write CSV or JSONL, or convert the stamps to seconds")
        if last is not None and v < last[1]:
            raise InputError(path, f"frame {frame}: stamp {v:g} s is before the previous row's "
                                   f"({last[1]:g} s, frame {last[0]}): an MCAP log is in time order; sort "
                                   "the rows by stamp, or write CSV or JSONL")
        last = (frame, v)


def behind_camera_warning(rows: list[dict[str, Any]], calib_name: str) -> str | None:
    """:class:`cgavs.pipelines.rig_check.BehindCheck`'s warning for a list of rows."""
    check = BehindCheck()
    for r in rows:
        check.add(r)
    return check.warning(calib_name)


def _same_file(a: str | os.PathLike[str], b: str | os.PathLike[str]) -> bool:
    """Whether two paths name one existing file (``-``, stdin/stdout, never does)."""
    if str(a) == "-" or str(b) == "-":
        return False
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def run_triangulate(features: str | os.PathLike[str], calib: StereoCalibration | str | os.PathLike[str],
                    output: str | os.PathLike[str], *, fmt: str | None = None,
                    stereo: StereoParams = StereoParams()) -> TriangulateSummary:
    """Read ``features`` (``-``: standard input, named ``stdin`` in messages), recompute,
    write ``output`` (atomically)."""
    calib_name = "calibration" if isinstance(calib, StereoCalibration) else str(calib)
    if not isinstance(calib, StereoCalibration):
        calib = read_calibration(calib)
    name = input_name(features)
    truncated = None
    try:
        rows = read_results(features, required=REQUIRED_COLUMNS[:3] + FEATURE_COLUMNS)
    except ResultsTruncated as exc:
        if not exc.rows:
            raise InputError(exc.path, f"{exc.message}; nothing written") from None
        if _same_file(features, output):  # the damaged input may hold more rows for another tool
            raise InputError(exc.path, f"{exc.message}; nothing written: -o is the damaged input "
                                       "itself (write the rows read to another file)") from None
        rows, truncated = exc.rows, exc
    if not rows:
        raise InputError(name, "no rows")
    check_image_size(rows, calib, name, calib_name)
    check_positions(rows, calib, name)
    if guess_format(output, fmt) == "mcap":
        check_stamps_for_mcap(rows, name)
    new = triangulate_rows(rows, calib, stereo)
    n = write_results(output, new, fmt, image_size=tuple(calib.image_size),
                      cameras=calibration_cameras(calib), extra_columns=extra_columns(new))
    statuses = dict(Counter(r["status"] for r in new))
    warnings = (*rows.warnings, unknown_status_warning(rows, name), behind_camera_warning(new, calib_name),
                inconsistent_warning(statuses, stereo.max_plane_ratio))
    result = TriangulateSummary(n, statuses, str(output), tuple(w for w in warnings if w is not None))
    if truncated is not None:
        raise TriangulateTruncated(truncated.path, f"{truncated.message}; triangulated the "
                                   f"{counted(n, 'row')} before it into {output_name(output)}", result)
    return result
