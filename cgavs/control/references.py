"""Pose references ``x_ref(t) = [p_ref, d_ref]`` and their rates, sampled on a time grid.

A :class:`Reference` holds ``x_ref`` and ``xdot_ref`` at the times the integrator needs
(for RK4 every half step), computed for all times at once before the run, so the time
loop only indexes arrays. Three sources:

* :func:`paper_reference`, the paper's eq. (43):
  ``x_ref = [-0.3 + 0.1 cos 2t, 0.15, 0.25, 0, 1, 0]``, ``xdot_ref = [-0.2 sin 2t, 0, ...]``;
* :func:`expression_reference`, six expressions of ``t`` (see :mod:`.expressions`); the
  direction is normalised, the rates are central differences of the (normalised)
  expressions unless velocity expressions are given;
* :func:`sampled_reference`, samples ``(stamp, point, direction)`` such as the rows of a
  ``cgavs estimate`` references file, linearly interpolated in time (the direction is
  made sign-continuous first, since a symmetry axis has no sign, then renormalised), held
  constant before the first and after the last sample; the rate is the slope of the
  interpolant (zero outside the samples).

Frames: all in the robot's base frame; :func:`transform_samples` maps samples given in
another frame (for example the left camera's) with ``x_base = R x + t``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cgavs.control.expressions import compile_expression


@dataclass(frozen=True)
class Reference:
    """``x`` (T, 6) and ``xdot`` (T, 6) at times ``t`` (T,); directions are unit vectors."""

    t: np.ndarray
    x: np.ndarray
    xdot: np.ndarray
    source: str = "reference"

    @property
    def speed_max(self) -> float:
        """``max_t ||xdot_ref(t)||`` (2-norm of the 6-vector), for eq. (38)."""
        return float(np.max(np.linalg.norm(self.xdot, axis=1))) if len(self.t) else 0.0


def time_grid(duration: float, dt: float, half_steps: bool = True) -> np.ndarray:
    """Sample times ``0, dt/2, dt, ...`` (or ``0, dt, ...``) up to ``duration`` included.

    The number of steps is ``round(duration / dt)``; the last time is ``steps * dt``.
    """
    steps = int(round(duration / dt))
    if half_steps:
        return np.arange(2 * steps + 1) * (dt / 2)
    return np.arange(steps + 1) * dt


def paper_reference(t: np.ndarray) -> Reference:
    """Eq. (43) of the paper, sampled at ``t``."""
    t = np.asarray(t, dtype=float)
    x = np.zeros((t.size, 6))
    x[:, 0] = -0.3 + 0.1 * np.cos(2 * t)
    x[:, 1], x[:, 2], x[:, 4] = 0.15, 0.25, 1.0
    xdot = np.zeros((t.size, 6))
    xdot[:, 0] = -0.2 * np.sin(2 * t)
    return Reference(t, x, xdot, "paper eq. (43)")


#: Largest reference position (m from the robot base) and given velocity (m/s, 1/s): far
#: beyond any workspace, and small enough that the norms of errors and rates stay finite (a
#: position of 1e300 m printed numpy overflow warnings).
MAX_MAGNITUDE = 1e6


def _unit(v: np.ndarray) -> np.ndarray:
    """Rows of ``v`` divided by their length; components near the float limit (1e300) are
    scaled by the row's largest first, so the squares do not overflow."""
    with np.errstate(over="ignore", under="ignore"):
        n = np.linalg.norm(v, axis=-1, keepdims=True)
    if np.isinf(n).any() and np.isfinite(v).all():
        v = v / np.max(np.abs(v), axis=-1, keepdims=True)
        n = np.linalg.norm(v, axis=-1, keepdims=True)
    if np.any(n < 1e-12):
        raise ValueError("reference direction has zero length")
    return v / n


def _check_magnitude(values: np.ndarray, t: np.ndarray, what: str, unit: str) -> None:
    """``ValueError`` when a row of ``values`` (T, k) is larger than :data:`MAX_MAGNITUDE`."""
    big = np.abs(values).max(axis=-1) > MAX_MAGNITUDE
    if np.any(big):
        k = int(np.argmax(big))
        raise ValueError(f"{what} {np.abs(values[k]).max():.3g} {unit} at t = {float(t[k]):g} "
                         f"is larger than {MAX_MAGNITUDE:g} {unit}")


