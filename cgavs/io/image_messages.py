"""Image messages (ROS 2 and Foxglove) to ``uint8`` BGR/grey arrays.

Supported message types (schema names):

- ``sensor_msgs/msg/Image`` (ROS 2, CDR) and ``foxglove.RawImage`` (protobuf or JSON):
  ``width``, ``height``, ``encoding``, ``step`` (bytes per row, may include padding at the end
  of each row, which is skipped) and ``data``; ROS's ``is_bigendian`` selects the byte order
  of 16-bit data (Foxglove data is little-endian).
- ``sensor_msgs/msg/CompressedImage`` and ``foxglove.CompressedImage``: ``format`` and
  ``data``; JPEG, PNG, WebP, BMP and TIFF are decoded by OpenCV (ROS image_transport strings
  such as ``"rgb8; jpeg compressed bgr8"`` are understood: the JPEG holds BGR).

Raw encodings (every conversion is one numpy/OpenCV call on the whole image):

=====================================  ==========================================
``mono8``, ``8UC1``                    grey as is
``bgr8``, ``8UC3``                     BGR as is
``rgb8``                               RGB -> BGR
``bgra8``, ``8UC4`` / ``rgba8``        alpha dropped (RGBA -> BGR)
``mono16``, ``16UC1``                  grey, scaled by 1/256 (``v >> 8``)
``bayer_rggb8`` ... ``bayer_grbg8``    demosaiced by OpenCV (``COLOR_BayerRGGB2BGR`` ...)
``bayer_*16``                          demosaiced in 16 bit, then scaled by 1/256
``uyvy``/``yuv422``, ``yuyv``/``yuv422_yuy2``  OpenCV's YUV 4:2:2 -> BGR
=====================================  ==========================================

Anything else (``32FC1``, ``16SC1``, ``nv12``, ``compressedDepth`` ...) raises
:class:`UnsupportedImage` naming the encoding; a message whose data is too short for its
size, or a compressed image that does not decode, raises
:class:`cgavs.io.images.ImageDecodeError`.
"""

from __future__ import annotations

import base64
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from cgavs.io.images import ImageDecodeError, decode_image_bytes, normalise_image

RAW_SCHEMAS = frozenset({"sensor_msgs/msg/Image", "foxglove.RawImage"})
COMPRESSED_SCHEMAS = frozenset({"sensor_msgs/msg/CompressedImage", "foxglove.CompressedImage"})
IMAGE_SCHEMAS = RAW_SCHEMAS | COMPRESSED_SCHEMAS

# encoding -> (channels, numpy dtype, OpenCV conversion or None)
_RAW: dict[str, tuple[int, str, int | None]] = {
    "mono8": (1, "u1", None),
    "8uc1": (1, "u1", None),
    "bgr8": (3, "u1", None),
    "8uc3": (3, "u1", None),
    "rgb8": (3, "u1", cv2.COLOR_RGB2BGR),
    "bgra8": (4, "u1", cv2.COLOR_BGRA2BGR),
    "8uc4": (4, "u1", cv2.COLOR_BGRA2BGR),
    "rgba8": (4, "u1", cv2.COLOR_RGBA2BGR),
    "mono16": (1, "u2", None),
    "16uc1": (1, "u2", None),
    "uyvy": (2, "u1", cv2.COLOR_YUV2BGR_UYVY),
    "yuv422": (2, "u1", cv2.COLOR_YUV2BGR_UYVY),
    "yuyv": (2, "u1", cv2.COLOR_YUV2BGR_YUYV),
    "yuv422_yuy2": (2, "u1", cv2.COLOR_YUV2BGR_YUYV),
}
_BAYER = {
    "rggb": cv2.COLOR_BayerRGGB2BGR,
    "bggr": cv2.COLOR_BayerBGGR2BGR,
    "gbrg": cv2.COLOR_BayerGBRG2BGR,
    "grbg": cv2.COLOR_BayerGRBG2BGR,
}
for _pattern, _code in _BAYER.items():
    _RAW[f"bayer_{_pattern}8"] = (1, "u1", _code)
    _RAW[f"bayer_{_pattern}16"] = (1, "u2", _code)

#: Raw encodings accepted (lower case).
RAW_ENCODINGS = tuple(sorted(_RAW))
#: Compressed formats accepted (words looked for in the ``format`` string).
COMPRESSED_FORMATS = ("jpeg", "jpg", "png", "webp", "bmp", "tiff")


class UnsupportedImage(ValueError):
    """An image encoding or compressed format that cgavs cannot convert."""


@dataclass(frozen=True)
class ImageMessage:
    """The fields of an image message that matter, whatever its schema and encoding.

    ``kind`` is ``'raw'`` (width, height, encoding, step, is_bigendian, data) or
    ``'compressed'`` (format, data).
    """

    kind: str
    data: bytes
    width: int = 0
    height: int = 0
    encoding: str = ""
    step: int = 0
    is_bigendian: bool = False
    format: str = ""


def _field(message: Any, name: str, default: Any = None) -> Any:
    if isinstance(message, dict):
        return message.get(name, default)
    return getattr(message, name, default)


