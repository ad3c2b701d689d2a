"""Lens distortion for the per-image vision: look-up tables of undistorted pixel positions.

Everything that :func:`cgavs.vision.features.analyse_image` returns is in *undistorted* pixel
coordinates: the ideal pinhole image with the same ``K``. We do not resample the image; we
segment and detect edges on the raw image, then move the (integer) edge pixels and the mask
pixels to their undistorted positions

    u(p) = cv2.undistortPoints(p, K, dist, P=K)

read from a table built once per camera and image size (one ``undistortPoints`` call over all
pixel centres, cached). ``jac`` holds ``|det du/dp|`` (central differences of the table), the
area scale used for the mass centre. A camera with all-zero ``dist`` gets the identity and no
tables at all.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

_CACHE: dict[tuple, UndistortLUT] = {}
_CACHE_MAX = 8


@dataclass(frozen=True)
class UndistortLUT:
    """Undistorted position ``(ux, uy)`` of every raw pixel centre and the area scale ``jac``
    (``float32`` images of the raw image's shape); ``identity`` when the lens has no distortion
    (then the arrays are empty)."""

    K: np.ndarray
    dist: np.ndarray
    shape: tuple[int, int]
    ux: np.ndarray
    uy: np.ndarray
    jac: np.ndarray
    identity: bool

    def undistort_points(self, pts: np.ndarray) -> np.ndarray:
        """Undistort arbitrary (sub-pixel) raw positions ``(n, 2)`` -> ``(n, 2)`` float64."""
        pts = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
        if self.identity or pts.size == 0:
            return pts.copy()
        out = cv2.undistortPoints(pts.reshape(-1, 1, 2), self.K, self.dist, P=self.K,
                                  criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-10))
        return out.reshape(-1, 2)

    def lookup(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Undistorted positions of integer raw pixels ``(x, y)`` (float32 arrays)."""
        if self.identity:
            return x.astype(np.float32), y.astype(np.float32)
        return self.ux[y, x], self.uy[y, x]


def get_lut(K: np.ndarray, dist: np.ndarray, shape: tuple[int, int]) -> UndistortLUT:
    """The (cached) table for a camera and a raw image shape ``(h, w)``."""
    K = np.asarray(K, dtype=np.float64)
    dist = np.asarray(dist, dtype=np.float64).ravel()
    h, w = int(shape[0]), int(shape[1])
    key = (K.tobytes(), dist.tobytes(), h, w)
    lut = _CACHE.get(key)
    if lut is not None:
        return lut
    empty = np.empty((0, 0), np.float32)
    if not np.any(dist):
        lut = UndistortLUT(K, dist, (h, w), empty, empty, empty, True)
    else:
        xs, ys = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
        pts = np.stack([xs.ravel(), ys.ravel()], axis=1).reshape(-1, 1, 2)
        und = cv2.undistortPoints(pts, K, dist, P=K,
                                  criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-10))
        ux = und[:, 0, 0].reshape(h, w)
        uy = und[:, 0, 1].reshape(h, w)
        dxx, dxy = np.gradient(ux, axis=1), np.gradient(ux, axis=0)
        dyx, dyy = np.gradient(uy, axis=1), np.gradient(uy, axis=0)
        jac = np.abs(dxx * dyy - dxy * dyx)
        lut = UndistortLUT(K, dist, (h, w), ux.astype(np.float32), uy.astype(np.float32),
                           jac.astype(np.float32), False)
    if len(_CACHE) >= _CACHE_MAX:
        _CACHE.pop(next(iter(_CACHE)))
    _CACHE[key] = lut
    return lut


def distort_pixels(K: np.ndarray, dist: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Raw (distorted) pixel positions ``(n, 2)`` of undistorted pixel positions ``pts`` of the
    camera ``K``, ``dist`` (OpenCV's model, the inverse of :meth:`UndistortLUT.undistort_points`):
    ``x_n = K^-1 (u, v, 1)`` on the plane ``z = 1``, then ``cv2.projectPoints`` with the lens."""
    K = np.asarray(K, dtype=np.float64)
    dist = np.asarray(dist, dtype=np.float64).ravel()
    pts = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
    if pts.size == 0 or not np.any(dist):
        return pts.copy()
    xn = np.empty((pts.shape[0], 3))
    xn[:, 0] = (pts[:, 0] - K[0, 2] - K[0, 1] * (pts[:, 1] - K[1, 2]) / K[1, 1]) / K[0, 0]
    xn[:, 1] = (pts[:, 1] - K[1, 2]) / K[1, 1]
    xn[:, 2] = 1.0
    out, _ = cv2.projectPoints(xn, np.zeros(3), np.zeros(3), K, dist)
    return out.reshape(-1, 2)
