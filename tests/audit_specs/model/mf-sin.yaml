nlverify: 1
name: audit-mf-sin
title: "Model follower on x1' = x2 + theta sin(x1), x2' = u, C_P different from C"
description: >
  xi_m' = (xi_m2, v_m), v_m = C(r - xi_m1), u_m = v_m - theta_hat cos(xi_m1) xi_m2,
  u = u_m + C_P(xi_m1 - y_hat) + u1, C = (6 s + 4)/(s + 5), C_P = (2 s + 1)/(s + 3).
parameters: {theta_hat: 1.3}
plant:
  states: {x1: 0.2, x2: -0.1}
  inputs: [u]
  outputs: {y: x1}
  parameters: {theta: 0.7}
  dynamics: {x1: "x2 + theta*sin(x1)", x2: "u + d1"}
controller:
  model_follower:
    estimate: {theta: theta_hat}
    C: {tf: {num: [6, 4], den: [1, 5]}}
    C_P: {tf: {num: [2, 1], den: [1, 3]}}
disturbances:
  u1: {bound: 0.2}
  u2: {bound: 0.1}
  d1: {bound: 0.3}
reference: {expr: "sin(0.5*t) + 1"}
checks: [structure]
