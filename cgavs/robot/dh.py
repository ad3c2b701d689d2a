"""Denavit-Hartenberg tables (standard and modified) converted to joint-axis models.

Standard DH (Denavit & Hartenberg; Spong): link i is
``A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)`` and joint i moves about (revolute) or along
(prismatic) the z axis of frame i-1, with ``theta_i = theta_i0 + q_i`` or ``d_i = d_i0 + q_i``.

Modified DH (Craig): ``A_i = Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_i) Tz(d_i)``; each row
of the table carries ``(a_{i-1}, alpha_{i-1}, d_i, theta_i)`` -- the form in which Franka
publishes the Panda -- and joint i moves about the z axis of frame i.

Either way, the model's joint line ``L_j`` at q = 0 is the z axis of the frame the joint
moves about, evaluated with every ``q`` = 0 (table offsets kept), which reproduces the DH
chain's forward kinematics exactly (product of exponentials about the q = 0 axes). The end
effector is the frame ``base @ A_1 ... A_n @ tool``: its origin is ``x_p``, its z axis the
line ``L_p``, its rotation ``R_0``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cgavs.robot.frames import clean, rot_x, rot_z, trans
from cgavs.robot.model import Joint, RobotModel

CONVENTIONS = ("standard", "modified")


@dataclass(frozen=True)
class DHRow:
    """One DH row (lengths in m, angles in rad); ``theta``/``d`` are offsets at q = 0."""

    a: float
    d: float
    alpha: float
    theta: float = 0.0
    type: str = "revolute"
    name: str = ""
    lower: float = -np.inf
    upper: float = np.inf
    velocity: float = np.inf


def dh_link(row: DHRow, convention: str, q: float = 0.0) -> np.ndarray:
    """The 4x4 link transform of ``row`` at joint value ``q``."""
    theta = row.theta + (q if row.type == "revolute" else 0.0)
    d = row.d + (q if row.type == "prismatic" else 0.0)
    if convention == "standard":
        return rot_z(theta) @ trans(0, 0, d) @ trans(row.a, 0, 0) @ rot_x(row.alpha)
    if convention == "modified":
        return rot_x(row.alpha) @ trans(row.a, 0, 0) @ rot_z(theta) @ trans(0, 0, d)
    raise ValueError(f"DH convention must be one of {CONVENTIONS}, got {convention!r}")


def dh_forward(rows: Sequence[DHRow], convention: str, q: Sequence[float],
               base: np.ndarray | None = None, tool: np.ndarray | None = None) -> np.ndarray:
    """Plain 4x4 chain ``base A_1(q_1) ... A_n(q_n) tool`` (one configuration)."""
    T = np.eye(4) if base is None else np.array(base, dtype=float)
    for row, qi in zip(rows, q, strict=True):
        T = T @ dh_link(row, convention, qi)
    return T if tool is None else T @ tool


def model_from_dh(name: str, rows: Sequence[DHRow], convention: str,
                  base: np.ndarray | None = None, tool: np.ndarray | None = None,
                  description: str = "", source: str = "") -> RobotModel:
    """Joint-axis model of a DH chain (see the module docstring for the frames)."""
    if convention not in CONVENTIONS:
        raise ValueError(f"DH convention must be one of {CONVENTIONS}, got {convention!r}")
    T = np.eye(4) if base is None else np.array(base, dtype=float)
    joints = []
    for i, row in enumerate(rows):
        if convention == "standard":
            axis_frame = T  # joint i moves about z_{i-1}
        else:
            axis_frame = T @ rot_x(row.alpha) @ trans(row.a, 0, 0)
        joints.append(Joint(
            name=row.name or f"joint{i + 1}", type=row.type,
            point=clean(axis_frame[:3, 3]), direction=clean(axis_frame[:3, 2]),
            lower=row.lower, upper=row.upper, velocity=row.velocity))
        T = T @ dh_link(row, convention, 0.0)
    if tool is not None:
        T = T @ tool
    return RobotModel(name=name, joints=tuple(joints), ee_point=clean(T[:3, 3]),
                      ee_direction=clean(T[:3, 2]), ee_rotation=clean(T[:3, :3]),
                      description=description, source=source)
