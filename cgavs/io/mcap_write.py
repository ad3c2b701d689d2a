"""Write ROS 2 image messages to an MCAP log (``mcap-ros2-support``'s writer, CDR encoding).

Two message types, with their full ROS 2 definitions registered as schemas:

* ``sensor_msgs/msg/Image`` -- raw pixels: ``encoding`` ``bgr8`` (HxWx3 uint8) or ``mono8``
  (HxW), ``step = width * channels``, ``is_bigendian = 0``.
* ``sensor_msgs/msg/CompressedImage`` -- ``format = "jpeg"`` (or ``"png"``), the encoded
  BGR image in ``data``.

``header.stamp`` and the MCAP log time are the same instant (``stamp_ns`` nanoseconds). The
writer goes through :func:`cgavs.io.atomic.atomic_open`, so a crash leaves no half log.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

import cv2
import numpy as np
from mcap_ros2.writer import Writer

from cgavs.io.atomic import atomic_open

_HEADER_DEFS = """================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""

IMAGE_MSGDEF = """std_msgs/Header header
uint32 height
uint32 width
string encoding
uint8 is_bigendian
uint32 step
uint8[] data
""" + _HEADER_DEFS

COMPRESSED_IMAGE_MSGDEF = """std_msgs/Header header
string format
uint8[] data
""" + _HEADER_DEFS


def _header(stamp_ns: int, frame_id: str) -> dict:
    return {"stamp": {"sec": int(stamp_ns // 1_000_000_000), "nanosec": int(stamp_ns % 1_000_000_000)},
            "frame_id": frame_id}


class ImageMcapWriter:
    """An open MCAP log accepting raw and compressed ROS 2 images."""

    def __init__(self, writer: Writer) -> None:
        self._w = writer
        self._raw = writer.register_msgdef("sensor_msgs/msg/Image", IMAGE_MSGDEF)
        self._compressed = writer.register_msgdef("sensor_msgs/msg/CompressedImage",
                                                  COMPRESSED_IMAGE_MSGDEF)
        self._seq: dict[str, int] = {}

    def _next(self, topic: str) -> int:
        self._seq[topic] = self._seq.get(topic, -1) + 1
        return self._seq[topic]

    def write_raw(self, topic: str, stamp_ns: int, image: np.ndarray, frame_id: str = "") -> None:
        """One ``sensor_msgs/msg/Image`` (``bgr8`` or ``mono8``)."""
        img = np.ascontiguousarray(image, dtype=np.uint8)
        if img.ndim == 2:
            encoding, channels = "mono8", 1
        elif img.ndim == 3 and img.shape[2] == 3:
            encoding, channels = "bgr8", 3
        else:
            raise ValueError(f"expected HxW or HxWx3 uint8, got shape {img.shape}")
        msg = {"header": _header(stamp_ns, frame_id), "height": img.shape[0], "width": img.shape[1],
               "encoding": encoding, "is_bigendian": 0, "step": img.shape[1] * channels,
               "data": img.tobytes()}
        self._w.write_message(topic, self._raw, msg, log_time=int(stamp_ns), publish_time=int(stamp_ns),
                              sequence=self._next(topic))

    def write_compressed(self, topic: str, stamp_ns: int, image: np.ndarray, frame_id: str = "",
                         fmt: str = "jpeg", quality: int = 90) -> None:
        """One ``sensor_msgs/msg/CompressedImage`` (JPEG of the given quality, or PNG)."""
        ext, params = (".jpg", [cv2.IMWRITE_JPEG_QUALITY, int(quality)]) if fmt == "jpeg" else (".png", [])
        ok, buf = cv2.imencode(ext, image, params)
        if not ok:
            raise ValueError(f"could not encode the image as {fmt}")
        msg = {"header": _header(stamp_ns, frame_id), "format": fmt, "data": buf.tobytes()}
        self._w.write_message(topic, self._compressed, msg, log_time=int(stamp_ns),
                              publish_time=int(stamp_ns), sequence=self._next(topic))

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._w.add_metadata(name, data)


@contextlib.contextmanager
def open_image_mcap(path: str | os.PathLike[str]) -> Iterator[ImageMcapWriter]:
    """Write an MCAP log atomically: ``with open_image_mcap(p) as w: w.write_raw(...)``."""
    with atomic_open(path, "wb") as fh:
        writer = Writer(fh)
        try:
            yield ImageMcapWriter(writer)
        finally:
            writer.finish()
