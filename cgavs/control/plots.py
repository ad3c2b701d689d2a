"""Figures like the paper's Figs. 6-8, as matplotlib figures (Agg); the pipeline saves them.

The figures are :class:`matplotlib.figure.Figure` objects with their own
:class:`~matplotlib.backends.backend_agg.FigureCanvasAgg`: no pyplot, no global backend
switch, no figure registry to close (importing this module changes nothing process-wide).

* :func:`pose_figure` (Fig. 6): the six pose components ``p_x..d_z`` against the reference;
* :func:`joint_velocity_figure` (Fig. 7): the control ``u = qdot`` with the speed limits;
* :func:`joint_angle_figure` (Fig. 8): the joint angles with the position limits;
* :func:`error_figure`: position and direction errors on a log scale with the 1 mm / 1 deg
  tolerances.

Nothing is written here: :func:`figure_png` renders a figure to PNG bytes.
"""

from __future__ import annotations

import io
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from matplotlib.figure import Figure


def _subplots(nrows: int = 1, ncols: int = 1, **kw: object) -> tuple[Figure, Any]:
    """A new Agg-backed figure and its axes (``Figure.subplots`` arguments in ``kw``)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=kw.pop("figsize", None))
    FigureCanvasAgg(fig)
    return fig, fig.subplots(nrows, ncols, **kw)


def envelope(t: np.ndarray, y: np.ndarray, max_points: int = 1200
             ) -> tuple[np.ndarray, np.ndarray]:
    """Decimate ``y`` (N, k) for drawing: per bucket of samples its min and its max, so a
    chattering signal keeps its visual band (plain striding would alias it)."""
    n = t.size
    if n <= max_points:
        return t, y
    buckets = max_points // 2
    edges = np.linspace(0, n, buckets + 1).astype(int)
    lo = np.minimum.reduceat(y, edges[:-1], axis=0)
    hi = np.maximum.reduceat(y, edges[:-1], axis=0)
    tt = np.repeat(t[edges[:-1]], 2)
    yy = np.empty((2 * buckets, y.shape[1]))
    yy[0::2], yy[1::2] = lo, hi
    return tt, yy


_LABELS = ("$p_x$ (m)", "$p_y$ (m)", "$p_z$ (m)", "$d_x$", "$d_y$", "$d_z$")


def pose_figure(t: np.ndarray, x: np.ndarray, ref: np.ndarray, title: str = "") -> Figure:
    """Fig. 6: pose components (N, 6) against the tracked reference (N, 6)."""
    fig, axes = _subplots(2, 3, figsize=(11, 5.5), sharex=True)
    tr, rr = envelope(t, ref)
    tx, xx = envelope(t, x)
    for k, ax in enumerate(axes.flat):
        ax.plot(tr, rr[:, k], "--", color="0.4", lw=1.2, label="reference")
        ax.plot(tx, xx[:, k], color="C0", lw=1.0, label="end effector")
        ax.set_ylabel(_LABELS[k])
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("t (s)")
    axes[0, 0].legend(loc="best", fontsize=8)
    fig.suptitle(title or "End-effector pose and reference (cf. Fig. 6)")
    fig.tight_layout()
    return fig


def _joint_figure(t: np.ndarray, values: np.ndarray, limits_lo: np.ndarray,
                  limits_hi: np.ndarray, ylabel: str, title: str) -> Figure:
    fig, ax = _subplots(figsize=(9, 4.5))
    t, values = envelope(t, values)
    for j in range(values.shape[1]):
        line, = ax.plot(t, values[:, j], lw=1.0, label=f"joint {j + 1}")
        for lim in (limits_lo[j], limits_hi[j]):
            if np.isfinite(lim) and abs(lim) < 10 * (np.abs(values).max() + 1e-9):
                ax.axhline(lim, color=line.get_color(), lw=0.6, ls=":")
    ax.set_xlabel("t (s)")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8, ncol=2)
    ax.set_title(title)
    fig.tight_layout()
    return fig


def joint_velocity_figure(t: np.ndarray, u: np.ndarray, qd_max: np.ndarray, title: str = ""
                          ) -> Figure:
    """Fig. 7: joint velocities (N, n) with the speed limits dotted."""
    return _joint_figure(t, u, -qd_max, qd_max, "joint velocity u (rad/s)",
                         title or "Control: joint velocities (cf. Fig. 7)")


def joint_angle_figure(t: np.ndarray, q: np.ndarray, q_lower: np.ndarray, q_upper: np.ndarray,
                       title: str = "") -> Figure:
    """Fig. 8: joint angles (N, n) with the position limits dotted."""
    return _joint_figure(t, q, q_lower, q_upper, "joint angle q (rad)",
                         title or "Joint angles (cf. Fig. 8)")


def error_figure(t: np.ndarray, ep: np.ndarray, ed_deg: np.ndarray, title: str = ""
                 ) -> Figure:
    """Position error (m) and direction error (deg), log scale."""
    fig, (a1, a2) = _subplots(2, 1, figsize=(9, 5), sharex=True)
    t, e = envelope(t, np.column_stack([ep, ed_deg]))
    ep, ed_deg = e[:, 0], e[:, 1]
    a1.semilogy(t, np.maximum(ep, 1e-12), lw=1.0)
    a1.axhline(1e-3, color="0.4", ls="--", lw=0.8, label="1 mm")
    a1.set_ylabel("position error (m)")
    a1.legend(fontsize=8)
    a2.semilogy(t, np.maximum(ed_deg, 1e-12), lw=1.0, color="C1")
    a2.axhline(1.0, color="0.4", ls="--", lw=0.8, label="1 deg")
    a2.set_ylabel("direction error (deg)")
    a2.set_xlabel("t (s)")
    a2.legend(fontsize=8)
    for a in (a1, a2):
        a.grid(alpha=0.3, which="both")
    fig.suptitle(title or "Tracking errors")
    fig.tight_layout()
    return fig


def figure_png(fig: Figure) -> bytes:
    """Render ``fig`` to PNG bytes (deterministic: no date or software metadata)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, metadata={"Software": None})
    return buf.getvalue()
