"""The ``estimate`` / ``triangulate`` results: one row per stereo frame, CSV, JSONL or MCAP.

Columns (ARCHITECTURE.md, in this order)::

    frame, stamp, status, left_theta, left_r, left_score, right_theta, right_r, right_score,
    left_cx, left_cy, right_cx, right_cy, mass_x, mass_y, mass_z, axis_dx, axis_dy, axis_dz,
    view_dx, view_dy, view_dz

then the extra columns :data:`EXTRA_COLUMNS` (reprojection of ``L_Mref`` into both images,
eqs. 30-31, geometry diagnostics, see :mod:`cgavs.vision.stereo`; then the image size). 2D columns are in
undistorted pixels with ARCHITECTURE.md's line convention, 3D columns in metres in the left
camera frame. A missing number is an empty CSV field / JSON ``null``.

Columns of a user's own (any other name, "extra columns after them") are kept: a read row
holds them after cgavs's columns, in the file's order (:func:`extra_columns`), and the writers
take them as ``extra_columns``, after cgavs's own, so ``triangulate`` keeps them (also in
place). A CSV cell is kept as its text (an empty cell: ``None``); a JSONL/MCAP value as the
JSON value it is (NaN and infinities: ``null``); written as CSV, a value that is not text is
its compact JSON (``true``, ``[1,2]``), ``None`` an empty cell. A CSV column without a name
is kept as ``column_N`` (``N`` its 1-based position) when any of its cells holds something; an
empty one (a trailing comma on every line) is dropped.

Bytes are deterministic: floats are written with Python's shortest round-trip ``repr``
(so reading gives back exactly the float that was written), integers as integers, and the
MCAP writer uses no wall-clock time (log time = the frame's stamp).

MCAP output (``--format mcap``), for Foxglove:

- ``/cgavs/references`` (JSON): the row itself, so :func:`read_results` reads it back;
- ``/cgavs/scene`` (``foxglove.SceneUpdate``, frame ``left_camera``): ``L_Mref`` as a line
  segment around ``x_Mref``, ``L_Vref`` from the left camera centre through ``x_Mref``, and a
  sphere at ``x_Mref``;
- ``/cgavs/left/annotations``, ``/cgavs/right/annotations`` (``foxglove.ImageAnnotations``):
  the detected symmetry line, the reprojected 3D line and the mass centre, in undistorted
  pixels (on a distorted image they are off by the lens distortion).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np

from cgavs.errors import InputError
from cgavs.io.atomic import atomic_open
from cgavs.io.config import finite_number, number_text
from cgavs.io.stdin import STDIN_NAME, is_stdin, read_stdin_bytes
from cgavs.text import counted, first_line

REQUIRED_COLUMNS: tuple[str, ...] = (
    "frame", "stamp", "status",
    "left_theta", "left_r", "left_score", "right_theta", "right_r", "right_score",
    "left_cx", "left_cy", "right_cx", "right_cy",
    "mass_x", "mass_y", "mass_z", "axis_dx", "axis_dy", "axis_dz", "view_dx", "view_dy", "view_dz",
)

#: Extra columns, after the required ones:
#: ``*_reproj_theta, *_reproj_r`` the image of ``L_Mref`` in each camera (eqs. 30-31, as a
#: perspective projection); ``*_reproj_angle_deg`` / ``*_reproj_offset_px`` its angle and
#: offset (at the detected mass centre) against the detected line; ``plane_angle_deg`` the
#: angle between the two interpretation planes (small = degenerate) and ``baseline_angle_deg``
#: the angle the baseline subtends at the mass centre (a plane angle well above it = a wrong
#: line in one image, ``inconsistent_planes``); ``ray_gap`` the distance
#: (m) between the two viewing rays of the mass centres; ``mass_offset`` the distance (m) of
#: their midpoint from ``L_Mref`` before it is projected onto the line; ``redetected`` which
#: camera's line was searched again guided by the other camera (0 none, 1 left, 2 right, 3 both; see
#: :mod:`cgavs.pipelines.redetect`); ``plate`` 1 when both lines were refitted on a thick plate's
#: flat face (:mod:`cgavs.vision.plate`), else 0.
DIAGNOSTIC_COLUMNS: tuple[str, ...] = (
    "left_reproj_theta", "left_reproj_r", "right_reproj_theta", "right_reproj_r",
    "left_reproj_angle_deg", "left_reproj_offset_px", "right_reproj_angle_deg", "right_reproj_offset_px",
    "plane_angle_deg", "baseline_angle_deg", "ray_gap", "mass_offset", "redetected",
    "plate",
)
#: ``image_w, image_h``: the size (pixels) of the images the 2D columns were measured in. The
#: line convention's centre ``(u0, v0) = ((w-1)/2, (h-1)/2)`` depends on it, so ``triangulate``
#: refuses a calibration of another ``image_size``. Optional on reading (older or hand-made
#: files have no such columns).
IMAGE_COLUMNS: tuple[str, ...] = ("image_w", "image_h")
EXTRA_COLUMNS: tuple[str, ...] = DIAGNOSTIC_COLUMNS + IMAGE_COLUMNS

COLUMNS: tuple[str, ...] = REQUIRED_COLUMNS + EXTRA_COLUMNS
#: Columns holding floats (everything but ``frame`` and ``status``).
FLOAT_COLUMNS: tuple[str, ...] = tuple(c for c in COLUMNS if c not in ("frame", "status"))
#: The per-camera 2D columns that ``triangulate`` reads.
FEATURE_COLUMNS: tuple[str, ...] = REQUIRED_COLUMNS[3:13]
#: The columns that ``triangulate`` recomputes.
GEOMETRY_COLUMNS: tuple[str, ...] = REQUIRED_COLUMNS[13:] + DIAGNOSTIC_COLUMNS

FORMATS = ("csv", "jsonl", "mcap")

Row = dict[str, Any]


def format_float(value: Any) -> str:
    """Shortest round-trip text of a float; ``None``/NaN -> empty."""
    if value is None:
        return ""
    v = float(value)
    if math.isnan(v):
        return ""
    return repr(v)


def extra_value(value: Any) -> Any:
    """A value of a user's column as the writers keep it: a float NaN or infinity (also inside
    a JSON list or object) -> ``None``, which every format can hold; anything else as it is."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, list):
        return [extra_value(v) for v in value]
    if isinstance(value, dict):
        return {k: extra_value(v) for k, v in value.items()}
    return value


