# arm7: a 7-DOF anthropomorphic arm standing in for the paper's MEXONE arm.
#
# The paper (Section VI, Fig. 5) simulates a 7-DOF arm of the MEXONE humanoid but does NOT
# publish its kinematic parameters, so these numbers are CHOSEN, not measured:
# - structure: the classic spherical-shoulder / elbow / spherical-wrist (S-R-S) arm of the
#   human arm and of the KUKA LBR iiwa: shoulder yaw-pitch-roll (joints 1-3, axes through the
#   shoulder centre), elbow pitch (4), forearm roll (5), wrist pitch-roll (6-7);
# - human-like lengths: upper arm 0.30 m, forearm 0.30 m, hand (wrist centre to the
#   end-effector point) 0.08 m;
# - base frame at the shoulder centre, z up; at q = 0 the arm points straight up (+z) and the
#   end-effector line (the hand's axis) is +z. q = 0 is a singular (stretched) configuration,
#   as for the iiwa; it is only where the axes are written;
# - joint position limits of the iiwa (+-170, +-120, +-170, +-120, +-170, +-120, +-175 deg)
#   except the elbow, which bends +-150 deg like a human elbow; velocity limits of the
#   LBR iiwa 7 R800 (98, 98, 100, 130, 140, 180, 180 deg/s).
# Reachability of the paper's reference, eq. (43): x_ref = [-0.3 + 0.1 cos 2t, 0.15, 0.25],
# d_ref = [0, 1, 0]. The wrist centre x_ref - 0.08 d_ref stays 0.33 m to 0.48 m from the
# shoulder (elbow bent 75 to 114 deg; reach 0.60 m), and 0.39 m to 0.52 m (58 to 98 deg)
# for the opposite direction -y: the whole path is reachable either way, away from the
# stretched-arm singularity and from the limits; tests/test_robot_reach.py solves the
# inverse kinematics along the path with 0.3 rad of margin to every joint limit.
name: arm7
description: >-
  7-DOF anthropomorphic S-R-S arm standing in for the paper's MEXONE arm (parameters not
  published; lengths 0.30/0.30/0.08 m and iiwa-like limits chosen here).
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
    axis: {point: [0.0, 0.0, 0.30], direction: [0.0, 1.0, 0.0]}
    limits: {lower: -150, upper: 150, velocity: 130}
  - name: forearm_roll
    type: revolute
    axis: {point: [0.0, 0.0, 0.30], direction: [0.0, 0.0, 1.0]}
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
  point: [0.0, 0.0, 0.68]
  direction: [0.0, 0.0, 1.0]
  rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
