"""Decoding image files and buffers into the arrays every cgavs stage works on.

Every image that leaves :mod:`cgavs.io` is a C-contiguous ``uint8`` numpy array, either
BGR ``(H, W, 3)`` (OpenCV's channel order) or grey ``(H, W)``. Conversions, all done by
numpy/OpenCV on whole arrays:

- 16-bit images (PNG/TIFF ``mono16``, ROS ``mono16``/``16UC1``): scaled linearly by
  1/256 (``v >> 8``), i.e. the full 16-bit range maps onto the full 8-bit range. A 16-bit
  log that uses only the low bits (12-bit sensors) therefore comes out dark; use
  :func:`decode_image_bytes` with ``keep_depth=True`` to get the raw ``uint16`` values.
- 4-channel images (BGRA/RGBA): the alpha channel is dropped.
- Grey images stay grey (no fake colour); :func:`to_grey` and :func:`to_bgr` convert
  either way (board detection wants grey, colour segmentation wants BGR).

A file or buffer that OpenCV cannot decode, or a JPEG/PNG whose end marker is missing
(truncated: libjpeg would otherwise pad the missing rows with grey and say nothing),
raises :class:`ImageDecodeError`; image sources turn that into a frame with ``error`` set.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

#: File name extensions (lower case, with the dot) that are treated as images.
IMAGE_EXTENSIONS: frozenset[str] = frozenset(
    {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm", ".pnm", ".webp"}
)

_JPEG_SOI = b"\xff\xd8"
_JPEG_EOI = b"\xff\xd9"
_PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
_PNG_IEND = b"IEND\xaeB`\x82"


class ImageDecodeError(ValueError):
    """An image buffer that cannot be decoded (corrupt, truncated or not an image)."""


def is_image_file(path: str | Path) -> bool:
    """True when ``path`` has one of the :data:`IMAGE_EXTENSIONS` (case-insensitive)."""
    return Path(path).suffix.lower() in IMAGE_EXTENSIONS


def check_complete(data: bytes | memoryview) -> None:
    """Raise :class:`ImageDecodeError` when a JPEG or PNG buffer lacks its end marker.

    A JPEG must end (after trailing zero/whitespace padding) with EOI ``FF D9``; a PNG must
    contain its ``IEND`` chunk in the last 64 bytes. Other formats are left to OpenCV.
    """
    head = bytes(data[:8])
    if head.startswith(_JPEG_SOI):
        tail = bytes(data[-64:]).rstrip(b"\x00\r\n\t ")
        if not tail.endswith(_JPEG_EOI):
            raise ImageDecodeError("truncated JPEG (no end-of-image marker)")
    elif head == _PNG_MAGIC:
        if _PNG_IEND not in bytes(data[-64:]):
            raise ImageDecodeError("truncated PNG (no IEND chunk)")


def normalise_image(image: np.ndarray, *, keep_depth: bool = False) -> np.ndarray:
    """Bring a decoded array to ``uint8`` BGR ``(H, W, 3)`` or grey ``(H, W)``.

    16-bit data is scaled by 1/256 unless ``keep_depth``; float data in [0, 1] is scaled by
    255; an alpha channel is dropped; ``(H, W, 1)`` becomes ``(H, W)``.
    """
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if image.ndim == 3 and image.shape[2] == 4:
        image = cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
    if image.ndim not in (2, 3) or (image.ndim == 3 and image.shape[2] != 3):
        raise ImageDecodeError(f"unsupported image shape {image.shape}")
    if image.dtype == np.uint16 and not keep_depth:
        image = (image >> 8).astype(np.uint8)
    elif image.dtype in (np.float32, np.float64):
        image = np.clip(image * 255.0 + 0.5, 0, 255).astype(np.uint8)
    elif image.dtype == np.int8:
        image = image.view(np.uint8)
    elif image.dtype not in (np.uint8, np.uint16):
        raise ImageDecodeError(f"unsupported pixel type {image.dtype}")
    return np.ascontiguousarray(image)


def decode_image_bytes(data: bytes | memoryview, *, keep_depth: bool = False) -> np.ndarray:
    """Decode an encoded image (JPEG, PNG, TIFF, BMP, ...) held in memory.

    Returns ``uint8`` BGR or grey (see the module docstring); raises
    :class:`ImageDecodeError` for an empty, truncated or undecodable buffer.
    """
    if len(data) == 0:
        raise ImageDecodeError("empty image data")
    check_complete(data)
    buffer = np.frombuffer(data, dtype=np.uint8)
    image = cv2.imdecode(buffer, cv2.IMREAD_UNCHANGED)
    if image is None or image.size == 0:
        raise ImageDecodeError("not a decodable image")
    return normalise_image(image, keep_depth=keep_depth)


def read_image(path: str | Path, *, keep_depth: bool = False) -> np.ndarray:
    """Read and decode an image file (see :func:`decode_image_bytes`).

    Raises :class:`OSError` when the file cannot be read and :class:`ImageDecodeError`
    when its content is not a complete image.
    """
    return decode_image_bytes(Path(path).read_bytes(), keep_depth=keep_depth)


def to_grey(image: np.ndarray) -> np.ndarray:
    """Grey ``(H, W)`` view of a BGR or grey image (grey input is returned as is)."""
    if image.ndim == 2:
        return image
    return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)


def to_bgr(image: np.ndarray) -> np.ndarray:
    """BGR ``(H, W, 3)`` version of a grey or BGR image (BGR input is returned as is)."""
    if image.ndim == 3:
        return image
    return cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
