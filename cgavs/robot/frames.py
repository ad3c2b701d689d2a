"""Homogeneous-transform helpers used by the importers (4x4 matrices, base frame conventions).

Only the importers use 4x4 matrices: they walk a DH table or a URDF chain once, at q = 0,
and read off each joint's axis line (point = frame origin, direction = the frame's joint
axis), which is all the motor model needs (eq. 20).
"""

from __future__ import annotations

import numpy as np


def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1]])


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 1]])


def trans(x: float, y: float, z: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """URDF's fixed-axis roll-pitch-yaw: ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (3x3)."""
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def homogeneous(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def clean(x: np.ndarray, tol: float = 1e-15) -> np.ndarray:
    """Round values within ``tol`` of an integer to it (``cos(pi/2)`` -> 0): exact zeros let
    the generated kernels skip terms, and values read back from YAML compare exactly."""
    x = np.array(x, dtype=float)
    r = np.round(x)
    near = np.abs(x - r) < tol
    x[near] = r[near]
    return x + 0.0
