"""Reading a ``truth.json`` (``cgavs synth scenes``' ground truth, or one made by hand) for
``cgavs evaluate``, every value checked.

Format: a list, one object per frame with at least ``frame``, ``axis_point`` [3], ``axis_dir``
[3], ``mass_centre`` [3], ``left_line`` and ``right_line`` = [theta, r] (metres, left camera
frame; undistorted pixels). Optional and used when present: ``axis_ends`` [[3], [3]] and
``axis_length`` (3D success rule), ``left_segment``/``right_segment`` (2D offset and success
rule), ``image_size`` [w, h], ``mcap_left_stamp`` and ``mcap_dropped`` (matching by stamp). The
path may be the folder holding ``truth.json``.

Checks (each failure an :class:`~cgavs.errors.InputError` naming the frame): finite numbers of
the right shape, not true/false; ``axis_length`` and ``image_size`` positive, an image side at
most :data:`cgavs.io.calibration.MAX_IMAGE_SIDE`; stamps numbers or null; ``mcap_dropped``
true/false or null; and numbers no rig can produce (they overflowed into numpy warnings): a 3D
value beyond :data:`MAX_COORDINATE_M`, a 2D value outside any image of the frame's size
(``triangulate``'s bounds, :func:`cgavs.io.results.image_limits`). A file that is not a truth
list but looks like a results file says so (the two arguments of ``evaluate`` swapped).
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from cgavs.errors import InputError
from cgavs.io.calibration import MAX_IMAGE_SIDE
from cgavs.io.config import finite_number, number_text
from cgavs.io.results import outside_image

TRUTH_REQUIRED = ("frame", "axis_point", "axis_dir", "mass_centre", "left_line", "right_line")
_SHAPES = {"axis_point": (3,), "axis_dir": (3,), "mass_centre": (3,), "left_line": (2,),
           "right_line": (2,), "axis_ends": (2, 3), "left_segment": (2, 2), "right_segment": (2, 2),
           "image_size": (2,)}
#: Largest |value| of a 3D coordinate or length (m), or of an axis direction's component: a
#: thousand kilometres, far beyond any stereo rig's reach, and small enough that no product
#: of two such numbers overflows (1e300 squared did).
MAX_COORDINATE_M = 1e6
#: The 3D values checked against :data:`MAX_COORDINATE_M`, and their unit.
_TRUTH_3D = {"axis_point": "m", "axis_dir": "", "mass_centre": "m", "axis_ends": "m"}


def load_truth(path: str | os.PathLike[str]) -> list[dict]:
    """Read and check a truth list (see the module docstring)."""
    p = Path(path)
    if p.is_dir():
        p = p / "truth.json"
    if not p.is_file():
        raise InputError(p, "no such truth file")
    try:
        data = json.loads(p.read_text(encoding="utf-8-sig"))  # -sig: an editor's BOM
    except (OSError, ValueError, RecursionError) as exc:  # ValueError: bad JSON, bad UTF-8,
        # an integer of > 4300 digits; RecursionError: nesting deeper than the parser's stack
        first = (str(exc).splitlines() or [type(exc).__name__])[0]
        hint = _results_hint(p)
        raise InputError(p, f"not a JSON truth file: {first}{hint}") from None
    if isinstance(data, dict) and "frame" in data and "status" in data:  # a one-row JSONL results file
        raise InputError(p, "not a JSON truth file: one results row (evaluate takes RESULTS, then TRUTH)")
    if not isinstance(data, list) or not data:
        raise InputError(p, "expected a non-empty JSON list with one object per frame")
    seen: set[int] = set()
    for i, rec in enumerate(data):
        frame = _checked_frame(rec, i, p)
        if frame in seen:
            raise InputError(p, f"entry {i}: frame {frame} appears twice")
        seen.add(frame)
        _check_values(rec, frame, p)
    return data


_RESULTS_HINT = "; it looks like a results file (evaluate takes RESULTS, then TRUTH)"


def _results_hint(p: Path) -> str:
    """:data:`_RESULTS_HINT` when the file starts like an estimate results file (a CSV header
    from ``frame,stamp,status`` or a JSONL row with those keys), else ``""``: a TRUTH that is a
    results file is most often the two arguments swapped."""
    try:
        with p.open(encoding="utf-8-sig", errors="replace") as f:
            head = f.readline(4096)
    except OSError:
        return ""
    if head.startswith("frame,") and ",status" in head:
        return _RESULTS_HINT
    try:
        row = json.loads(head)
    except (ValueError, RecursionError):  # RecursionError: a deeply nested first line
        return ""
    return _RESULTS_HINT if isinstance(row, dict) and {"frame", "status"} <= row.keys() else ""


def _checked_frame(rec: Any, i: int, p: Path) -> int:
    """The ``frame`` of truth entry ``i`` after checking it is an object with every key."""
    if not isinstance(rec, dict):
        raise InputError(p, f"entry {i}: expected an object")
    missing = [k for k in TRUTH_REQUIRED if k not in rec]
    if missing:
        raise InputError(p, f"entry {i}: missing key(s) {', '.join(missing)}")
    frame = rec["frame"]
    if not isinstance(frame, int) or isinstance(frame, bool):
        raise InputError(p, f"entry {i}: frame: expected an integer, got {frame!r}")
    return frame


def _has_bool(v: Any) -> bool:
    return isinstance(v, bool) or (isinstance(v, list) and any(map(_has_bool, v)))


def _check_values(rec: dict, frame: int, p: Path) -> None:
    """The arrays of :data:`_SHAPES` and the optional scalars of one truth frame."""
    for key, shape in _SHAPES.items():
        if key in rec:
            want = f"expected {len(shape) > 1 and 'a ' or ''}{'x'.join(map(str, shape))} finite numbers"
            if _has_bool(rec[key]):
                raise InputError(p, f"frame {frame}: {key}: {want}, got true/false")
            try:
                arr = np.asarray(rec[key], dtype=float)
            except (TypeError, ValueError, OverflowError):
                raise InputError(p, f"frame {frame}: {key}: expected numbers") from None
            if arr.shape != shape or not np.all(np.isfinite(arr)):
                raise InputError(p, f"frame {frame}: {key}: {want}")
    if "image_size" in rec and min(rec["image_size"]) <= 0:
        raise InputError(p, f"frame {frame}: image_size: expected [width, height] > 0, "
                            f"got {rec['image_size']!r}")
    if "image_size" in rec and max(rec["image_size"]) > MAX_IMAGE_SIDE:
        w, h = rec["image_size"]
        raise InputError(p, f"frame {frame}: image_size: {w:g}x{h:g} px: a side above "
                            f"{MAX_IMAGE_SIDE} px is not a camera image")
    length = rec.get("axis_length")
    if length is not None and not (finite_number(length) and length > 0):
        raise InputError(p, f"frame {frame}: axis_length: expected a positive number, "
                            f"got {number_text(length)}")
    problem = _truth_problem(rec)
    if problem:
        raise InputError(p, f"frame {frame}: {problem}")
    if np.linalg.norm(rec["axis_dir"]) < 1e-12:  # (after _truth_problem: 1e308 squared overflows)
        raise InputError(p, f"frame {frame}: axis_dir: zero vector")
    for key in ("stamp", "mcap_left_stamp"):
        if rec.get(key) is not None and not finite_number(rec[key]):
            raise InputError(p, f"frame {frame}: {key}: expected a number (seconds) or null, "
                                f"got {number_text(rec[key])}")
    if rec.get("mcap_dropped") is not None and not isinstance(rec["mcap_dropped"], bool):
        raise InputError(p, f"frame {frame}: mcap_dropped: expected true/false or null, "
                            f"got {rec['mcap_dropped']!r}")


def implausible(name: str, value: float, unit: str, lo: float = -MAX_COORDINATE_M) -> str | None:
    """The problem of a 3D ``value`` outside ``lo..MAX_COORDINATE_M``, else ``None``."""
    if lo <= value <= MAX_COORDINATE_M:
        return None
    u = f" {unit}" if unit else ""
    return f"{name} = {value:g}{u} is not plausible for any rig (allowed {lo:g}..{MAX_COORDINATE_M:g}{u})"


def _indexed(name: str, value: Any) -> Iterator[tuple[str, float]]:
    """``("axis_ends[1][2]", v)`` for every number of the (nested) list ``value``."""
    if isinstance(value, list):
        for i, v in enumerate(value):
            yield from _indexed(f"{name}[{i}]", v)
    else:
        yield name, float(value)


def _truth_problem(rec: dict) -> str | None:
    """The first value of a (shape-checked) truth frame no rig can produce (see the module
    docstring), else ``None``; 2D values against the frame's ``image_size``, else the largest
    image a calibration may have."""
    for key, unit in _TRUTH_3D.items():
        for name, v in _indexed(key, rec.get(key, [])):
            if problem := implausible(name, v, unit):
                return problem
    if rec.get("axis_length") is not None and (problem := implausible(
            "axis_length", rec["axis_length"], "m", lo=0.0)):
        return problem
    w, h = (float(v) for v in rec.get("image_size", (MAX_IMAGE_SIDE, MAX_IMAGE_SIDE)))
    for side in ("left", "right"):
        if problem := outside_image(f"{side}_line[1]", float(rec[f"{side}_line"][1]), "r", w, h):
            return problem
        for name, v in _indexed(f"{side}_segment", rec.get(f"{side}_segment", [])):
            if problem := outside_image(name, v, "x" if name.endswith("[0]") else "y", w, h):
                return problem
    return None