def extra_columns(rows: Iterable[Mapping[str, Any]]) -> tuple[str, ...]:
    """The columns of ``rows`` that are not cgavs's (:data:`COLUMNS`), in first-seen order (a
    CSV's header order): a user's own columns, which the writers keep after cgavs's."""
    known = set(COLUMNS)
    seen: dict[str, None] = {}
    for r in rows:
        for k in r:
            if k not in known and k not in seen:
                seen[k] = None
    return tuple(seen)


def normalise_row(row: Mapping[str, Any], extra: Sequence[str] = ()) -> Row:
    """A row with every column: ``frame`` int, ``status`` str, floats or ``None`` (NaN and
    infinities -> None: no value, which every format can hold; read from a file, ``inf`` or
    ``Infinity`` is no value too, as ``nan`` or an empty cell); then the ``extra`` columns (a
    user's own, :func:`extra_value`; ``None`` where the row has none)."""
    unknown = set(row) - set(COLUMNS) - set(extra)
    if unknown:
        raise ValueError(f"unknown result columns: {sorted(unknown)}")
    out: Row = {"frame": int(row["frame"]), "status": str(row.get("status") or "")}
    for c in FLOAT_COLUMNS:
        v = row.get(c)
        if v is None:
            out[c] = None
        else:
            f = float(v)
            out[c] = f if math.isfinite(f) else None
    out = {c: out[c] for c in COLUMNS}
    for c in extra:
        out[c] = extra_value(row.get(c))
    return out


