"""MCAP results: the rows as JSON plus Foxglove scene and image annotations (see cgavs.io.results).

Log and publish time of every message is the frame's stamp (ns), so the file's bytes depend
only on the rows. Foxglove messages use the protobuf schemas of ``foxglove-schemas-protobuf``.
"""

from __future__ import annotations

import functools
import io
import json
import math
import struct
from pathlib import Path
from typing import IO, Any

import numpy as np
from mcap.exceptions import EndOfFile, McapError
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

from cgavs.errors import InputError

try:  # a damaged zstd chunk fails to decompress before any CRC is looked at (indexed read)
    from zstandard import ZstdError
except ImportError:  # pragma: no cover - zstandard is a dependency of the mcap extras we use
    ZstdError = McapError

ROWS_TOPIC = "/cgavs/references"
SCENE_TOPIC = "/cgavs/scene"
ANNOTATION_TOPICS = {"left": "/cgavs/left/annotations", "right": "/cgavs/right/annotations"}
FRAME_ID = "left_camera"
MCAP_MAGIC = b"\x89MCAP0\r\n"
#: Half length (m) of the drawn L_Mref segment around x_Mref.
AXIS_HALF_LENGTH = 0.15
#: Points of an image line's polyline: a straight line of the undistorted image is a curve in
#: the raw one (33 points: within ~0.05 px of the curve for 640 x 480 images at k1 = -0.3)
LINE_SAMPLES = 33

_ROW_SCHEMA = {
    "type": "object",
    "title": "cgavs.EstimateRow",
    "description": "One stereo frame of cgavs estimate (columns of ARCHITECTURE.md; null = missing).",
}


def _time_ns(stamp: Any, frame: int) -> int:
    if stamp is None or not math.isfinite(float(stamp)) or float(stamp) < 0:
        return int(frame)
    return int(round(float(stamp) * 1e9))


def _all(row: dict, keys: tuple[str, ...]) -> bool:
    return all(row.get(k) is not None for k in keys)