def expression_reference(t: np.ndarray, position: Sequence[str | float],
                         direction: Sequence[str | float],
                         velocity: Sequence[str | float] | None = None) -> Reference:
    """A reference from 3 + 3 expressions of ``t`` (velocity: 6 optional expressions).

    Raises :class:`cgavs.control.expressions.ExpressionError` for a bad expression and
    ``ValueError`` when a value is not finite, a position or given velocity is larger than
    :data:`MAX_MAGNITUDE` or a direction has zero length.
    """
    t = np.asarray(t, dtype=float)
    fp = [compile_expression(e) for e in position]
    fd = [compile_expression(e) for e in direction]
    if len(fp) != 3 or len(fd) != 3:
        raise ValueError("position and direction need 3 expressions each")

    def pose(tt: np.ndarray) -> np.ndarray:
        p = np.stack([f(tt) for f in fp], -1)
        d = np.stack([f(tt) for f in fd], -1)
        bad = ~np.isfinite(np.concatenate([p, d], -1)).all(-1)
        if np.any(bad):
            raise ValueError(f"not finite at t = {float(tt[np.argmax(bad)]):g}")
        _check_magnitude(p, tt, "position", "m")
        return np.concatenate([p, _unit(d)], -1)

    x = pose(t)
    if velocity is not None:
        fv = [compile_expression(e) for e in velocity]
        if len(fv) != 6:
            raise ValueError("velocity needs 6 expressions")
        xdot = np.stack([f(t) for f in fv], -1)
        if not np.isfinite(xdot).all():
            raise ValueError("velocity is not finite")
        _check_magnitude(xdot, t, "velocity", "m/s or 1/s")
    else:
        h = 1e-6 * np.maximum(1.0, np.abs(t))[:, None]
        xdot = (pose(t + h[:, 0]) - pose(t - h[:, 0])) / (2 * h)
    return Reference(t, x, xdot, "expressions")


def align_signs(directions: np.ndarray) -> np.ndarray:
    """Flip samples so consecutive unit directions have non-negative dot products.

    ``sign_k = prod_{i<=k} sign(d_i . d_{i-1})`` (a cumulative product, no Python loop).
    """
    d = np.asarray(directions, dtype=float)
    if len(d) < 2:
        return d.copy()
    dots = np.einsum("ij,ij->i", d[1:], d[:-1])
    signs = np.concatenate([[1.0], np.cumprod(np.where(dots < 0, -1.0, 1.0))])
    return d * signs[:, None]


def transform_samples(points: np.ndarray, directions: np.ndarray, R: np.ndarray | None = None,
                      t: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Map samples into the base frame: ``p' = R p + t``, ``d' = R d``."""
    R = np.eye(3) if R is None else np.asarray(R, dtype=float)
    t = np.zeros(3) if t is None else np.asarray(t, dtype=float)
    return points @ R.T + t, directions @ R.T


def sampled_reference(t: np.ndarray, stamps: np.ndarray, points: np.ndarray,
                      directions: np.ndarray, source: str = "samples") -> Reference:
    """Interpolate samples ``(stamps (N,), points (N, 3), directions (N, 3))`` at ``t``.

    ``stamps`` must be increasing (duplicates keep the first sample); ``t`` is on the
    same clock. ``ValueError`` for no samples or zero-length directions.
    """
    stamps = np.asarray(stamps, dtype=float)
    if stamps.size == 0:
        raise ValueError("no samples")
    order = np.argsort(stamps, kind="stable")
    stamps, points, directions = stamps[order], points[order], directions[order]
    keep = np.concatenate([[True], np.diff(stamps) > 0])
    stamps, points = stamps[keep], np.asarray(points, float)[keep]
    d = align_signs(_unit(np.asarray(directions, float)[keep]))
    t = np.asarray(t, dtype=float)
    x = np.empty((t.size, 6))
    xdot = np.zeros((t.size, 6))
    raw = np.empty((t.size, 3))
    for k in range(3):
        x[:, k] = np.interp(t, stamps, points[:, k])
        raw[:, k] = np.interp(t, stamps, d[:, k])
    x[:, 3:] = _unit(raw)
    if stamps.size > 1:
        seg = np.clip(np.searchsorted(stamps, t, side="right") - 1, 0, stamps.size - 2)
        inside = (t >= stamps[0]) & (t < stamps[-1])
        dts = np.diff(stamps)[seg][:, None]
        dp = (points[seg + 1] - points[seg]) / dts
        draw = (d[seg + 1] - d[seg]) / dts
        # d/dt (v/|v|) = (I - u u^T) v' / |v| for the interpolated v.
        nv = np.linalg.norm(raw, axis=1, keepdims=True)
        u = x[:, 3:]
        dd = (draw - u * np.einsum("ij,ij->i", u, draw)[:, None]) / nv
        xdot[:, :3] = np.where(inside[:, None], dp, 0.0)
        xdot[:, 3:] = np.where(inside[:, None], dd, 0.0)
    return Reference(t, x, xdot, source)