def _csv_field(text: str) -> str:
    """``text`` as one CSV field: quoted (``"`` doubled) when it holds a comma, a quote or a
    line break, as ``csv.writer`` does."""
    if any(ch in text for ch in ',"\r\n'):
        return '"' + text.replace('"', '""') + '"'
    return text


def _extra_text(value: Any) -> str:
    """A user's column value as CSV text (see the module docstring)."""
    if value is None:
        return ""
    if isinstance(value, str):
        return value
    return json.dumps(value, allow_nan=False, separators=(",", ":"), ensure_ascii=False)


def csv_header(extra: Sequence[str] = ()) -> str:
    return ",".join((*COLUMNS, *(_csv_field(c) for c in extra))) + "\n"


def csv_line(row: Mapping[str, Any], extra: Sequence[str] = ()) -> str:
    """One CSV line (with ``\\n``) of a normalised row (then its ``extra`` columns)."""
    r = normalise_row(row, extra)
    fields = [str(r["frame"])]
    for c in COLUMNS[1:]:
        fields.append(r[c] if c == "status" else format_float(r[c]))
    if any(ch in r["status"] for ch in ',"\n'):
        raise ValueError(f"status must be a plain word, got {r['status']!r}")
    fields.extend(_csv_field(_extra_text(r[c])) for c in extra)
    return ",".join(fields) + "\n"


def jsonl_line(row: Mapping[str, Any], extra: Sequence[str] = ()) -> str:
    """One JSON line (with ``\\n``) of a normalised row (then its ``extra`` columns)."""
    return json.dumps(normalise_row(row, extra), allow_nan=False, separators=(",", ":")) + "\n"


#: the results format each output suffix names (any other suffix: csv when writing; when
#: reading, the content decides, :func:`sniff_format`)
_SUFFIX_FORMATS = {".csv": "csv", ".jsonl": "jsonl", ".json": "jsonl", ".ndjson": "jsonl", ".mcap": "mcap"}


def guess_format(path: str | os.PathLike[str], fmt: str | None = None) -> str:
    """``fmt`` if given, else from the suffix (``.jsonl``/``.json``, ``.mcap``, else csv)."""
    if fmt:
        if fmt not in FORMATS:
            raise InputError(None, f"unknown results format {fmt!r} (expected one of {', '.join(FORMATS)})")
        return fmt
    return _SUFFIX_FORMATS.get(Path(str(path)).suffix.lower(), "csv")


# --------------------------------------------------------------------------------------------
# writing


class ResultsWriter:
    """Streams rows to an open file in one of :data:`FORMATS`.

    Use :func:`open_results` (atomic). ``image_size`` ``(w, h)`` is needed for the MCAP image
    annotations (lines are clipped to the image); ``cameras`` (``{"left": (K, dist), "right":
    ...}``, e.g. :func:`calibration_cameras`) puts them in raw pixels, over the recording's own
    camera images (the rows' 2D columns stay undistorted). ``extra_columns``: a user's own
    columns (:func:`extra_columns` of the rows read), written after cgavs's in every format
    (MCAP: in the ``/cgavs/references`` JSON rows).
    """

    def __init__(self, fh: IO, fmt: str, image_size: tuple[int, int] | None = None,
                 cameras: dict[str, tuple[np.ndarray, np.ndarray]] | None = None,
                 extra_columns: Sequence[str] = ()) -> None:
        self.fmt = fmt
        self.count = 0
        self.extra = tuple(extra_columns)
        self._fh = fh
        self._mcap = None
        if fmt == "csv":
            fh.write(csv_header(self.extra))
        elif fmt == "mcap":
            from cgavs.io._results_mcap import McapResultsWriter

            self._mcap = McapResultsWriter(fh, image_size, cameras)

    def write(self, row: Mapping[str, Any]) -> None:
        if self.fmt == "csv":
            self._fh.write(csv_line(row, self.extra))
        elif self.fmt == "jsonl":
            self._fh.write(jsonl_line(row, self.extra))
        else:
            self._mcap.write(normalise_row(row, self.extra))
        self.count += 1

    def write_many(self, rows: Iterable[Mapping[str, Any]]) -> None:
        """The rows in order, as :meth:`write` each (MCAP: the annotations of all of them
        computed in one batch, the same bytes)."""
        if self.fmt != "mcap":
            for row in rows:
                self.write(row)
            return
        batch = [normalise_row(row, self.extra) for row in rows]
        self._mcap.write_many(batch)
        self.count += len(batch)

    def close(self) -> None:
        if self._mcap is not None:
            self._mcap.finish()


