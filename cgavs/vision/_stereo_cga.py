"""The CGA steps of :mod:`cgavs.vision.stereo` (eqs. 22-29), batched over frames.

Temporary Euclidean implementation (plane normals and cross products) until ``cgavs.cga``
lands; the public behaviour is the one documented in :mod:`cgavs.vision.stereo`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class MeetResult:
    """``L_Mref`` as its point nearest the left camera centre, unit direction, and plane angle (rad)."""

    point: np.ndarray
    direction: np.ndarray
    plane_angle: np.ndarray


def _unit(v: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / np.linalg.norm(v, axis=-1, keepdims=True)


def meet_interpretation_planes(nl: np.ndarray, nr: np.ndarray, R: np.ndarray, T: np.ndarray) -> MeetResult:
    """Meet of the planes ``n_l . X = 0`` (left frame) and ``n_r . X_r = 0`` (right frame)."""
    a = _unit(nl)
    m = nr @ R  # R^T n_r (rows)
    scale = np.linalg.norm(m, axis=-1)
    b = m / scale[:, None]
    db = -(nr @ T) / scale  # b . X = db
    u = np.cross(a, b)
    s = np.linalg.norm(u, axis=-1)
    c = np.sum(a * b, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        point = ((-db * c)[:, None] * a + db[:, None] * b) / (1 - c * c)[:, None]
    return MeetResult(point, _unit(u), np.arcsin(np.clip(s, 0.0, 1.0)))


def view_line_direction(mass: np.ndarray) -> np.ndarray:
    return _unit(mass)


def interpretation_normals(point: np.ndarray, direction: np.ndarray, R: np.ndarray,
                           T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    cr = -R.T @ T
    pl = np.cross(point, direction)
    pr = np.cross(point - cr, direction) @ R.T
    return pl, pr
