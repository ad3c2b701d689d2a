"""Image lines in ARCHITECTURE.md's convention, and their normalised-image-plane form.

An image line is ``(x - u0) cos(theta) + (y - v0) sin(theta) = r`` in (undistorted) pixels,
with ``(u0, v0) = ((w - 1)/2, (h - 1)/2)`` the image centre, ``theta`` in ``[0, pi)`` the
angle of the normal (``theta = 0``: a vertical line) and ``r`` signed.

Homogeneous form: ``l . (x, y, 1) = 0`` with ``l = (cos t, sin t, -(r + u0 cos t + v0 sin t))``.
A pixel is ``p = K n`` with ``n = (X/Z, Y/Z, 1)`` on the normalised image plane ``z = 1``,
so the same line there is ``n_l . n = 0`` with ``n_l = K^T l``; read in 3D, ``n_l`` is also
the normal of the interpretation plane through the camera centre and the line
(``n_l . X = 0``). Everything is batched over leading axes.
"""

from __future__ import annotations

import math

import numpy as np


def rowmat(v: np.ndarray, M: np.ndarray) -> np.ndarray:
    """``v @ M`` for row vectors ``v`` (..., 3) and a 3x3 ``M``, written out term by term.

    Unlike ``@`` (BLAS kernels chosen by the batch size), every row gets the same rounding
    whatever the batch, so a frame's numbers do not depend on the frames batched with it
    (``estimate`` triangulates per chunk, ``triangulate`` a whole file: same bytes).
    """
    v = np.asarray(v, dtype=float)
    M = np.asarray(M, dtype=float)
    return v[..., 0:1] * M[0] + v[..., 1:2] * M[1] + v[..., 2:3] * M[2]


def image_centre(image_size: tuple[int, int]) -> tuple[float, float]:
    """``(u0, v0) = ((w - 1)/2, (h - 1)/2)`` of an image of ``image_size = (w, h)``."""
    w, h = image_size
    return (w - 1) / 2.0, (h - 1) / 2.0


def fold_line(theta: np.ndarray | float, r: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    """Bring ``(theta, r)`` to ``theta`` in ``[0, pi)``: ``(theta + k pi, (-1)^k r)``.

    Arrays in, arrays out; two finite real scalars in, two Python floats out (the same
    operations on ``math`` floats: the symmetry search folds one candidate at a time).
    """
    if isinstance(theta, int | float) and isinstance(r, int | float) and math.isfinite(theta):
        k = math.floor(theta / math.pi)
        t = theta - k * math.pi
        if t >= math.pi:  # rounding can leave t == pi
            t -= math.pi
            k += 1
        return float(t), float(-r if k % 2 else r)
    theta = np.asarray(theta, dtype=float)
    r = np.asarray(r, dtype=float)
    k = np.floor(theta / np.pi)
    t = theta - k * np.pi
    # rounding can leave t == pi
    wrap = t >= np.pi
    t = np.where(wrap, t - np.pi, t)
    k = k + wrap
    sign = np.where(np.mod(k, 2.0) == 0, 1.0, -1.0)
    return t, sign * r


def pixel_line(theta: np.ndarray, r: np.ndarray, image_size: tuple[int, int]) -> np.ndarray:
    """Homogeneous pixel line ``l`` (..., 3), with ``(l0, l1)`` the unit normal."""
    u0, v0 = image_centre(image_size)
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([c, s, -(np.asarray(r, dtype=float) + u0 * c + v0 * s)], axis=-1)


def line_from_pixel(l: np.ndarray, image_size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """``(theta, r)`` of a homogeneous pixel line ``l`` (..., 3); NaN where ``(l0, l1) = 0``."""
    l = np.asarray(l, dtype=float)
    u0, v0 = image_centre(image_size)
    norm = np.hypot(l[..., 0], l[..., 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        c, s, d = l[..., 0] / norm, l[..., 1] / norm, l[..., 2] / norm
    theta = np.arctan2(s, c)
    r = -(d + u0 * c + v0 * s)
    return fold_line(theta, r)


def normalised_line(theta: np.ndarray, r: np.ndarray, K: np.ndarray,
                    image_size: tuple[int, int]) -> np.ndarray:
    """The line on the normalised image plane ``z = 1``: ``n_l = K^T l`` (..., 3), unit length.

    Also the unit normal of the plane through the camera centre and the line, oriented so
    that its pixel-line normal ``(cos theta, sin theta)`` is kept.
    """
    n = rowmat(pixel_line(theta, r, image_size), K)  # l^T K = (K^T l)^T
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def line_from_normalised(n: np.ndarray, K: np.ndarray,
                         image_size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """``(theta, r)`` of the image of the normalised-plane line ``n`` (..., 3): ``l = K^{-T} n``."""
    l = rowmat(n, np.linalg.inv(np.asarray(K, dtype=float)))  # row form of K^{-T} n
    return line_from_pixel(l, image_size)


def line_angle_offset(theta_a: np.ndarray, r_a: np.ndarray, theta_b: np.ndarray, r_b: np.ndarray,
                      px: np.ndarray, py: np.ndarray,
                      image_size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Angle (rad, in ``[0, pi/2]``) between lines a and b, and b's signed offset (px) from a.

    The offset is measured at the foot ``q`` of the point ``(px, py)`` on line a (e.g. the
    detected mass centre): the signed distance of ``q`` from line b along b's normal.
    """
    d = np.abs(np.mod(np.asarray(theta_a) - np.asarray(theta_b) + np.pi / 2, np.pi) - np.pi / 2)
    u0, v0 = image_centre(image_size)
    ca, sa = np.cos(theta_a), np.sin(theta_a)
    x, y = np.asarray(px, dtype=float) - u0, np.asarray(py, dtype=float) - v0
    dist_a = x * ca + y * sa - r_a
    qx, qy = x - dist_a * ca, y - dist_a * sa
    off = qx * np.cos(theta_b) + qy * np.sin(theta_b) - r_b
    return d, off


def line_segment_in_image(theta: np.ndarray, r: np.ndarray, image_size: tuple[int, int]) -> np.ndarray:
    """End points ``(x0, y0, x1, y1)`` (..., 4) of the line clipped to ``[0, w-1] x [0, h-1]``.

    NaN where the line misses the image. Absolute pixel coordinates.
    """
    w, h = image_size
    u0, v0 = image_centre(image_size)
    theta = np.asarray(theta, dtype=float)
    r = np.asarray(r, dtype=float)
    c, s = np.cos(theta), np.sin(theta)
    # point on the line nearest the centre, and its direction
    p = np.stack([u0 + r * c, v0 + r * s], axis=-1)
    d = np.stack([-s, c], axis=-1)
    lo = np.array([0.0, 0.0])
    hi = np.array([w - 1.0, h - 1.0])
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (lo - p) / d
        t2 = (hi - p) / d
    tmin = np.where(np.abs(d) < 1e-15, -np.inf, np.minimum(t1, t2))
    tmax = np.where(np.abs(d) < 1e-15, np.inf, np.maximum(t1, t2))
    inside = np.all((np.abs(d) >= 1e-15) | ((p >= lo) & (p <= hi)), axis=-1)
    a = np.max(tmin, axis=-1)
    b = np.min(tmax, axis=-1)
    ok = inside & (a <= b)
    a = np.where(ok, a, np.nan)
    b = np.where(ok, b, np.nan)
    pa = p + a[..., None] * d
    pb = p + b[..., None] * d
    return np.concatenate([pa, pb], axis=-1)