def calibration_cameras(calib: Any) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """``{"left": (K, dist), "right": (K, dist)}`` of a :class:`~cgavs.io.calibration.StereoCalibration`."""
    return {side: (np.asarray(cam.K, float), np.asarray(cam.dist, float))
            for side, cam in (("left", calib.left), ("right", calib.right))}


class _Opened:
    def __init__(self, path: str | os.PathLike[str], fmt: str, image_size: tuple[int, int] | None,
                 cameras: dict | None = None, extra_columns: Sequence[str] = ()) -> None:
        self.path, self.fmt, self.image_size, self.cameras = path, fmt, image_size, cameras
        self.extra = tuple(extra_columns)

    def __enter__(self) -> ResultsWriter:
        if self.fmt == "mcap" and str(self.path) == "-":
            raise InputError("-", "MCAP results cannot go to stdout; give a file name")
        mode = "wb" if self.fmt == "mcap" else "w"
        kwargs = {} if self.fmt == "mcap" else {"encoding": "utf-8", "newline": "\n"}
        self._ctx = atomic_open(self.path, mode, **kwargs)
        fh = self._ctx.__enter__()
        try:
            self._writer = ResultsWriter(fh, self.fmt, self.image_size, self.cameras, self.extra)
        except BaseException as exc:
            self._ctx.__exit__(type(exc), exc, exc.__traceback__)
            raise
        return self._writer

    def __exit__(self, exc_type, exc, tb) -> bool | None:
        if exc_type is None:
            try:
                self._writer.close()
            except BaseException as err:
                return self._ctx.__exit__(type(err), err, err.__traceback__)
        return self._ctx.__exit__(exc_type, exc, tb)


def open_results(path: str | os.PathLike[str], fmt: str | None = None,
                 image_size: tuple[int, int] | None = None, cameras: dict | None = None,
                 extra_columns: Sequence[str] = ()) -> _Opened:
    """Context manager giving a :class:`ResultsWriter`; the file appears (atomically) on exit.

    ``path == "-"`` writes CSV/JSONL to stdout. On an exception nothing is written.
    """
    return _Opened(path, guess_format(path, fmt), image_size, cameras, extra_columns)


def write_results(path: str | os.PathLike[str], rows: Iterable[Mapping[str, Any]], fmt: str | None = None,
                  image_size: tuple[int, int] | None = None, cameras: dict | None = None,
                  extra_columns: Sequence[str] = ()) -> int:
    """Write all ``rows`` atomically (with the user's ``extra_columns``); returns the number of rows."""
    with open_results(path, fmt, image_size, cameras, extra_columns) as w:
        w.write_many(rows)
        return w.count


def results_to_text(rows: Iterable[Mapping[str, Any]], fmt: str = "csv",
                    extra_columns: Sequence[str] = ()) -> str:
    """CSV or JSONL text of ``rows`` (for tests and stdout)."""
    buf = io.StringIO()
    w = ResultsWriter(buf, fmt, extra_columns=extra_columns)
    w.write_many(rows)
    return buf.getvalue()


# --------------------------------------------------------------------------------------------
# reading


def _parse_float(text: str, path: Any, line: int, col: str) -> float | None:
    text = text.strip()
    if text == "":
        return None
    try:
        value = float(text)
    except ValueError:
        raise InputError(path, f"line {line}: column {col}: not a number: {text!r}") from None
    return value  # (NaN and infinities become "no value" in normalise_row, like an empty cell)


