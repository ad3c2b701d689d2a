# The pan-tilt unit (robots/ptu.yaml) turns its left camera's optical axis onto L_Vref, the
# viewing line from the camera centre through the object's mass point x_Mref (eq. 29,
# L_Vref = x_Mref ^ c_l ^ einf), read from a `cgavs estimate` references file (rows with
# status != ok are skipped). The paper: "the same control law can be implemented in the PTU
# for object tracking using L_Vref as the reference" (end of Section V).
#
# task: look_at makes the end-effector line (p = camera centre c_l, d = optical axis) pass
# through x_Mref: d_ref = (x_Mref - p) / |x_Mref - p|, recomputed from the current camera
# centre, with the task Jacobian J_d + (I - u u^T) J_p / r (docs/control.md). So the line
# converges to L_Vref itself, not only to a parallel of it (task: direction with
# direction_columns: view would track the recorded view_dx..dz directions instead).
#
# Frames: the references are in the left camera frame; offline they are taken as seen from
# the home pose (q = 0) and mapped into the PTU base with that pose's camera frame,
# x_base = R x + t (R, t = the end-effector rotation and point of robots/ptu.yaml at q = 0).
#
# The shipped sample (configs/data/ptu_refs.csv: 8 s at 10 Hz, 4 failed frames) stands in for
# a real run; use your own with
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
  task: look_at           # oriented by construction: from the camera to the object
  feedforward: true
reference:
  kind: file
  file: data/ptu_refs.csv
  direction_columns: view   # read and checked; look_at derives the direction from mass_*
  rotation: [[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]
  translation: [0.03, 0.06, 0.12]
metrics:
  after: 1.0
