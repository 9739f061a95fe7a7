nlverify: 1
name: audit-obs-xi-sin
title: "Observer in xi on x1' = x2 + theta sin(x1), x2' = u with theta_hat != theta"
description: >
  xihat' = (xihat2, v) + L (y_hat - xihat1), L = (7, 12);
  u = v - theta_hat cos(xihat1) xihat2, v = C(r - y_hat).
parameters: {theta_hat: 1.3}
plant:
  states: {x1: 0.2, x2: -0.1}
  inputs: [u]
  outputs: {y: x1}
  parameters: {theta: 0.7}
  dynamics: {x1: "x2 + theta*sin(x1)", x2: "u + d1"}
controller:
  observer:
    coordinates: xi
    estimate: {theta: theta_hat}
    L: [7, 12]
    C: {tf: {num: [6, 4], den: [1, 5]}}
disturbances:
  u1: {bound: 0.2}
  u2: {bound: 0.1}
  d1: {bound: 0.3}
reference: {step: 1.0}
checks: [structure]
