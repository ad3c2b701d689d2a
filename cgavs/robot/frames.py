"""Homogeneous-transform helpers used by the importers (4x4 matrices, base frame conventions).

Only the importers use 4x4 matrices: they walk a DH table or a URDF chain once, at q = 0,
and read off each joint's axis line (point = frame origin, direction = the frame's joint
axis), which is all the motor model needs (eq. 20).

Conventions (all four builders): right-handed frames, angles in radians, 4x4 homogeneous
matrices acting on column vectors, ``x' = T x`` with ``x = [x, y, z, 1]``. A matrix is
*active*: it moves points within one frame; read as a frame transform, ``T`` maps coordinates
in the moved (child) frame to the parent frame, so a chain composes left to right from the
base, ``T_base_tip = T_1 T_2 ... T_k`` (as in :mod:`cgavs.robot.dh`).
"""

from __future__ import annotations

import numpy as np


def rot_x(a: float) -> np.ndarray:
    """Rotation by ``a`` rad about ``+x``, right-handed: a positive ``a`` turns ``+y``
    towards ``+z`` (counter-clockwise seen from ``+x`` looking at the origin);
    ``rot_x(pi/2) @ [0, 1, 0, 1] = [0, 0, 1, 1]``. 4x4 homogeneous, no translation."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1]])


def rot_z(a: float) -> np.ndarray:
    """Rotation by ``a`` rad about ``+z``, right-handed: a positive ``a`` turns ``+x``
    towards ``+y`` (counter-clockwise seen from ``+z``);
    ``rot_z(pi/2) @ [1, 0, 0, 1] = [0, 1, 0, 1]``. 4x4 homogeneous, no translation."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 1]])


def trans(x: float, y: float, z: float) -> np.ndarray:
    """Translation by ``+(x, y, z)`` (m): ``trans(x, y, z) @ [p, 1] = [p + (x, y, z), 1]``;
    as a frame transform, the child frame's origin sits at ``(x, y, z)`` in the parent."""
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
    """``[[R, t], [0, 1]]``: first rotate by ``R`` (3x3, proper), then translate by ``t``:
    ``x' = R x + t``. As a frame transform: the child frame's axes are the columns of ``R``
    and its origin is ``t``, both in parent coordinates (URDF's ``<origin>``)."""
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
