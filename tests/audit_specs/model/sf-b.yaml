nlverify: 1
name: audit-sf-b
title: "Linearizing state feedback with a state-dependent input gain b(x) = 1 + 0.5 x1^2"
description: >
  x1' = x2 + theta sin(x1), x2' = (1 + 0.5 x1^2) u: xi2' = a(x) + b(x) u with
  a = theta_hat cos(x1)(x2 + theta_hat sin x1), b = 1 + 0.5 x1^2, so
  u = (v - a(x_hat))/b(x_hat), v = C(r - x1_hat) with the static C = 4 (zero bound on u2_2).
parameters: {theta_hat: 0.4}
plant:
  states: {x1: 0, x2: 0}
  inputs: [u]
  outputs: {y: x1}
  parameters: {theta: -0.6}
  dynamics: {x1: "x2 + theta*sin(x1)", x2: "(1 + 0.5*x1**2)*u"}
controller:
  state_feedback:
    estimate: {theta: theta_hat}
    C: {gain: 4}
disturbances:
  u1: {bound: 0.1}
  u2: {bound: [0.2, 0]}
reference: {step: -0.5}
checks: [structure]