class McapResultsWriter:
    """Writes rows (already normalised) to an MCAP stream."""

    def __init__(self, fh: IO[bytes], image_size: tuple[int, int] | None,
                 cameras: dict[str, tuple[np.ndarray, np.ndarray]] | None = None) -> None:
        from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
        from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
        from mcap_protobuf.schema import register_schema

        self.image_size = image_size
        #: ``{"left": (K, dist), "right": ...}``: annotations in raw pixels (None: undistorted)
        self.cameras = cameras
        self._w = McapWriter(fh, compression=CompressionType.ZSTD, enable_crcs=True)
        self._w.start(profile="", library="cgavs")
        row_schema = self._w.register_schema(
            name="cgavs.EstimateRow", encoding="jsonschema", data=json.dumps(_ROW_SCHEMA).encode())
        self._rows = self._w.register_channel(ROWS_TOPIC, "json", row_schema)
        scene_schema = register_schema(self._w, SceneUpdate)
        self._scene = self._w.register_channel(SCENE_TOPIC, "protobuf", scene_schema)
        ann_schema = register_schema(self._w, ImageAnnotations)
        self._ann = {side: self._w.register_channel(topic, "protobuf", ann_schema)
                     for side, topic in ANNOTATION_TOPICS.items()}
        self._seq = 0

    def write(self, row: dict) -> None:
        self.write_many([row])

    def write_many(self, rows: list[dict]) -> None:
        """The rows in order, each as its JSON row, its scene update and both cameras'
        annotations; the annotations' geometry of all the rows is computed in one batch per
        camera (:meth:`_annotation_points`: the same numbers as row by row)."""
        points = {side: self._annotation_points(rows, side) for side in ("left", "right")}
        for k, row in enumerate(rows):
            t = _time_ns(row.get("stamp"), row["frame"])
            seq = self._seq
            self._seq += 1
            data = json.dumps(row, allow_nan=False, separators=(",", ":")).encode()
            self._w.add_message(self._rows, log_time=t, data=data, publish_time=t, sequence=seq)
            self._w.add_message(self._scene, log_time=t, data=self._scene_update(row, t).SerializeToString(),
                                publish_time=t, sequence=seq)
            for side in ("left", "right"):
                msg = self._annotations(*points[side][k], t)
                self._w.add_message(self._ann[side], log_time=t, data=msg.SerializeToString(),
                                    publish_time=t, sequence=seq)

    def finish(self) -> None:
        self._w.finish()

    # -- messages --------------------------------------------------------------------------

    @staticmethod
    def _scene_update(row: dict, t: int):
        from foxglove_schemas_protobuf.Color_pb2 import Color
        from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
        from foxglove_schemas_protobuf.Point3_pb2 import Point3
        from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
        from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
        from foxglove_schemas_protobuf.SpherePrimitive_pb2 import SpherePrimitive

        update = SceneUpdate()
        ent = SceneEntity(frame_id=FRAME_ID, id="cgavs_references")
        ent.timestamp.FromNanoseconds(t)
        ent.metadata.add(key="status", value=row["status"])
        ent.metadata.add(key="frame", value=str(row["frame"]))
        mass = ("mass_x", "mass_y", "mass_z")
        if _all(row, mass):
            x = np.array([row[k] for k in mass])
            if _all(row, ("axis_dx", "axis_dy", "axis_dz")):
                d = np.array([row["axis_dx"], row["axis_dy"], row["axis_dz"]])
                a, b = x - AXIS_HALF_LENGTH * d, x + AXIS_HALF_LENGTH * d
                ent.lines.append(LinePrimitive(
                    type=LinePrimitive.LINE_STRIP, thickness=3.0, scale_invariant=True,
                    points=[Point3(x=a[0], y=a[1], z=a[2]), Point3(x=b[0], y=b[1], z=b[2])],
                    color=Color(r=1.0, g=0.2, b=0.2, a=1.0)))
            # L_Vref: from the left camera centre (origin) to a little past x_Mref
            e = 1.1 * x
            ent.lines.append(LinePrimitive(
                type=LinePrimitive.LINE_STRIP, thickness=2.0, scale_invariant=True,
                points=[Point3(x=0.0, y=0.0, z=0.0), Point3(x=e[0], y=e[1], z=e[2])],
                color=Color(r=0.2, g=0.6, b=1.0, a=1.0)))
            sph = SpherePrimitive(color=Color(r=1.0, g=1.0, b=0.0, a=1.0))
            sph.pose.position.x, sph.pose.position.y, sph.pose.position.z = (float(v) for v in x)
            sph.pose.orientation.w = 1.0
            sph.size.x = sph.size.y = sph.size.z = 0.01
            ent.spheres.append(sph)
        update.entities.append(ent)
        return update

    def _raw(self, side: str, pts: np.ndarray) -> np.ndarray:
        """Undistorted pixel positions (the rows' 2D columns) in the raw image of camera
        ``side`` (through its lens: :func:`cgavs.vision.lens.distort_pixels`), where Foxglove
        draws them over the recording's camera topic; unchanged without cameras."""
        return _raw_points(self.cameras, side, pts)

    def _annotation_points(self, rows: list[dict], side: str) -> list[tuple[list, Any]]:
        """Per row, camera ``side``'s annotation geometry in raw pixels: ``(lines, centre)``,
        ``lines`` the detected and the reprojected line as ``(colour, LINE_SAMPLES points)``
        (clipped to the image; those the row has and that meet the image), ``centre`` the mass
        centre ``[x, y]`` or None. All rows' lines are clipped in one
        :func:`~cgavs.vision.image_lines.line_segment_in_image` call, sampled by
        :func:`_samples`, and all their points taken through the lens in one call (per-line
        and per-point arithmetic, so the numbers are those of one call per row: 'triangulate
        -o x.mcap' was ~10x slower than CSV, most of it per-call overhead here)."""
        from cgavs.vision.image_lines import line_segment_in_image

        wanted: list[tuple[int, dict]] = []  # (row index, colour) of each line to draw
        thetas: list[float] = []
        offsets: list[float] = []
        if self.image_size is not None:
            for i, row in enumerate(rows):
                for key, color in ((f"{side}_theta", _GREEN), (f"{side}_reproj_theta", _RED)):
                    r = row.get(key.replace("theta", "r"))
                    if row.get(key) is not None and r is not None:
                        wanted.append((i, color))
                        thetas.append(row[key])
                        offsets.append(r)
        lines: list[list] = [[] for _ in rows]
        parts: list[np.ndarray] = []
        owners: list[tuple[int, Any]] = []  # per part: row, colour (None: the mass centre)
        if wanted:
            segs = line_segment_in_image(np.array(thetas), np.array(offsets), self.image_size)
            ok = np.all(np.isfinite(segs), axis=1)
            samples = _samples(segs[ok])
            for (i, color), pts in zip((w for w, good in zip(wanted, ok, strict=True) if good), samples,
                                       strict=True):
                parts.append(pts)
                owners.append((i, color))
        for i, row in enumerate(rows):
            if row.get(f"{side}_cx") is not None and row.get(f"{side}_cy") is not None:
                parts.append(np.array([[row[f"{side}_cx"], row[f"{side}_cy"]]]))
                owners.append((i, None))
        centres: list[Any] = [None] * len(rows)
        if parts:
            raw = self._raw(side, np.concatenate(parts)).tolist()
            at = 0
            for (i, color), part in zip(owners, parts, strict=True):
                got = raw[at:at + len(part)]
                at += len(part)
                if color is None:
                    centres[i] = got[0]
                else:
                    lines[i].append((color, got))
        return list(zip(lines, centres, strict=True))

    @staticmethod
    def _annotations(lines: list, centre: Any, t: int):
        """The ImageAnnotations of one camera and row: the lines (:meth:`_annotation_points`) as
        line strips and the mass centre as a circle."""
        pb = _protobuf()
        msg = pb.ImageAnnotations()
        for color, pts in lines:
            p = pb.PointsAnnotation(type=pb.PointsAnnotation.LINE_STRIP, thickness=2.0,
                                    outline_color=pb.Color(**color),
                                    points=[pb.Point2(x=x, y=y) for x, y in pts])
            p.timestamp.FromNanoseconds(t)
            msg.points.append(p)
        if centre is not None:
            cx, cy = centre
            c = pb.CircleAnnotation(diameter=8.0, thickness=2.0, position=pb.Point2(x=cx, y=cy),
                                    outline_color=pb.Color(**_YELLOW))
            c.timestamp.FromNanoseconds(t)
            msg.circles.append(c)
        return msg