def _read_csv(path: Path, text: str, required: Sequence[str]) -> list[Row]:
    reader = csv.reader(io.StringIO(text))
    try:
        header = next(reader)
    except StopIteration:
        raise InputError(path, "empty results file (no header)") from None
    header = [h.strip() for h in header]
    twice = next((h for i, h in enumerate(header) if h and h in header[:i]), None)
    if twice is not None:  # which of the two columns is meant? (csv.DictReader takes the last)
        raise InputError(path, f"column {twice!r} appears twice in the header")
    missing = [c for c in required if c not in header]
    if missing:
        raise InputError(path, f"missing column(s) {', '.join(missing)}")
    index = {c: header.index(c) for c in COLUMNS if c in header}
    known = set(COLUMNS)
    extra = [(h, i) for i, h in enumerate(header) if h and h not in known]  # a user's own
    unnamed = {i: _free_name(f"column_{i + 1}", header) for i, h in enumerate(header) if not h}
    extra += [(name, i) for i, name in unnamed.items()]
    rows: list[Row] = []
    for lineno, fields in enumerate(reader, start=2):
        if not fields:
            continue
        if len(fields) != len(header):
            raise InputError(path, f"line {lineno}: expected {len(header)} fields, got {len(fields)}")
        row: Row = {}
        for c, i in index.items():
            if c == "frame":
                try:
                    row[c] = int(fields[i])
                except ValueError:
                    raise InputError(path, f"line {lineno}: column frame: not an integer: {fields[i]!r}") \
                        from None
            elif c == "status":
                row[c] = _checked_status(fields[i].strip(), path, f"line {lineno}")
            else:
                row[c] = _parse_float(fields[i], path, lineno, c)
        row = normalise_row(row)
        for c, i in extra:
            row[c] = fields[i] if fields[i] != "" else None
        rows.append(row)
    for name in unnamed.values():  # a trailing comma: nothing to keep
        if all(r[name] is None for r in rows):
            for r in rows:
                del r[name]
    return rows


def _free_name(name: str, header: list[str]) -> str:
    """``name``, with ``_`` appended until no header column has it."""
    while name in header:
        name += "_"
    return name


class NotResultsError(InputError):
    """A JSONL results file that is one JSON document (a list, or an object over several
    lines): a results file holds one object per line. ``truth_like``: a list of truth frames
    (``cgavs synth scenes``' ``truth.json``), so a caller can add how its arguments go."""

    def __init__(self, path: Any, message: str, truth_like: bool) -> None:
        super().__init__(path, message)
        self.truth_like = truth_like


#: Keys of a ``truth.json`` frame that no results row has.
_TRUTH_KEYS = frozenset({"axis_point", "axis_dir", "mass_centre", "left_line", "right_line"})


def _whole_document(path: Path, text: str) -> NotResultsError | None:
    """:class:`NotResultsError` when ``text`` (a JSONL file with a bad line) is one JSON list,
    or one JSON object over several lines; ``None`` when it is not one JSON document either
    (the bad line is then the problem). Before, ``truth.json`` given where results go was
    'line 1: invalid JSON: Expecting value', as if the file were not valid JSON."""
    try:
        doc = json.loads(text)
    except (ValueError, RecursionError):
        return None
    where = "not a results file (one JSON object per line)"
    if isinstance(doc, list):
        truth_like = any(isinstance(d, dict) and _TRUTH_KEYS <= d.keys() for d in doc)
        hint = "; is it a truth file?" if truth_like else ""
        return NotResultsError(path, f"a JSON list, {where}{hint}", truth_like)
    lines = len(text.strip().splitlines())
    if isinstance(doc, dict) and lines > 1:
        return NotResultsError(path, f"a JSON object over {lines} lines, {where}", False)
    return None


def _read_jsonl(path: Path, text: str, required: Sequence[str]) -> list[Row]:
    try:
        return _read_jsonl_lines(path, text, required)
    except InputError as exc:
        whole = None if isinstance(exc, NotResultsError) else _whole_document(path, text)
        if whole is not None:
            raise whole from None
        raise


