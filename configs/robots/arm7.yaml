# arm7: a 7-DOF anthropomorphic arm standing in for the paper's MEXONE arm.
#
# The paper (Section VI, Fig. 5) simulates a 7-DOF arm of the MEXONE humanoid but does NOT
# publish its kinematic parameters, so these numbers are CHOSEN, not measured:
# - structure: the classic spherical-shoulder / elbow / spherical-wrist (S-R-S) arm of the
#   human arm and of the KUKA LBR iiwa: shoulder yaw-pitch-roll (joints 1-3, axes through the
#   shoulder centre), elbow pitch (4), forearm roll (5), wrist pitch-roll (6-7);
# - human-like lengths: upper arm 0.32 m, forearm 0.28 m, hand (wrist centre to the
#   end-effector point) 0.10 m;
# - base frame at the shoulder centre, z up; at q = 0 the arm points straight up (+z) and the
#   end-effector line (the hand's axis) is +z. q = 0 is a singular (stretched) configuration,
#   as for the iiwa; it is only where the axes are written;
# - joint position limits of the iiwa (+-170, +-120, +-170, +-120, +-170, +-120, +-175 deg)
#   and velocity limits of the LBR iiwa 7 R800 (98, 98, 100, 130, 140, 180, 180 deg/s).
# Reachability of the paper's reference, eq. (43): x_ref = [-0.3 + 0.1 cos 2t, 0.15, 0.25],
# d_ref = [0, 1, 0]. The wrist centre x_ref - 0.10 d_ref stays 0.32 m to 0.47 m from the
# shoulder (reach 0.04 m to 0.60 m), so the whole path is reachable, with +y or -y approach
# direction (-y: wrist at 0.39 m to 0.53 m), away from the stretched-arm singularity; a test
# solves the inverse kinematics along the path within the joint limits.
name: arm7
description: >-
  7-DOF anthropomorphic S-R-S arm standing in for the paper's MEXONE arm (parameters not
  published; lengths 0.32/0.28/0.10 m and iiwa-like limits chosen here).
units: {length: m, angle: deg}
joints:
  - name: shoulder_yaw
    type: revolute
    axis: {point: [0.0, 0.0, 0.0], direction: [0.0, 0.0, 1.0]}
    limits: {lower: -170, upper: 170, velocity: 98}
  - name: shoulder_pitch
    type: revolute
    axis: {point: [0.0, 0.0, 0.0], direction: [0.0, 1.0, 0.0]}
    limits: {lower: -120, upper: 120, velocity: 98}
  - name: upper_arm_roll
    type: revolute
    axis: {point: [0.0, 0.0, 0.0], direction: [0.0, 0.0, 1.0]}
    limits: {lower: -170, upper: 170, velocity: 100}
  - name: elbow
    type: revolute
    axis: {point: [0.0, 0.0, 0.32], direction: [0.0, 1.0, 0.0]}
    limits: {lower: -120, upper: 120, velocity: 130}
  - name: forearm_roll
    type: revolute
    axis: {point: [0.0, 0.0, 0.32], direction: [0.0, 0.0, 1.0]}
    limits: {lower: -170, upper: 170, velocity: 140}
  - name: wrist_pitch
    type: revolute
    axis: {point: [0.0, 0.0, 0.60], direction: [0.0, 1.0, 0.0]}
    limits: {lower: -120, upper: 120, velocity: 180}
  - name: wrist_roll
    type: revolute
    axis: {point: [0.0, 0.0, 0.60], direction: [0.0, 0.0, 1.0]}
    limits: {lower: -175, upper: 175, velocity: 180}
end_effector:
  point: [0.0, 0.0, 0.70]
  direction: [0.0, 0.0, 1.0]
  rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
