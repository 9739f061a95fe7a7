nlverify: 1
name: audit-sf-sin
title: "Linearizing state feedback on x1' = x2 + theta sin(x1), x2' = u with theta_hat != theta"
description: >
  xi = (x1, x2 + theta_hat sin x1); the controller's model gives xi2' = a(x) + u with
  a(x) = theta_hat cos(x1)(x2 + theta_hat sin x1); u = v - a(x_hat), v = C(r - x1_hat),
  C = (6 s + 4)/(s + 5). The actuator disturbance is generated, u1' = -u1; d1 is an
  exogenous disturbance the controller's model sets to zero.
parameters: {theta_hat: 1.3}
plant:
  states: {x1: 0.2, x2: -0.1}
  inputs: [u]
  outputs: {y: x1}
  parameters: {theta: 0.7}
  dynamics: {x1: "x2 + theta*sin(x1)", x2: "u + d1"}
controller:
  state_feedback:
    estimate: {theta: theta_hat}
    C: {tf: {num: [6, 4], den: [1, 5]}}
disturbances:
  u1: {dynamics: "-u1", initial_bound: 0.5}
  u2: {bound: [0.05, 0.1]}
  d1: {bound: 0.3}
reference: {expr: "1 + 0.5*cos(t)"}
checks: [structure]
