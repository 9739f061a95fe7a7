nlverify: 1
name: audit-obs-x-sin
title: "Observer in x on x1' = x2 + theta sin(x1), x2' = u with theta_hat != theta"
description: >
  xhat' = f(xhat, u; theta_hat) + L (y_hat - xhat1), L = (7, 12);
  u = v - theta_hat cos(xhat1)(xhat2 + theta_hat sin xhat1), v = C(r - y_hat).
parameters: {theta_hat: 1.3}
plant:
  states: {x1: 0.2, x2: -0.1}
  inputs: [u]
  outputs: {y: x1}
  parameters: {theta: 0.7}
  dynamics: {x1: "x2 + theta*sin(x1)", x2: "u + d1"}
controller:
  observer:
    coordinates: x
    estimate: {theta: theta_hat}
    L: [7, 12]
    C: {tf: {num: [6, 4], den: [1, 5]}}
disturbances:
  u1: {bound: 0.2}
  u2: {bound: 0.1}
  d1: {bound: 0.3}
reference: {step: 1.0}
checks: [structure]