def _read_jsonl_lines(path: Path, text: str, required: Sequence[str]) -> list[Row]:
    rows: list[Row] = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        try:
            obj = json.loads(line, object_pairs_hook=_unique_keys)
        except _DuplicateKey as exc:  # which of the two values is meant? (a CSV refuses it too)
            raise InputError(path, f"line {lineno}: key {exc.key!r} appears twice") from None
        except json.JSONDecodeError as exc:
            raise InputError(path, f"line {lineno}: invalid JSON: {exc.msg}") from None
        except (ValueError, RecursionError) as exc:  # an integer of > 4300 digits, deep nesting
            raise InputError(path, f"line {lineno}: invalid JSON: {first_line(exc)}") from None
        if not isinstance(obj, dict):
            raise InputError(path, f"line {lineno}: expected a JSON object")
        missing = [c for c in required if c not in obj]
        if missing:
            raise InputError(path, f"line {lineno}: missing key(s) {', '.join(missing)}")
        rows.append(_checked_row(obj, path, f"line {lineno}"))
    return rows


class _DuplicateKey(Exception):
    def __init__(self, key: str) -> None:
        super().__init__(key)
        self.key = key


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """``json.loads``' object hook: the object, or :class:`_DuplicateKey` for a key given twice
    (``json`` itself keeps the last value silently)."""
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise _DuplicateKey(key)
        out[key] = value
    return out


#: the statuses ``cgavs estimate`` writes besides per-camera reasons (docs/estimate.md, "Statuses")
PAIR_STATUSES = frozenset({"ok", "degenerate_planes", "inconsistent_planes", "incomplete_features"})
#: the per-camera reasons, written as ``<reason>_left``/``_right``/``_both`` joined by ``+``
CAMERA_REASONS = frozenset({"corrupt", "unreadable", "no_object", "no_edges", "no_symmetry", "missing"})


def known_status(status: str) -> bool:
    """True for a status ``cgavs estimate`` writes: one of :data:`PAIR_STATUSES`, or per-camera
    reasons ``<reason>_<left|right|both>`` (:data:`CAMERA_REASONS`) joined by ``+``
    (``corrupt_left+no_object_right``)."""
    if status in PAIR_STATUSES:
        return True
    parts = status.split("+")
    return all(p.rpartition("_")[0] in CAMERA_REASONS and p.rpartition("_")[2] in ("left", "right", "both")
               for p in parts)


def unknown_status_warning(rows: Sequence[Mapping[str, Any]], path: Any) -> str | None:
    """A warning line when rows carry statuses :func:`known_status` does not know (a hand-made
    file: ``garbage``): they count as failed frames, and their 3D columns are not used."""
    odd = [(r["frame"], r["status"]) for r in rows if r.get("status") and not known_status(r["status"])]
    if not odd:
        return None
    frame, status = odd[0]
    return (f"{path}: {counted(len(odd), 'row')} with a status cgavs does not "
            f"write (e.g. {status!r} in frame {frame}): counted as failed frames, their 3D columns unused")


def _checked_status(status: Any, path: Any, where: str) -> str:
    """``status`` if it is a plain word (or empty); a CSV row could not hold anything else. A
    known status in other letter case (``OK``) is an error: it would count as a failure."""
    if status is None:
        return ""
    if not isinstance(status, str) or any(ch in status for ch in ',"\n\r'):
        raise InputError(path, f"{where}: status: expected a plain word such as 'ok', got {status!r}")
    if status != status.lower() and known_status(status.lower()):
        raise InputError(path, f"{where}: status {status!r}: statuses are lower case ({status.lower()!r})")
    return status


def _checked_row(obj: Mapping[str, Any], path: Any, where: str) -> Row:
    row = {k: v for k, v in obj.items() if k in COLUMNS}
    row["status"] = _checked_status(row.get("status"), path, where)
    for c in FLOAT_COLUMNS:
        v = row.get(c)
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))):
            raise InputError(path, f"{where}: {c}: expected a number or null, got {v!r}")
        if isinstance(v, int) and not finite_number(v):  # (a float inf or NaN is "no value")
            raise InputError(path, f"{where}: {c}: a number too large for a float: {number_text(v)}")
    if not isinstance(row.get("frame"), int) or isinstance(row.get("frame"), bool):
        raise InputError(path, f"{where}: frame: expected an integer, got {row.get('frame')!r}")
    out = normalise_row(row)
    for k, v in obj.items():  # a user's own keys, after cgavs's
        if k not in out:
            out[k] = extra_value(v)
    return out