def _samples(segs: np.ndarray) -> np.ndarray:
    """``LINE_SAMPLES`` points from ``(x0, y0)`` to ``(x1, y1)`` of each segment ``(n, 4)`` ->
    ``(n, LINE_SAMPLES, 2)``: ``np.linspace(seg[:2], seg[2:], LINE_SAMPLES)`` per segment, in
    numpy's own arithmetic (``arange * step + start``, or ``arange / div * delta + start`` when a
    coordinate does not change, and the end point exactly), for all segments at once."""
    start, stop = segs[:, None, :2], segs[:, None, 2:]
    div = LINE_SAMPLES - 1
    delta = stop - start
    step = delta / div
    y = np.arange(LINE_SAMPLES, dtype=float).reshape(1, -1, 1)
    flat = np.any(step == 0, axis=2, keepdims=True)  # linspace's any_step_zero, per segment
    y = np.where(flat, (y / div) * delta, y * step)
    y += start
    y[:, -1] = stop[:, 0]
    return y


_GREEN = {"r": 0.0, "g": 1.0, "b": 0.0, "a": 1.0}
_RED = {"r": 1.0, "g": 0.2, "b": 0.2, "a": 1.0}
_YELLOW = {"r": 1.0, "g": 1.0, "b": 0.0, "a": 1.0}


@functools.cache
def _protobuf() -> Any:
    """The Foxglove protobuf classes of the annotations, imported once (an import statement
    per message had cost about 0.3 ms a row)."""
    from types import SimpleNamespace

    from foxglove_schemas_protobuf.CircleAnnotation_pb2 import CircleAnnotation
    from foxglove_schemas_protobuf.Color_pb2 import Color
    from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
    from foxglove_schemas_protobuf.Point2_pb2 import Point2
    from foxglove_schemas_protobuf.PointsAnnotation_pb2 import PointsAnnotation

    return SimpleNamespace(CircleAnnotation=CircleAnnotation, Color=Color, ImageAnnotations=ImageAnnotations,
                           Point2=Point2, PointsAnnotation=PointsAnnotation)


def _raw_points(cameras: dict | None, side: str, pts: np.ndarray) -> np.ndarray:
    if cameras is None or side not in cameras:
        return pts
    from cgavs.vision.lens import distort_pixels

    K, dist = cameras[side]
    return distort_pixels(K, dist, pts)


class McapRows(list):
    """The rows :func:`read_mcap_rows` read (a list), with ``warning``: why the summary section
    could not be used when the rows were read linearly but completely (``None`` otherwise)."""

    warning: str | None = None


