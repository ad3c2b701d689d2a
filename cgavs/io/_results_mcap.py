"""MCAP results: the rows as JSON plus Foxglove scene and image annotations (see cgavs.io.results).

Log and publish time of every message is the frame's stamp (ns), so the file's bytes depend
only on the rows. Foxglove messages use the protobuf schemas of ``foxglove-schemas-protobuf``.
"""

from __future__ import annotations

import io
import json
import math
from pathlib import Path
from typing import IO, Any

import numpy as np
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

from cgavs.errors import InputError

ROWS_TOPIC = "/cgavs/references"
SCENE_TOPIC = "/cgavs/scene"
ANNOTATION_TOPICS = {"left": "/cgavs/left/annotations", "right": "/cgavs/right/annotations"}
FRAME_ID = "left_camera"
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
        t = _time_ns(row.get("stamp"), row["frame"])
        seq = self._seq
        self._seq += 1
        data = json.dumps(row, allow_nan=False, separators=(",", ":")).encode()
        self._w.add_message(self._rows, log_time=t, data=data, publish_time=t, sequence=seq)
        self._w.add_message(self._scene, log_time=t, data=self._scene_update(row, t).SerializeToString(),
                            publish_time=t, sequence=seq)
        for side in ("left", "right"):
            msg = self._annotations(row, side, t)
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

    def _annotations(self, row: dict, side: str, t: int):
        from foxglove_schemas_protobuf.CircleAnnotation_pb2 import CircleAnnotation
        from foxglove_schemas_protobuf.Color_pb2 import Color
        from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
        from foxglove_schemas_protobuf.Point2_pb2 import Point2
        from foxglove_schemas_protobuf.PointsAnnotation_pb2 import PointsAnnotation

        from cgavs.vision.image_lines import line_segment_in_image

        msg = ImageAnnotations()
        if self.image_size is not None:
            w, h = self.image_size
            for key, color in ((f"{side}_theta", Color(r=0.0, g=1.0, b=0.0, a=1.0)),
                               (f"{side}_reproj_theta", Color(r=1.0, g=0.2, b=0.2, a=1.0))):
                rkey = key.replace("theta", "r")
                if row.get(key) is None or row.get(rkey) is None:
                    continue
                seg = line_segment_in_image(np.array(row[key]), np.array(row[rkey]), (w, h))
                if not np.all(np.isfinite(seg)):
                    continue
                pts = self._raw(side, np.linspace(seg[:2], seg[2:], LINE_SAMPLES))
                p = PointsAnnotation(type=PointsAnnotation.LINE_STRIP, thickness=2.0, outline_color=color,
                                     points=[Point2(x=float(x), y=float(y)) for x, y in pts])
                p.timestamp.FromNanoseconds(t)
                msg.points.append(p)
        if row.get(f"{side}_cx") is not None and row.get(f"{side}_cy") is not None:
            (cx, cy), = self._raw(side, np.array([[row[f"{side}_cx"], row[f"{side}_cy"]]]))
            c = CircleAnnotation(diameter=8.0, thickness=2.0, position=Point2(x=float(cx), y=float(cy)),
                                 outline_color=Color(r=1.0, g=1.0, b=0.0, a=1.0))
            c.timestamp.FromNanoseconds(t)
            msg.circles.append(c)
        return msg


def _raw_points(cameras: dict | None, side: str, pts: np.ndarray) -> np.ndarray:
    if cameras is None or side not in cameras:
        return pts
    from cgavs.vision.lens import distort_pixels

    K, dist = cameras[side]
    return distort_pixels(K, dist, pts)


def read_mcap_rows(path: Path | str, data: bytes | None = None) -> list[dict]:
    """The JSON rows of ``/cgavs/references`` in an MCAP written by :class:`McapResultsWriter`:
    the file ``path``, or with ``data`` those bytes (standard input; ``path`` names them in
    messages)."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    rows: list[dict] = []
    try:
        with open(path, "rb") if data is None else io.BytesIO(data) as fh:
            reader = make_reader(fh)
            for _schema, channel, message in reader.iter_messages(topics=[ROWS_TOPIC]):
                if channel.message_encoding != "json":
                    raise InputError(path, f"{ROWS_TOPIC}: expected JSON, got {channel.message_encoding}")
                rows.append(json.loads(message.data))
    except (McapError, ValueError, OSError, EOFError, RecursionError) as exc:
        raise InputError(path, f"cannot read MCAP results after {len(rows)} rows: {exc}") from None
    if not rows:
        raise InputError(path, f"no {ROWS_TOPIC} messages: not a cgavs results MCAP")
    return rows