def sniff_bytes(head: bytes) -> str:
    """The results format of content starting with ``head``: ``mcap`` for MCAP's magic bytes,
    ``jsonl`` when the first non-blank character (after a byte-order mark) is ``{``, or ``[``
    (a JSON list: the JSONL reader names it, ``a JSON list, not a results file``), else
    ``csv``."""
    if head.startswith(b"\x89MCAP"):
        return "mcap"
    text = head.lstrip(b"\xef\xbb\xbf \t\r\n")
    return "jsonl" if text.startswith((b"{", b"[")) else "csv"


def sniff_format(path: str | os.PathLike[str]) -> str:
    """The format of a results file whose suffix names none (``refs.dat``, which ``estimate
    --format jsonl -o refs.dat`` may write), by its content (:func:`sniff_bytes`)."""
    with open(path, "rb") as f:
        return sniff_bytes(f.read(256))


class ResultRows(list):
    """The rows :func:`read_results` returns (a list), with ``warnings``: lines about the
    file that did not stop the read (an MCAP whose summary was unusable, read linearly)."""

    warnings: tuple[str, ...] = ()


class ResultsTruncated(InputError):
    """A results MCAP that ends, or is damaged, before its data section does. ``rows`` are
    the (checked) rows read before the damage; the message says how far the read got. A
    caller that can go on with them (``triangulate``, ``evaluate``) catches it; for the
    others it is the one-line error."""

    def __init__(self, path: Any, message: str, rows: ResultRows) -> None:
        super().__init__(path, message)
        self.rows = rows


def read_results(path: str | os.PathLike[str], fmt: str | None = None,
                 required: Sequence[str] = REQUIRED_COLUMNS, pipe_example: str | None = None) -> ResultRows:
    """Read a results file written by :func:`write_results` (or by hand: CSV with at least
    ``required`` columns; missing optional columns read as ``None``). A ``frame`` given twice is
    an :class:`InputError` (see :func:`check_unique_frames`). The format: ``fmt``, else the
    suffix, else the content (:func:`sniff_format`). ``path == "-"`` reads standard input
    whole (CSV, JSONL or MCAP, told by ``fmt``, else by the content); errors name it
    ``stdin``, and an empty input is one (a terminal too: ``pipe_example`` says how to pipe
    into the caller's command). Columns of other names are kept (see the module docstring).
    A truncated MCAP raises :class:`ResultsTruncated` holding the rows read."""
    if is_stdin(path):
        from cgavs.io.stdin import PIPE_EXAMPLES

        data = read_stdin_bytes("a results file", pipe_example or PIPE_EXAMPLES["triangulate"])
        kind = guess_format(path, fmt) if fmt else sniff_bytes(data[:256])
        return _parse_results(STDIN_NAME, kind, required, data)
    p = Path(path)
    if not p.exists():
        raise InputError(p, "no such file")
    if p.is_dir():
        raise InputError(p, "is a folder, expected a results file")
    if p.is_file() and p.stat().st_size == 0:
        raise InputError(p, "empty results file")
    kind = guess_format(p, fmt) if fmt or p.suffix.lower() in _SUFFIX_FORMATS else sniff_format(p)
    return _parse_results(p, kind, required)


