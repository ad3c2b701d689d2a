# Franka Emika Panda as a modified (Craig) DH table, as published by Franka Emika
# ("Robot and interface specifications", Denavit-Hartenberg parameters; flange d = 0.107 m),
# with the published joint position and velocity limits. Used by the import tests.
name: panda_mdh
description: Franka Emika Panda, published modified DH parameters (flange frame)
units: {length: m, angle: rad}
dh:
  convention: modified
  joints:
    - {name: panda_joint1, a: 0.0,     d: 0.333, alpha: 0.0,                 limits: {lower: -2.8973, upper: 2.8973, velocity: 2.1750}}
    - {name: panda_joint2, a: 0.0,     d: 0.0,   alpha: -1.5707963267948966, limits: {lower: -1.7628, upper: 1.7628, velocity: 2.1750}}
    - {name: panda_joint3, a: 0.0,     d: 0.316, alpha: 1.5707963267948966,  limits: {lower: -2.8973, upper: 2.8973, velocity: 2.1750}}
    - {name: panda_joint4, a: 0.0825,  d: 0.0,   alpha: 1.5707963267948966,  limits: {lower: -3.0718, upper: -0.0698, velocity: 2.1750}}
    - {name: panda_joint5, a: -0.0825, d: 0.384, alpha: -1.5707963267948966, limits: {lower: -2.8973, upper: 2.8973, velocity: 2.6100}}
    - {name: panda_joint6, a: 0.0,     d: 0.0,   alpha: 1.5707963267948966,  limits: {lower: -0.0175, upper: 3.7525, velocity: 2.6100}}
    - {name: panda_joint7, a: 0.088,   d: 0.0,   alpha: 1.5707963267948966,  limits: {lower: -2.8973, upper: 2.8973, velocity: 2.6100}}
  tool: {a: 0.0, d: 0.107, alpha: 0.0, theta: 0.0}
