"""Errors of estimated symmetry lines and 3D references against ground truth (batched).

Conventions and definitions (used by ``cgavs evaluate``):

* Image lines ``(x - u0) cos(theta) + (y - v0) sin(theta) = r`` (ARCHITECTURE.md). A line
  has no direction, so ``(theta, r)`` and ``(theta + pi, -r)`` are the same line; every
  error below is invariant under that change (and under ``theta`` outside ``[0, pi)``).
* 2D angle error: ``arccos |n_est . n_true|`` with ``n = (cos theta, sin theta)``, degrees.
* 2D offset error: distance (px) from the midpoint ``m`` of the true projected axis segment
  to the estimated line, ``|n_est . (m - c0) - r_est|`` (``c0 = (u0, v0)``); when the truth
  has no segment, ``|s r_est - r_true|`` with ``s = sign(n_est . n_true)``.
* 3D axis angle error: ``arccos |d_est . d_true|`` (degrees; the axis has no sign).
* ``x_Mref`` distances (mm): to the true axis line ``|(x - p) x d_true|`` and to the true
  mass centre ``|x - c|``.
* Success (the symmetry-detection benchmarks' rule, e.g. the ICCV 2017 "Detecting Symmetry
  in the Wild" challenge: angle within 10 degrees and centre within 20 % of the true
  axis length): 2D -- angle error <= 10 deg and the offset (from the true segment midpoint,
  above) <= 0.2 x the true segment's length in pixels; 3D -- axis angle error <= 10 deg
  and the distance from the true axis midpoint (middle of ``axis_ends``) to the estimated
  3D line (through ``x_Mref`` along ``axis``) <= 0.2 x ``axis_length``.
"""

from __future__ import annotations

import numpy as np

SUCCESS_ANGLE_DEG = 10.0
SUCCESS_FRACTION = 0.2


def _unit2(theta: np.ndarray) -> np.ndarray:
    return np.stack([np.cos(theta), np.sin(theta)], axis=-1)


def line_angle_error_deg(theta_est: np.ndarray, theta_true: np.ndarray) -> np.ndarray:
    """Angle (deg) between two image lines given by their normal angles (sign-free)."""
    c = np.abs((_unit2(np.asarray(theta_est, float)) * _unit2(np.asarray(theta_true, float))).sum(-1))
    return np.degrees(np.arccos(np.clip(c, 0.0, 1.0)))


def line_offset_px(theta_est: np.ndarray, r_est: np.ndarray, theta_true: np.ndarray,
                   r_true: np.ndarray, midpoint: np.ndarray | None = None,
                   size: tuple[int, int] | None = None) -> np.ndarray:
    """Offset (px) of the estimated line from the truth (see the module docstring).

    ``midpoint (..., 2)`` in absolute pixels and ``size = (w, h)`` select the segment form.
    """
    n_e = _unit2(np.asarray(theta_est, float))
    r_e = np.asarray(r_est, float)
    if midpoint is not None and size is not None:
        c0 = np.array([(size[0] - 1) / 2.0, (size[1] - 1) / 2.0])
        return np.abs((n_e * (np.asarray(midpoint, float) - c0)).sum(-1) - r_e)
    s = np.sign((n_e * _unit2(np.asarray(theta_true, float))).sum(-1))
    s = np.where(s == 0, 1.0, s)
    return np.abs(s * r_e - np.asarray(r_true, float))


def axis_angle_error_deg(d_est: np.ndarray, d_true: np.ndarray) -> np.ndarray:
    """Angle (deg) between 3D axis directions (not necessarily unit; sign-free)."""
    a = np.asarray(d_est, float)
    b = np.asarray(d_true, float)
    c = np.abs((a * b).sum(-1)) / (np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1))
    return np.degrees(np.arccos(np.clip(c, 0.0, 1.0)))


def point_line_distance(x: np.ndarray, p: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Distance of points ``x`` from the lines through ``p`` along ``d`` (``|(x - p) x d| / |d|``)."""
    d = np.asarray(d, float)
    return np.linalg.norm(np.cross(np.asarray(x, float) - np.asarray(p, float), d), axis=-1) / \
        np.linalg.norm(d, axis=-1)


def percentile_summary(values: np.ndarray) -> dict:
    """``n``, ``median`` and ``p95`` (linear interpolation) of the finite values (None if none)."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"n": 0, "median": None, "p95": None}
    return {"n": int(v.size), "median": float(np.median(v)), "p95": float(np.percentile(v, 95))}
