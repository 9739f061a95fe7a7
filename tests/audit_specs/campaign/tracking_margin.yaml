nlverify: 1
name: audit-tracking-margin
title: "x' = -x + u, u = k (r - y_hat), r = 1: |r - y(T)| up to (1 + k b2 + b1)/(1 + k)"
description: >
  Steady state under constant biases: r - y = (1 + k u2 - u1)/(1 + k); the worst is
  u2 = b2, u1 = -b1; (1 + 0.49 + 1.5)/50 = 0.0598 > 0.05 for k = 49.
parameters: {k: 49.0}
plant:
  states: {x: 0}
  inputs: [u]
  outputs: {y: x}
  dynamics: {x: "-x + u"}
controller: {map: "k*(r - y)"}
reference: {step: 1.0}
disturbances: {u1: {bound: 1.5}, u2: {bound: 0.01}}
checks:
  montecarlo:
    samples: 20
    optimizer_iterations: 3
    tracking: {final: 0.05}
