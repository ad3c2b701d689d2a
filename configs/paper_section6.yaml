# Section VI of the paper: a 7-DOF arm's end-effector point and line track eq. (43),
#   x_ref = [-0.3 + 0.1 cos 2t, 0.15, 0.25, 0, 1, 0],  xdot_ref = [-0.2 sin 2t, 0, ...],
# with the sliding-mode law u = -J+ K tanh(eps s) (eqs. 33-40; K J+ of eq. 35 reordered so the
# shapes compose for n = 7, see docs/control.md), K = 7.5 I, 10 s at 1 kHz.
#
# The paper's MEXONE arm is not published: robots/arm7.yaml is the stand-in (S-R-S arm,
# 0.30/0.30/0.08 m, iiwa-like limits). The paper gives no epsilon and no initial pose:
# eps = 50 (boundary layer 1/eps = 2 cm, K*eps*dt = 0.375, well below the discrete bound 2)
# and an initial configuration 0.22 m / 28 deg away from x_ref(0) are chosen here.
robot: robots/arm7.yaml
initial_q: [1.0, -1.3, 1.0, 1.7, 0.8, 0.6, 0.0]
duration: 10.0
dt: 0.001
integrator: rk4
controller:
  law: tanh
  K: 7.5
  epsilon: 50.0
  feedforward: false
  oriented: false
  task: pose
  damping: 0.001
limits:
  position: true
  velocity: scale
disturbance:
  kind: none
reference:
  kind: paper
metrics:
  after: 1.0
output:
  plots: true
