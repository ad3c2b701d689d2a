"""Edge pixels of the segmented object (paper Sec. IV-A: "converted to an edge image using an
appropriate edge filter").

Two sources and two operators, chosen in the config (``edges.source``, ``edges.method``):

* ``source: mask`` — the edge image of the binary component mask (its outline only; the default,
  immune to texture and shading); ``source: image`` — the grey image with everything outside the
  component set to 0, so the outline (object against 0) *and* the object's inner edges count.
* ``method: canny`` — ``cv2.Canny(low, high)`` (thin, non-maximum-suppressed edges);
  ``method: sobel`` — pixels whose 3x3 Sobel magnitude is at least ``sobel_threshold`` times the
  largest one in the object's box (thicker edges, more pixels).

Each edge pixel also gets its gradient angle ``psi = atan2(gy, gx)`` (radians, image axes:
x right, y down) from a 5x5 Sobel of the same source, used by the detector's mirror weighting.
Positions are integer *raw* pixels; with ``edges.subpixel`` (default) ``analyse_image`` moves
them to the colour-gradient maximum across the edge (:mod:`cgavs.vision.subpixel`), then
:mod:`cgavs.vision.lens` tables move them to undistorted ones.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from cgavs.vision.segmentation import Component

_PAD = 3


@dataclass(frozen=True)
class EdgeParams:
    """See the module docstring; thresholds are on 8-bit grey levels (Canny) or a fraction of
    the largest gradient magnitude (Sobel); ``subpixel``/``subpixel_sigma``: see
    :mod:`cgavs.vision.subpixel` (applied by ``analyse_image``)."""

    method: str = "canny"
    source: str = "mask"
    canny_low: float = 50.0
    canny_high: float = 150.0
    sobel_threshold: float = 0.25
    subpixel: bool = True
    subpixel_sigma: float = 1.0


@dataclass(frozen=True)
class EdgePixels:
    """Integer raw pixel positions ``x, y`` (int32) and gradient angles ``psi`` (float32)."""

    x: np.ndarray
    y: np.ndarray
    psi: np.ndarray

    @property
    def count(self) -> int:
        return int(self.x.size)


def _roi(shape: tuple[int, ...], bbox: tuple[int, int, int, int]) -> tuple[int, int, int, int]:
    x, y, w, h = bbox
    x0, y0 = max(x - _PAD, 0), max(y - _PAD, 0)
    x1, y1 = min(x + w + _PAD, shape[1]), min(y + h + _PAD, shape[0])
    return x0, y0, x1, y1


def edge_pixels(image: np.ndarray, comp: Component, params: EdgeParams) -> EdgePixels:
    """Edge pixels of the component ``comp`` of ``image`` (BGR or grey), see the module
    docstring. Works inside the component's box (plus a small margin) only."""
    x0, y0, x1, y1 = _roi(image.shape, comp.bbox)
    bx, by, bw, bh = comp.bbox
    mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
    mask[by - y0:by - y0 + bh, bx - x0:bx - x0 + bw] = comp.roi_mask
    if params.source == "mask":
        src = mask
    elif params.source == "image":
        grey = image[y0:y1, x0:x1]
        if grey.ndim == 3:
            grey = cv2.cvtColor(grey, cv2.COLOR_BGR2GRAY)
        src = cv2.bitwise_and(grey, mask)
    else:
        raise ValueError(f"unknown edge source {params.source!r}")
    if params.method == "canny":
        edges = cv2.Canny(src, params.canny_low, params.canny_high, L2gradient=True)
    elif params.method == "sobel":
        sx = cv2.Sobel(src, cv2.CV_32F, 1, 0, ksize=3)
        sy = cv2.Sobel(src, cv2.CV_32F, 0, 1, ksize=3)
        mag = cv2.magnitude(sx, sy)
        top = float(mag.max())
        edges = (mag >= params.sobel_threshold * top).astype(np.uint8) if top > 0 else mag.astype(np.uint8)
    else:
        raise ValueError(f"unknown edge method {params.method!r}")
    pts = cv2.findNonZero(edges)  # row-major like np.nonzero, 5x faster
    if pts is None:
        empty = np.empty(0, np.int32)
        return EdgePixels(x=empty, y=empty.copy(), psi=np.empty(0, np.float32))
    pts = pts.reshape(-1, 2)
    xs, ys = pts[:, 0], pts[:, 1]
    gx, gy = sobel5_at(src, xs, ys)
    psi = np.arctan2(gy, gx).astype(np.float32, copy=False)
    return EdgePixels(x=(xs + x0).astype(np.int32, copy=False), y=(ys + y0).astype(np.int32, copy=False),
                      psi=psi)


def sobel5_at(src: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``cv2.Sobel(src, CV_32F, 1, 0, ksize=5)`` and ``(0, 1)`` of an 8-bit image, only at the
    pixels ``(xs, ys)`` (float32, bit-identical to OpenCV's; OpenCV's default border
    ``BORDER_REFLECT_101``). Computed as the two 16-bit Sobel images of the box, read at the
    pixels: the 5x5 kernels' absolute weights sum to 96, so ``|g| <= 255 * 96 = 24480`` fits in
    ``int16`` and the integer sums are exact, as are their float32 values. For ~435 edge pixels
    in a ~17,000-pixel box this costs 47 us against 65 us for a gather of the pixels' 5x5
    neighbourhoods (the float32 filters: 60 us)."""
    at = ys.astype(np.intp) * src.shape[1] + xs
    gx = cv2.Sobel(src, cv2.CV_16S, 1, 0, ksize=5).ravel().take(at).astype(np.float32)
    gy = cv2.Sobel(src, cv2.CV_16S, 0, 1, ksize=5).ravel().take(at).astype(np.float32)
    return gx, gy
