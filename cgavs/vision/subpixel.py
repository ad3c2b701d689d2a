"""Sub-pixel edge positions: move integer edge pixels to the colour-gradient maximum.

The edge pixels of :mod:`cgavs.vision.edges` come from the binary component mask, so they sit on
the integer grid and on one side of the true outline (Canny's tie-break between the two pixels
of a step): +-0.5 px of position noise, which becomes ~0.1-0.3 deg of line-angle noise for a
100-pixel object and, through the small angle between the two back-projected planes of a stereo
rig, several times that in 3D. The image itself knows better: the object's outline is where the
colour changes fastest across it.

For an edge pixel ``p`` with gradient angle ``psi`` (unit normal ``n = (cos psi, sin psi)``,
image axes x right, y down) the colour-gradient strength across the edge is sampled at
``t = -reach .. reach`` pixels along the normal (``reach`` = 3: the mask's edge can sit up to
~2 px inside a shaded silhouette; with 2 the peak had to be an end sample and was refused,
and 480 synthetic frames lost 0.05 deg of 3D median and 10 frames to the > 3 deg tail),

    g(t) = sum_c (n . grad I_c(p + t n))^2      (c = B, G, R; grey: one channel),

with the derivative across the edge taken as the difference of two bilinear samples
(``cv2.remap``) half a pixel either side, ``n . grad I(q) ~ I(q + n/2) - I(q - n/2)``, of the
image smoothed by a Gaussian of ``sigma`` px (one remap of ``2 reach + 2`` samples per pixel;
the full 3x3 Sobel images of the box cost 30 % more time and were no more accurate: 480
synthetic frames, 3D axis median 0.46 -> 0.43 deg with the differences). The sample ``t_k`` of
largest ``g`` among the inner samples (it must be a local maximum, else the pixel stays) and
a parabola through ``g(t_k - 1), g(t_k), g(t_k + 1)`` give the offset ``t* = t_k + delta``
(``|delta| <= 0.5``), and the sub-pixel position is ``p + t* n``.
The search stays within ``reach`` px of the mask's edge, so other objects' edges further away
do not pull the outline.

:func:`undistort_points_lut` then maps these real-valued raw positions to undistorted ones by
bilinear interpolation of the per-camera tables of :mod:`cgavs.vision.lens`.
"""

from __future__ import annotations

import functools
import math

import cv2
import numpy as np

from cgavs.vision.lens import UndistortLUT

#: ``cv2.remap`` needs maps of fewer than 32767 rows and columns.
_REMAP_ROWS = 32000


