nlverify: 1
name: audit-decaying-sensor-error
title: "y' = y^2 + u, u = -y_hat, y_hat = y + d, d' = -d: a large negative d(0) escapes"
description: >
  y' = y^2 - y - d(0) e^(-t) from y(0) = 0; no positive d(0) escapes (y stays below the
  repelling equilibrium 1), a negative d(0) below a critical value pushes y past 1.
plant:
  states: {y: 0}
  inputs: [u]
  outputs: {y: y}
  dynamics: {y: "y**2 + u"}
controller: {map: "-y"}
disturbances:
  u2: {dynamics: "-u2", initial_bound: 5.0}
checks:
  montecarlo:
    samples: 20
    optimizer_iterations: 2
    bisect: {channel: u2, sign: both, tolerance: 0.01}