def image_message(schema_name: str, message: Any) -> ImageMessage:
    """Pick the image fields out of a decoded ROS 2 / protobuf object or a JSON dict.

    JSON ``data`` is base64 text (Foxglove's JSON encoding of ``bytes``).
    """
    data = _field(message, "data", b"")
    if isinstance(data, str):
        data = base64.b64decode(data, validate=True)
    elif isinstance(data, list):
        data = bytes(data)
    if schema_name in COMPRESSED_SCHEMAS:
        return ImageMessage("compressed", bytes(data), format=str(_field(message, "format", "")))
    return ImageMessage(
        "raw",
        bytes(data),
        width=int(_field(message, "width", 0)),
        height=int(_field(message, "height", 0)),
        encoding=str(_field(message, "encoding", "")),
        step=int(_field(message, "step", 0)),
        is_bigendian=bool(_field(message, "is_bigendian", False)),
    )


def stamp_field(schema_name: str) -> str:
    """The name of the capture-stamp field of an image schema, for messages: ROS 2's
    ``header.stamp``, Foxglove's ``timestamp``."""
    return "timestamp" if schema_name.startswith("foxglove.") else "header.stamp"


def _time_ns(time: Any) -> int | None:
    """A time object or dict in ns: ROS 2 ``builtin_interfaces/Time`` (``sec``, ``nanosec``),
    protobuf ``google.protobuf.Timestamp`` (``seconds``, ``nanos``) or Foxglove JSON (``sec``,
    ``nsec``); ``None`` when it has no seconds field."""
    for sec_name, ns_names in (("sec", ("nanosec", "nsec")), ("seconds", ("nanos",))):
        sec = _field(time, sec_name)
        if sec is not None:
            nsec = next((v for v in (_field(time, n) for n in ns_names) if v is not None), 0)
            return int(sec) * 1_000_000_000 + int(nsec)
    return None


def header_stamp_ns(message: Any) -> int | None:
    """The capture stamp (ns) of a decoded image message (ROS 2 object, protobuf object or JSON
    dict): ``header.stamp`` when the message has a header (ROS 2), else ``timestamp`` (Foxglove);
    ``None`` when it has neither, or a protobuf ``timestamp`` that was never set. Zero is returned
    as 0: the caller decides that it means "not set"."""
    header = _field(message, "header")
    if header is not None:
        stamp = _field(header, "stamp")
        return None if stamp is None else _time_ns(stamp)
    has_field = getattr(message, "HasField", None)
    if has_field is not None:  # protobuf: an unset sub-message reads as zeros
        try:
            if not has_field("timestamp"):
                return None
        except ValueError:  # the schema has no such field
            return None
    stamp = _field(message, "timestamp")
    return None if stamp is None else _time_ns(stamp)


def check_supported(msg: ImageMessage) -> None:
    """Raise :class:`UnsupportedImage` unless the encoding/format is one cgavs converts."""
    if msg.kind == "raw":
        if msg.encoding.lower() not in _RAW:
            raise UnsupportedImage(
                f"unsupported image encoding {msg.encoding!r} (supported: "
                f"{', '.join(RAW_ENCODINGS)})"
            )
        return
    fmt = msg.format.lower()
    if "compresseddepth" in fmt.replace(" ", ""):
        raise UnsupportedImage(f"unsupported compressed format {msg.format!r} (depth images)")
    if fmt and not any(word in fmt for word in COMPRESSED_FORMATS):
        raise UnsupportedImage(
            f"unsupported compressed format {msg.format!r} (supported: "
            f"{', '.join(COMPRESSED_FORMATS)})"
        )


def raw_to_array(msg: ImageMessage) -> np.ndarray:
    """Convert a raw image message (see the table in the module docstring).

    ``bgr8``/``mono8`` without row padding (the common case) come back as a read-only view of
    ``msg.data``, without a copy."""
    check_supported(msg)
    channels, dtype, code = _RAW[msg.encoding.lower()]
    item = np.dtype(dtype).itemsize
    w, h = msg.width, msg.height
    row = w * channels * item
    step = msg.step or row
    if w <= 0 or h <= 0:
        raise ImageDecodeError(f"bad image size {w}x{h}")
    if step < row:
        raise ImageDecodeError(f"step {step} is shorter than a row ({row} bytes)")
    if len(msg.data) < step * (h - 1) + row:
        raise ImageDecodeError(
            f"{len(msg.data)} data bytes, expected {step * h} for {w}x{h} {msg.encoding}"
        )
    if item == 1 and code is None and step == row:  # bgr8, mono8 ...: the bytes as they are
        pixels = np.frombuffer(msg.data, dtype=np.uint8, count=h * row)
        return pixels.reshape((h, w, channels) if channels > 1 else (h, w))
    buffer = np.frombuffer(msg.data, dtype=np.uint8)
    # Rows of `step` bytes; keep the first `row` bytes of each (drops the padding).
    rows = np.lib.stride_tricks.as_strided(buffer, shape=(h, row), strides=(step, 1))
    order = ">" if msg.is_bigendian else "<"
    pixels = np.ascontiguousarray(rows).view(order + dtype).reshape(h, w, channels)
    pixels = pixels.astype(np.dtype(dtype).newbyteorder("="), copy=False)
    if channels == 1:
        pixels = pixels[:, :, 0]
    if code is not None:
        pixels = cv2.cvtColor(pixels, code)
    return normalise_image(pixels)


def message_to_array(msg: ImageMessage) -> np.ndarray:
    """Decode any :class:`ImageMessage` to ``uint8`` BGR or grey."""
    if msg.kind == "raw":
        return raw_to_array(msg)
    check_supported(msg)
    return decode_image_bytes(msg.data)
