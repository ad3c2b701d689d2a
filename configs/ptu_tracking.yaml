# The pan-tilt unit (robots/ptu.yaml) turns its left camera's optical axis onto L_Vref, the
# viewing line from the camera centre through the object's mass point (eq. 29), read from a
# `cgavs estimate` references file (view_dx..dz columns; rows with status != ok skipped).
# The paper: "the same control law can be implemented in the PTU for object tracking using
# L_Vref as the reference" (end of Section V).
#
# Frames: the references are in the left camera frame; offline they are taken as seen from
# the home pose (q = 0) and mapped into the PTU base with that pose's camera frame,
# x_base = R x + t (R, t = the end-effector rotation and point of robots/ptu.yaml at q = 0).
# Only the direction rows of s are controlled (task: direction): 2 joints cannot place a
# 3D point as well. The optical centre sits 3-6 cm off the axes, so the optical axis ends
# parallel to L_Vref within a few cm of it, which at 1 m is ~2-3 deg of view.
#
# Replace the shipped sample (configs/data/ptu_refs.csv, 8 s at 10 Hz, 4 failed frames) with
#   cgavs simulate configs/ptu_tracking.yaml --references refs.csv -o ptu_run/
robot: robots/ptu.yaml
initial_q: [0.3, -0.2]
duration: 8.0
dt: 0.001
integrator: rk4
controller:
  law: tanh
  K: 7.5
  epsilon: 50.0
  task: direction
  oriented: true          # a viewing line has a sign: from the camera to the object
  feedforward: true
reference:
  kind: file
  file: data/ptu_refs.csv
  direction_columns: view
  rotation: [[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]
  translation: [0.03, 0.06, 0.12]
metrics:
  after: 1.0
