nlverify: 1
name: audit-m-triangular-inverse
title: "Two-output L plant, triangular M with its inverse given, F of both outputs"
description: >
  M(y) = (y1, y2 + y1^3), inverse (z1, z2 - z1^3); P = (sI - A)^-1 B with C = I,
  A = [[0, 1], [-2, -1]], B = (0, 1); F(y) = sin(y1) y2. Gain controller on
  e = (r - y1_hat, -y2_hat): u = 3 e1 + 2 e2 + u1. Reference 0.5 sin(3t) + 0.2 t.
plant:
  class: L
  output: [y1, y2]
  M:
    map: ["y1", "y2 + y1**3"]
    inverse: ["z1", "z2 - z1**3"]
  P: {ss: {A: [[0, 1], [-2, -1]], B: [[0], [1]], C: [[1, 0], [0, 1]]}}
  F: ["sin(y1)*y2"]
  x0: [0.1, -0.2]
controller:
  gain: [[3, 2]]
disturbances:
  u1: {bound: 0.5}
  u2: {bound: [0.1, 0.2]}
reference: {expr: "0.5*sin(3*t) + 0.2*t"}
checks: [structure]