def subpixel_edges(image: np.ndarray, x: np.ndarray, y: np.ndarray, psi: np.ndarray, *,
                   sigma: float = 1.0, reach: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Sub-pixel positions ``(xs, ys)`` (float64 raw pixels) of the edge pixels ``(x, y)`` with
    gradient angles ``psi`` (radians) in ``image`` (BGR ``uint8`` HxWx3 or grey HxW), see the
    module docstring. Works on the box around the pixels only. A pixel without an interior
    maximum of ``g`` (a flat or monotonic profile), or whose samples would leave the image,
    keeps its position.

    The samples are laid out sample-major, ``(2 reach + 2, n)``, so the differences and the
    channel sums run over contiguous rows; the parabola is evaluated for every pixel and kept
    where there is a peak (elementwise the same float32 operations as on the peaks alone), and
    the image-border test only runs for boxes within ``reach + 1`` of the border. Bit-identical
    to the per-pixel-row layout it replaced, 0.61 -> 0.41 ms CPU per image (960 synthetic
    views); the Gaussian blur of the box is now half of what is left."""
    if reach < 2:
        raise ValueError(f"subpixel_edges needs reach >= 2, got {reach}")
    x = np.asarray(x)
    y = np.asarray(y)
    n = x.size
    if n == 0:
        return x.astype(np.float64), y.astype(np.float64)
    h, w = image.shape[:2]
    pad = reach + 2 + math.ceil(4 * sigma)  # the samples' reach plus the blur's
    lo, hi = np.minimum.reduce, np.maximum.reduce
    xmin, xmax, ymin, ymax = lo(x), hi(x), lo(y), hi(y)
    xlo, xhi, ylo, yhi = int(xmin), int(xmax), int(ymin), int(ymax)
    x0, y0 = max(xlo - pad, 0), max(ylo - pad, 0)
    x1, y1 = min(xhi + pad + 1, w), min(yhi + pad + 1, h)
    roi = image[y0:y1, x0:x1].astype(np.float32)
    if sigma > 0:  # the same (replicated) border as the samples below
        roi = cv2.GaussianBlur(roi, (0, 0), sigma, borderType=cv2.BORDER_REPLICATE)
    psi64 = np.asarray(psi, np.float64)
    c = np.cos(psi64).astype(np.float32)
    s = np.sin(psi64).astype(np.float32)
    te = np.arange(-reach - 0.5, reach + 1.0, dtype=np.float32)[:, None]  # half-pixel steps around ts
    sx = (x - x0).astype(np.float32) + te * c  # (2 reach + 2, n)
    sy = (y - y0).astype(np.float32) + te * s
    # cv2.remap maps have fewer than 2^15 rows and columns: one column per edge pixel, in chunks
    if n <= _REMAP_ROWS:
        V = cv2.remap(roi, sx, sy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    else:
        V = np.concatenate([cv2.remap(roi, sx[:, i:i + _REMAP_ROWS], sy[:, i:i + _REMAP_ROWS],
                                      cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
                            for i in range(0, n, _REMAP_ROWS)], axis=1)
    D = V[1:] - V[:-1]  # derivative across the edge at ts = -reach .. reach
    if D.ndim == 3:  # sum over the colour channels, in their order
        g = np.square(D[..., 0])
        for ch in range(1, D.shape[2]):
            g += np.square(D[..., ch])
    else:
        g = np.square(D)
    k = 1 + g[1:-1].argmax(axis=0)  # inner samples only
    gf = g.ravel()
    at = k * n + np.arange(n)
    fm, f0, fp = gf.take(at - n), gf.take(at), gf.take(at + n)
    den = fm - 2.0 * f0 + fp
    peak = (den < 0) & (f0 >= fm) & (f0 >= fp)
    with np.errstate(divide="ignore", invalid="ignore"):  # den = 0 off the peaks, dropped below
        delta = np.minimum(np.maximum(0.5 * (fm - fp) / den, -0.5), 0.5)  # np.clip, cheaper
    t = np.where(peak, (k - reach) + delta.astype(np.float64), 0.0)  # no interior maximum: stay
    c64 = c.astype(np.float64)
    s64 = s.astype(np.float64)
    # a sample segment that leaves the image knows nothing there: stay too (|c|, |s| <= 1, so
    # only pixels within reach + 1 of the border can)
    e = reach + 1
    if xmin < e or ymin < e or xmax > w - 1 - e or ymax > h - 1 - e:
        ends_x = x[:, None] + np.array([-e, e], np.float64)[None, :] * c64[:, None]
        ends_y = y[:, None] + np.array([-e, e], np.float64)[None, :] * s64[:, None]
        inside = ((ends_x >= 0) & (ends_x <= w - 1) & (ends_y >= 0) & (ends_y <= h - 1)).all(axis=1)
        t[~inside] = 0.0
    return x + t * c64, y + t * s64


def undistort_points_lut(lut: UndistortLUT, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Undistorted positions of real-valued raw pixel positions: bilinear interpolation (float64)
    of the tables of ``lut`` (exact at pixel centres, where it equals ``lut.lookup``; beyond the
    border the last cells are extrapolated linearly; NaN positions give NaN); the two rows of
    :func:`undistort_positions_lut` of the stacked positions, in the shape of ``x``."""
    x = np.asarray(x, np.float64)
    y = np.asarray(y, np.float64)
    if lut.identity:
        return x, y
    P = np.empty((2, x.size))
    P[0] = x.ravel()
    P[1] = y.ravel()
    U = undistort_positions_lut(lut, P)
    return U[0].reshape(x.shape), U[1].reshape(y.shape)


def undistort_positions_lut(lut: UndistortLUT, P: np.ndarray) -> np.ndarray:
    """:func:`undistort_points_lut` of the positions ``P`` (``(2, n)``: rows x, y), as ``(2, n)``
    float64 (rows ux, uy; ``P`` itself as float64 for an identity table).

    The cell is ``i0 = clip(floor(x), 0, w - 2)``, taken as ``trunc(clip(x, 0, w - 2))`` (the same
    integer for every finite ``x``), and the four corners are read with flat ``take``s from the
    raveled tables: the same float64 arithmetic as 2-D fancy indexing, 0.16 -> 0.10 ms CPU per
    image (435 edge pixels). Each step is one numpy call for x and y (and for both tables):
    ~25 us less."""
    P = np.asarray(P, np.float64)
    if lut.identity:
        return P
    h, w = lut.shape
    n = P.shape[1]
    # all finite unless the sum is not (a NaN or an infinity propagates): no per-element test then
    finite = math.isfinite(float(np.add.reduce(P, axis=None)))
    if not finite:
        ok = np.isfinite(P).all(axis=0)
        finite = bool(ok.all())
    Q = P if finite else np.where(ok, P, 0.0)
    ij = np.minimum(np.maximum(Q, 0), _limits(w, h)).astype(np.intp)
    f = Q - ij  # outside [0, 1] beyond the border: linear extrapolation of the last cells
    g = 1.0 - f
    at = ij[1] * w + ij[0]
    lo, hi = (int(np.minimum.reduce(ij[1])), int(np.maximum.reduce(ij[1])) + 2) if n else (0, 0)
    tux, tuy, _ = lut.rows(lo, hi)
    # both tables' four corners (top-left, bottom-left, top-right, bottom-right) in one array
    at4 = at + np.array([0, w, 1, w + 1])[:, None]
    corners = np.empty((2, 4, n), tux.dtype)
    tux.ravel().take(at4, out=corners[0])
    tuy.ravel().take(at4, out=corners[1])
    rows = corners[:, :2] * g[0] + corners[:, 2:] * f[0]  # (2, 2, n): each table's top and bottom
    U = rows[:, 0] * g[1] + rows[:, 1] * f[1]
    return U if finite else np.where(ok, U, np.nan)


@functools.lru_cache(maxsize=8)
def _limits(w: int, h: int) -> np.ndarray:
    """``[[w - 2], [h - 2]]`` (float64, read-only): the last cell's corner in x and y."""
    lim = np.array([[w - 2.0], [h - 2.0]])
    lim.setflags(write=False)
    return lim