def _parse_results(path: Path | str, kind: str, required: Sequence[str],
                   data: bytes | None = None) -> ResultRows:
    """The checked rows of the results file ``path`` in format ``kind``; with ``data``, of
    those bytes (standard input), ``path`` then only naming them in messages."""
    # every row needs its frame (normalise_row, the duplicate check), whatever the caller asks
    required = ("frame", *(c for c in required if c != "frame"))
    warnings: tuple[str, ...] = ()
    if kind == "mcap":
        from cgavs.io._results_mcap import McapRowsTruncated, read_mcap_rows

        try:
            raw = read_mcap_rows(path, data)
        except McapRowsTruncated as exc:
            rows = ResultRows(_checked_row(r, path, f"message {i}") for i, r in enumerate(exc.rows))
            check_unique_frames(rows, path)
            raise ResultsTruncated(exc.path, exc.message, rows) from None
        rows = [_checked_row(r, path, f"message {i}") for i, r in enumerate(raw)]
        warnings = (raw.warning,) if raw.warning else ()
    else:
        try:  # utf-8-sig: a CSV saved by a spreadsheet starts with a byte-order mark
            text = Path(path).read_text(encoding="utf-8-sig") if data is None else data.decode("utf-8-sig")
        except (OSError, UnicodeDecodeError) as exc:
            raise InputError(path, f"cannot read: {exc}") from None
        rows = _read_jsonl(path, text, required) if kind == "jsonl" else _read_csv(path, text, required)
    check_unique_frames(rows, path)
    out = ResultRows(rows)
    out.warnings = warnings
    return out


def check_unique_frames(rows: Sequence[Mapping[str, Any]], path: Any) -> None:
    """One row per frame: the first repeated ``frame`` (in file order) is an :class:`InputError`
    (``triangulate``, ``simulate --references`` and ``evaluate`` all read through here)."""
    seen: dict[int, int] = {}
    for i, r in enumerate(rows, start=1):
        f = int(r["frame"])
        if f in seen:
            raise InputError(path, f"frame {f} appears twice (rows {seen[f]} and {i})")
        seen[f] = i


def image_limits(w: float, h: float) -> dict[str, tuple[float, float]]:
    """The range (px) a value of each kind can have in a ``w`` x ``h`` image: ``x`` and ``y`` of
    a point (a mass centre, a segment end) at most one image width or height outside the
    image, ``r`` of a line at most two image diagonals from the centre (a symmetry line crosses
    the object, so ``|r|`` is at most half a diagonal, plus the undistortion's reach)."""
    r_max = 2.0 * float(np.hypot(w, h))
    return {"x": (-w, 2.0 * w), "y": (-h, 2.0 * h), "r": (-r_max, r_max)}


def outside_image(name: str, value: float, kind: str, w: float, h: float) -> str | None:
    """The problem of ``value`` (``name``, a ``kind`` of :func:`image_limits`) when no
    ``w`` x ``h`` image can have given it, else ``None``. Such numbers only come from a damaged
    or hand-edited file (``triangulate`` and ``evaluate`` refuse them)."""
    lo, hi = image_limits(w, h)[kind]
    if lo <= value <= hi:
        return None
    return f"{name} = {value:g} px is outside any {w:g}x{h:g} image (allowed {lo:g}..{hi:g})"


#: The 2D columns with a position in the image, and their kind (:func:`image_limits`).
POSITION_COLUMNS: dict[str, str] = {f"{side}_{c}": k for side in ("left", "right")
                                    for c, k in (("cx", "x"), ("cy", "y"), ("r", "r"))}


def position_problem(row: Mapping[str, Any], w: float, h: float) -> str | None:
    """The first column of :data:`POSITION_COLUMNS` in ``row`` that no ``w`` x ``h`` image can
    have given (:func:`outside_image`), else ``None``."""
    for key, kind in POSITION_COLUMNS.items():
        v = row.get(key)
        problem = None if v is None else outside_image(key, v, kind, w, h)
        if problem:
            return problem
    return None


def rows_to_arrays(rows: Sequence[Mapping[str, Any]],
                   columns: Sequence[str] = FLOAT_COLUMNS) -> dict[str, np.ndarray]:
    """Column arrays (float64, NaN for missing) of ``rows``: the batched view ``triangulate`` uses."""
    out: dict[str, np.ndarray] = {}
    for c in columns:
        out[c] = np.array([np.nan if r.get(c) is None else r[c] for r in rows], dtype=float)
    return out
