nlverify: 1
name: audit-undo-dynamic
title: "Undo design C = C_P M + F with a dynamic C_P and a cubic M"
description: >
  M(y) = y + y^3 (explicit Cardano inverse), P = 2/(s^2 + 0.5 s), F(y) = cos(y) + y^2,
  C_P = (5 s + 3)/(s + 4): u = C_P(M(r) - M(y_hat)) - F(y_hat) + u1.
parameters: {k: 1.0}
plant:
  class: L
  M:
    map: ["y + y**3"]
    inverse: ["(z/2 + sqrt(z**2/4 + 1/27))**(1/3) - 1/(3*(z/2 + sqrt(z**2/4 + 1/27))**(1/3))"]
  P: {tf: {num: [2], den: [1, 0.5, 0]}}
  F: ["cos(y) + k*y**2"]
controller:
  undo:
    C_P: {tf: {num: [5, 3], den: [1, 4]}}
disturbances:
  u1: {bound: 0.4}
  u2: {bound: 0.25}
reference: {step: 0.8}
checks: [structure]
