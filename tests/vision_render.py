"""Synthetic images with a known symmetry line, for the vision tests and bench/symmetry.py.

An object with a mirror-symmetric outline (a bottle, an ellipse, or a kite polygon) is drawn
with its axis through the absolute pixel ``c`` along the direction ``t = (-sin theta, cos theta)``,
so (ARCHITECTURE.md) its symmetry line is ``(x - u0) cos theta + (y - v0) sin theta = r`` with
``r = (c - (u0, v0)) . (cos theta, sin theta)``: the truth in closed form. Rendering is 4x
supersampled polygon filling (exact area anti-aliasing up to the 1/4 px grid), on clutter of
other colours. With ``camera=(K, dist)`` the outline is pushed through OpenCV's forward
distortion model (``cv2.projectPoints``), so the ideal-image truth stays the same line.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

SS = 4


def profile(kind: str, n: int = 400, size: float = 1.0) -> np.ndarray:
    """Closed outline ``(m, 2)`` in object coordinates ``(u, s)``: ``u`` across the axis, ``s``
    along it, symmetric under ``u -> -u``; scale ``size`` (about the half length in pixels/100)."""
    if kind in ("ellipse", "egg"):  # the egg has one mirror axis, the ellipse two
        t = np.linspace(0, 2 * np.pi, 2 * n, endpoint=False)
        bulge = 1 + 0.25 * np.cos(t) if kind == "egg" else 1.0
        pts = np.stack([60 * np.sin(t) * bulge, 100 * np.cos(t)], 1)
    elif kind == "bottle":
        s = np.linspace(-110, 110, n)
        neck = 0.5 * (1 + np.tanh((s - 35) / 12))
        half = 45 * (1 - neck) + 14 * neck
        half = half * np.clip((s + 110) / 4, 0.3, 1)
        right = np.stack([half, s], 1)
        left = right[::-1] * np.array([-1, 1])
        pts = np.concatenate([right, left])
    elif kind == "kite":
        pts = np.array([[0, -120], [55, -30], [35, 90], [0, 110], [-35, 90], [-55, -30]], float)
        pts = np.concatenate([np.linspace(pts[i], pts[(i + 1) % 6], n // 6, endpoint=False)
                              for i in range(6)])
    else:
        raise ValueError(kind)
    return pts * size


def line_of(c: tuple[float, float], theta: float, w: int, h: int) -> tuple[float, float]:
    """Truth ``(theta, r)`` folded into [0, pi) for an axis through ``c`` with normal angle ``theta``."""
    u0, v0 = (w - 1) / 2, (h - 1) / 2
    r = (c[0] - u0) * math.cos(theta) + (c[1] - v0) * math.sin(theta)
    k = math.floor(theta / math.pi)
    theta -= k * math.pi
    return theta, (-r if k % 2 else r)


def outline_pixels(kind: str, c: tuple[float, float], theta: float, size: float = 1.0) -> np.ndarray:
    """The outline in absolute (ideal) pixel coordinates."""
    pts = profile(kind, size=size)
    n = np.array([math.cos(theta), math.sin(theta)])
    t = np.array([-math.sin(theta), math.cos(theta)])
    return c + pts[:, :1] * n + pts[:, 1:] * t


def distort(pix: np.ndarray, K: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """Ideal pixels -> raw pixels by OpenCV's forward model."""
    xy = np.linalg.solve(K, np.vstack([pix.T, np.ones(len(pix))]))
    obj = np.vstack([xy[:2], np.ones(len(pix))]).T.reshape(-1, 1, 3)
    out, _ = cv2.projectPoints(obj, np.zeros(3), np.zeros(3), K, dist)
    return out.reshape(-1, 2)


def render(kind: str = "bottle", c: tuple[float, float] = (330.0, 250.0), theta: float = 0.3,
           size: float = 1.0, w: int = 640, h: int = 480, color=(30, 30, 220), seed: int = 0,
           clutter: int = 12, camera: tuple[np.ndarray, np.ndarray] | None = None,
           outline: np.ndarray | list[np.ndarray] | None = None) -> np.ndarray:
    """BGR image of the object (filled with ``color``) over random clutter; ``outline`` (one or
    a list of ideal-pixel outlines) replaces the ``kind, c, theta, size`` object."""
    rng = np.random.default_rng(seed)
    img = np.full((h * SS, w * SS, 3), 90, np.uint8)
    palette = [(200, 60, 40), (60, 180, 60), (160, 160, 160), (40, 200, 200), (220, 220, 220)]
    for _ in range(clutter):
        x0, y0 = rng.integers(0, w * SS, 2)
        dx, dy = rng.integers(40, 120 * SS, 2)
        cv2.rectangle(img, (int(x0), int(y0)), (int(x0 + dx), int(y0 + dy)),
                      palette[int(rng.integers(len(palette)))], -1)
    outlines = outline if outline is not None else outline_pixels(kind, c, theta, size)
    polys = []
    for pix in (outlines if isinstance(outlines, list) else [outlines]):
        if camera is not None:
            pix = distort(pix, *camera)
        polys.append(np.round(((pix + 0.5) * SS - 0.5) * 16).astype(np.int32))
    cv2.fillPoly(img, polys, color, lineType=cv2.LINE_8, shift=4)
    small = cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)
    noise = rng.normal(0, 3, small.shape)
    return np.clip(small + noise, 0, 255).astype(np.uint8)
