# Franka Emika Panda (7-DOF), joint-axis form of the paper (eq. 20): each joint's axis line
# L_j at q = 0, in the base frame (panda_link0), metres and radians.
#
# Derived from the modified (Craig) Denavit-Hartenberg parameters that Franka Emika publishes
# ("Robot and interface specifications"):
#   joint  a [m]     d [m]   alpha [rad]
#   1      0         0.333   0
#   2      0         0       -pi/2
#   3      0         0.316   pi/2
#   4      0.0825    0       pi/2
#   5      -0.0825   0.384   -pi/2
#   6      0         0       pi/2
#   7      0.088     0       pi/2
#   flange 0         0.107   0
# (the same table as tests/data/robots/panda_mdh.yaml; a test checks that both, and a URDF of
# the same chain, give the same forward kinematics). Joint position and velocity limits are
# Franka's published ones. Note that q = 0 itself is outside joint 4's range; it is only the
# reference configuration that the axes are written at.
#
# End effector: the flange frame F (no hand): point x_p at its origin, line L_p along its z
# axis, which points down at q = 0.
name: panda
description: >-
  Franka Emika Panda, published modified-DH kinematics (flange frame) and joint limits.
units: {length: m, angle: rad}
joints:
  - name: panda_joint1
    type: revolute
    axis: {point: [0.0, 0.0, 0.0], direction: [0.0, 0.0, 1.0]}
    limits: {lower: -2.8973, upper: 2.8973, velocity: 2.1750}
  - name: panda_joint2
    type: revolute
    axis: {point: [0.0, 0.0, 0.333], direction: [0.0, 1.0, 0.0]}
    limits: {lower: -1.7628, upper: 1.7628, velocity: 2.1750}
  - name: panda_joint3
    type: revolute
    axis: {point: [0.0, 0.0, 0.333], direction: [0.0, 0.0, 1.0]}
    limits: {lower: -2.8973, upper: 2.8973, velocity: 2.1750}
  - name: panda_joint4
    type: revolute
    axis: {point: [0.0825, 0.0, 0.649], direction: [0.0, -1.0, 0.0]}
    limits: {lower: -3.0718, upper: -0.0698, velocity: 2.1750}
  - name: panda_joint5
    type: revolute
    axis: {point: [0.0, 0.0, 0.649], direction: [0.0, 0.0, 1.0]}
    limits: {lower: -2.8973, upper: 2.8973, velocity: 2.6100}
  - name: panda_joint6
    type: revolute
    axis: {point: [0.0, 0.0, 1.033], direction: [0.0, -1.0, 0.0]}
    limits: {lower: -0.0175, upper: 3.7525, velocity: 2.6100}
  - name: panda_joint7
    type: revolute
    axis: {point: [0.088, 0.0, 1.033], direction: [0.0, 0.0, -1.0]}
    limits: {lower: -2.8973, upper: 2.8973, velocity: 2.6100}
end_effector:
  point: [0.088, 0.0, 0.926]
  direction: [0.0, 0.0, -1.0]
  rotation: [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]]
