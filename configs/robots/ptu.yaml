# ptu: a 2-DOF pan-tilt unit carrying the stereo head; the end-effector line is the optical
# axis of the LEFT camera (the world frame of `cgavs estimate`).
#
# Chosen numbers (the paper's MEXONE head is not published either), modelled on a
# FLIR PTU-D46-class unit:
# - base frame: x forward, y left, z up (ROS REP 103); pan about +z through the origin;
#   tilt about +y through (0, 0, 0.08): a positive tilt turns the view DOWN;
# - stereo head: left camera optical centre 0.03 m ahead of and 0.04 m above the tilt axis,
#   0.06 m to the left (a 0.12 m baseline, the top of the synthetic rigs' range), looking
#   along +x at q = 0;
# - end-effector frame = the left camera's OpenCV frame (x right, y down, z forward), so the
#   4x4 transform of `cgavs kinematics` maps left-camera coordinates into the PTU base;
# - limits of the PTU-D46: pan +-159 deg, tilt 31 deg up (-) to 47 deg down (+),
#   300 deg/s on both axes.
name: ptu
description: >-
  2-DOF pan-tilt unit with a stereo head; end-effector line = left camera optical axis
  (PTU-D46-like limits, geometry chosen here).
units: {length: m, angle: deg}
joints:
  - name: pan
    type: revolute
    axis: {point: [0.0, 0.0, 0.0], direction: [0.0, 0.0, 1.0]}
    limits: {lower: -159, upper: 159, velocity: 300}
  - name: tilt
    type: revolute
    axis: {point: [0.0, 0.0, 0.08], direction: [0.0, 1.0, 0.0]}
    limits: {lower: -31, upper: 47, velocity: 300}
end_effector:
  point: [0.03, 0.06, 0.12]
  direction: [1.0, 0.0, 0.0]
  rotation: [[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]