class McapRowsTruncated(InputError):
    """A results MCAP that ends (or is damaged) before its data section does: ``rows`` are the
    rows of every message read before the damage (each intact: a chunk is only used once its
    CRC matched), the message says how far the read got."""

    def __init__(self, path: Any, message: str, rows: list[dict]) -> None:
        super().__init__(path, message)
        self.rows = rows


def _row_of(message: Any, channel: Any, path: Any, count: int) -> dict:
    if channel.message_encoding != "json":
        raise InputError(path, f"{ROWS_TOPIC}: expected JSON, got {channel.message_encoding}")
    try:
        return json.loads(message.data)
    # (the indexed read checks no CRC: a damaged chunk that still decompresses ends here)
    except (ValueError, RecursionError) as exc:
        raise InputError(path, f"{ROWS_TOPIC} message {count}: invalid JSON: {exc}") from None


#: what mcap's readers raise on a damaged or cut file (EOFError, struct.error: a record cut short;
#: ZstdError: a damaged compressed chunk)
_DAMAGE = (McapError, ValueError, OSError, EOFError, RecursionError, struct.error, ZstdError)


def read_mcap_rows(path: Path | str, data: bytes | None = None) -> McapRows:
    """The JSON rows of ``/cgavs/references`` in an MCAP written by :class:`McapResultsWriter`:
    the file ``path``, or with ``data`` those bytes (standard input; ``path`` names them in
    messages).

    The log is read through its summary (index) first; when that fails (a truncated file has
    no footer, a damaged summary), it is read again linearly from the start, as the image-log
    reader does (:mod:`cgavs.io.mcap_source`): every row up to the data section's end is
    returned with :attr:`McapRows.warning` set, and a file that ends or is damaged before it
    raises :class:`McapRowsTruncated` holding the rows read before the damage and saying how
    far it got. Before, a file cut by 50 bytes (its footer) was 'cannot read MCAP results
    after 0 rows: unknown (opcode 0) record has length ... that exceeds limit'."""
    from mcap.reader import make_reader

    with open(path, "rb") if data is None else io.BytesIO(data) as fh:
        if fh.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise InputError(path, "not an MCAP file (bad magic bytes)")
        fh.seek(0)
        rows = McapRows()
        try:
            reader = make_reader(fh)
            for _schema, channel, message in reader.iter_messages(topics=[ROWS_TOPIC]):
                rows.append(_row_of(message, channel, path, len(rows)))
        except _DAMAGE as exc:
            indexed_problem = exc
        else:
            if not rows:
                raise InputError(path, f"no {ROWS_TOPIC} messages: not a cgavs results MCAP")
            return rows
        rows = _read_linearly(fh, path, indexed_problem)
    if not rows:
        raise InputError(path, f"no {ROWS_TOPIC} messages: not a cgavs results MCAP")
    return rows


def _read_linearly(fh: IO[bytes], path: Any, indexed_problem: BaseException) -> McapRows:
    """The rows of a linear read of ``fh`` (see :func:`read_mcap_rows`)."""
    from mcap.records import Channel, DataEnd, Message
    from mcap.stream_reader import StreamReader

    from cgavs.io.mcap_source import describe_damage
    from cgavs.text import counted

    fh.seek(0, io.SEEK_END)
    size = fh.tell()
    fh.seek(0)
    rows = McapRows()
    channels: dict[int, Any] = {}
    offset = len(MCAP_MAGIC)  # (checked by the caller)
    try:
        for record in StreamReader(fh, skip_magic=False, validate_crcs=True, record_size_limit=size).records:
            offset = fh.tell()
            if isinstance(record, DataEnd):
                problem = describe_damage(indexed_problem)
                rows.warning = (f"{path}: summary section unusable ({problem}); read the rows "
                                f"linearly: {counted(len(rows), 'row')}, the whole data section")
                return rows
            if isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Message):
                channel = channels.get(record.channel_id)
                if channel is not None and channel.topic == ROWS_TOPIC:
                    rows.append(_row_of(record, channel, path, len(rows)))
        reason = "the file ends before the data section's end"
    except _DAMAGE as exc:
        reason = "the file ends inside a record" if isinstance(exc, EndOfFile) else describe_damage(exc)
    last = f"last frame {rows[-1].get('frame')}, " if rows else ""
    raise McapRowsTruncated(path, f"truncated or corrupt MCAP: read stopped after "
                                  f"{counted(len(rows), 'row')} ({last}byte {offset} of {size}, "
                                  f"linear read): {reason}", rows)
