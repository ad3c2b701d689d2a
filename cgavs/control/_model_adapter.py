"""Read the arrays :class:`cgavs.control.chain.Chain` needs from a ``cgavs.robot`` model."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from cgavs.robot.model import RobotModel


def chain_arrays(model: RobotModel) -> dict:
    """Keyword arguments of :meth:`Chain.create` from a :class:`cgavs.robot.RobotModel`."""
    joints = model.joints
    return dict(
        revolute=np.array([j.type == "revolute" for j in joints]),
        points=np.array([j.point for j in joints], dtype=float),
        axes=np.array([j.direction for j in joints], dtype=float),
        ee_point=np.asarray(model.ee_point, dtype=float),
        ee_direction=np.asarray(model.ee_direction, dtype=float),
        q_lower=np.asarray(model.q_lower, dtype=float),
        q_upper=np.asarray(model.q_upper, dtype=float),
        qd_max=np.asarray(model.qd_max, dtype=float),
        name=str(model.name),
    )
