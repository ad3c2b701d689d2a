"""Lens distortion for the per-image vision: look-up tables of undistorted pixel positions.

Everything that :func:`cgavs.vision.features.analyse_image` returns is in *undistorted* pixel
coordinates: the ideal pinhole image with the same ``K``. We do not resample the image; we
segment and detect edges on the raw image, then move the (integer) edge pixels and the mask
pixels to their undistorted positions

    u(p) = cv2.undistortPoints(p, K, dist, P=K)

read from a table per camera and image size (``undistortPoints`` over the pixel centres, built
in bands of rows as they are first read, cached). ``jac`` holds ``|det du/dp|`` (central
differences of the table), the area scale used for the mass centre. A camera with all-zero
``dist`` gets the identity and no tables at all.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

_CACHE: dict[tuple, UndistortLUT] = {}
_CACHE_MAX = 8
#: rows per band of a table built on first use (:meth:`UndistortLUT.rows`)
_BAND = 16
_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-10)


@dataclass(frozen=True)
class UndistortLUT:
    """Undistorted position ``(ux, uy)`` of every raw pixel centre and the area scale ``jac``
    (``float32`` images of the raw image's shape); ``identity`` when the lens has no distortion
    (then the tables are empty).

    The tables are built in bands of :data:`_BAND` rows when first read (:meth:`rows`): a run
    pays only for the rows its objects cover (one ``cv2.undistortPoints`` over all 640x480 pixel
    centres costs ~90 CPU ms per camera, paid by every ``cgavs estimate`` run before). The
    values are those of one call over the whole image, bit for bit: ``undistortPoints`` treats
    every point on its own, and a band is built with one row of margin on each side, so that
    ``np.gradient``'s central differences (one-sided at the image's first and last rows) are the
    same numbers (tests/test_vision_lens.py)."""

    K: np.ndarray
    dist: np.ndarray
    shape: tuple[int, int]
    identity: bool
    _ux: np.ndarray = field(repr=False)
    _uy: np.ndarray = field(repr=False)
    _jac: np.ndarray = field(repr=False)
    _ready: np.ndarray = field(repr=False)  # per band: built

    def rows(self, y0: int, y1: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The full ``(h, w)`` tables ``(ux, uy, jac)`` with rows ``y0 .. y1 - 1`` (clipped to
        the image) built; read only those rows (the others may not be built yet)."""
        if not self.identity:
            b0, b1 = max(int(y0), 0) // _BAND, -(-min(int(y1), self.shape[0]) // _BAND)
            if b1 > b0 and not self._ready[b0:b1].all():
                self._build(b0, b1)
        return self._ux, self._uy, self._jac

    def _build(self, b0: int, b1: int) -> None:
        """Build the missing bands among ``b0 .. b1 - 1``, each run of adjacent ones in one call."""
        missing = np.flatnonzero(~self._ready[b0:b1]) + b0
        cuts = np.flatnonzero(np.diff(missing) > 1) + 1
        for run in np.split(missing, cuts):
            self._fill(int(run[0]) * _BAND, min((int(run[-1]) + 1) * _BAND, self.shape[0]))
            self._ready[run] = True

    def _fill(self, r0: int, r1: int) -> None:
        """Rows ``r0 .. r1 - 1``: ``u(p) = undistortPoints(p, K, dist, P=K)`` at the pixel
        centres of rows ``a = max(r0 - 1, 0) .. b - 1 = min(r1, h - 1)``, then ``jac = |det du/dp|``
        by central differences there (``np.gradient``), kept for rows ``r0 .. r1 - 1``."""
        h, w = self.shape
        a, b = max(r0 - 1, 0), min(r1 + 1, h)
        xs, ys = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(a, b, dtype=np.float64))
        pts = np.stack([xs.ravel(), ys.ravel()], axis=1).reshape(-1, 1, 2)
        und = cv2.undistortPoints(pts, self.K, self.dist, P=self.K, criteria=_CRITERIA)
        ux = und[:, 0, 0].reshape(b - a, w)
        uy = und[:, 0, 1].reshape(b - a, w)
        dxx, dxy = np.gradient(ux, axis=1), np.gradient(ux, axis=0)
        dyx, dyy = np.gradient(uy, axis=1), np.gradient(uy, axis=0)
        jac = np.abs(dxx * dyy - dxy * dyx)
        keep = slice(r0 - a, r1 - a)
        self._ux[r0:r1] = ux[keep]
        self._uy[r0:r1] = uy[keep]
        self._jac[r0:r1] = jac[keep]

    @property
    def ux(self) -> np.ndarray:
        """The whole table of undistorted ``x`` (built in full on this access)."""
        return self.rows(0, self.shape[0])[0]

    @property
    def uy(self) -> np.ndarray:
        """The whole table of undistorted ``y`` (built in full on this access)."""
        return self.rows(0, self.shape[0])[1]

    @property
    def jac(self) -> np.ndarray:
        """The whole area-scale table (built in full on this access)."""
        return self.rows(0, self.shape[0])[2]

    def undistort_points(self, pts: np.ndarray) -> np.ndarray:
        """Undistort arbitrary (sub-pixel) raw positions ``(n, 2)`` -> ``(n, 2)`` float64."""
        pts = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
        if self.identity or pts.size == 0:
            return pts.copy()
        out = cv2.undistortPoints(pts.reshape(-1, 1, 2), self.K, self.dist, P=self.K, criteria=_CRITERIA)
        return out.reshape(-1, 2)

    def lookup(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Undistorted positions of integer raw pixels ``(x, y)`` (float32 arrays)."""
        if self.identity:
            return x.astype(np.float32), y.astype(np.float32)
        if np.size(y) == 0:
            return self._ux[y, x], self._uy[y, x]
        lo = int(np.min(y))
        # a negative index reads from the end, as numpy does: then every row is built
        ux, uy, _ = self.rows(0 if lo < 0 else lo, self.shape[0] if lo < 0 else int(np.max(y)) + 1)
        return ux[y, x], uy[y, x]


def get_lut(K: np.ndarray, dist: np.ndarray, shape: tuple[int, int]) -> UndistortLUT:
    """The (cached) table for a camera and a raw image shape ``(h, w)`` (built on first use, in
    bands: :class:`UndistortLUT`)."""
    K = np.asarray(K, dtype=np.float64)
    dist = np.asarray(dist, dtype=np.float64).ravel()
    h, w = int(shape[0]), int(shape[1])
    key = (K.tobytes(), dist.tobytes(), h, w)
    lut = _CACHE.get(key)
    if lut is not None:
        return lut
    if not np.any(dist):
        empty = np.empty((0, 0), np.float32)
        lut = UndistortLUT(K, dist, (h, w), True, empty, empty, empty, np.ones(0, bool))
    else:
        lut = UndistortLUT(K, dist, (h, w), False, np.empty((h, w), np.float32), np.empty((h, w), np.float32),
                           np.empty((h, w), np.float32), np.zeros(-(-h // _BAND), bool))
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
