nlverify: 1
name: audit-names-clash
title: "Plant states named like the tool's internal states (xc1, xhat1)"
description: >
  xc1' = xhat1, xhat1' = u - xc1 - 0.5 xhat1, y = xc1, with an observer in x (L = (3, 2))
  and v = C(r - y_hat), C = (2 s + 1)/(s + 3): the controller's realization and observer
  states must be new symbols, not the plant's.
plant:
  states: {xc1: 0.5, xhat1: 0}
  outputs: {y: xc1}
  dynamics: {xc1: "xhat1", xhat1: "u - xc1 - 0.5*xhat1"}
controller:
  observer: {coordinates: x, L: [3, 2], C: {tf: {num: [2, 1], den: [1, 3]}}}
disturbances: {u1: {bound: 0.1}, u2: {bound: 0.1}}
reference: {step: 1.0}
checks: [structure]
