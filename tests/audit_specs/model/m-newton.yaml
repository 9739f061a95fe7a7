nlverify: 1
name: audit-m-newton
title: "Two-output L plant whose M has no closed-form inverse (Newton fallback)"
description: >
  M(y) = (y1 + 0.5 sin(y1), y2 + y1^3): y1 + 0.5 sin(y1) = z1 has no closed form, so
  M^-1 is the residual-checked Newton solve. P, F and the controller as in
  m-triangular-inverse.yaml.
plant:
  class: L
  output: [y1, y2]
  M:
    map: ["y1 + 0.5*sin(y1)", "y2 + y1**3"]
  P: {ss: {A: [[0, 1], [-2, -1]], B: [[0], [1]], C: [[1, 0], [0, 1]]}}
  F: ["sin(y1)*y2"]
controller:
  gain: [[3, 2]]
disturbances:
  u1: {bound: 0.5}
  u2: {bound: [0.1, 0.2]}
reference: {expr: "0.5*sin(3*t) + 0.2*t"}
checks: [structure]
