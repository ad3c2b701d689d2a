"""Serial-chain robot models and their kinematics in CGA motors (paper Section III).

Public API (see docs/robot.md)::

    from cgavs.io.robot_model import load_model     # the file readers live in cgavs.io
    from cgavs.robot import forward, pose_jacobian
    model = load_model("configs/robots/panda.yaml")     # YAML axes, DH YAML or URDF
    pose = forward(model, q)          # Pose(p (...,3), d (...,3), T (...,4,4))
    pj = pose_jacobian(model, q)      # PoseJacobian(p, d, J (...,6,n), T)
"""

from cgavs.robot.dh import DHRow, dh_forward, model_from_dh
from cgavs.robot.ik import IKResult, solve_pose
from cgavs.robot.kinematics import (
    JointLines,
    Pose,
    PoseJacobian,
    forward,
    joint_lines,
    pose_jacobian,
)
from cgavs.robot.model import Joint, RobotModel
from cgavs.robot.urdf import model_from_urdf_string

__all__ = [
    "DHRow", "IKResult", "Joint", "JointLines", "Pose", "PoseJacobian", "RobotModel", "dh_forward",
    "forward", "joint_lines", "model_from_dh",
    "model_from_urdf_string", "pose_jacobian",
    "solve_pose",
]
