nlverify: 1
name: audit-sensor-bias-gain2
title: "undo design with C_P = 2 on y' = y^2 + u: a constant sensor bias b <= -1 diverges"
description: >
  u = -2 y_hat - y_hat^2 with y_hat = y + u2; for constant u2 = b, u1 = c:
  y' = -(2 + 2b) y - b (2 + b) + c, unbounded iff b <= -1 (linear drift at b = -1).
plant: {class: L, P: {tf: {num: [1], den: [1, 0]}}, F: ["y**2"]}
controller: {undo: {C_P: {gain: 2}}}
disturbances: {u1: {bound: 0.2}, u2: {bound: 1.5}}
checks:
  montecarlo:
    samples: 20
    # y^2 cancels: the loop is linear in y, its rates within [-5, 1]/s, and near b = -1 the
    # extended runs reach 2000 s; RK4 at 1e-2 is exact to ~1e-9 there (1e-3: 10x the steps)
    dt: 0.01
    optimizer_iterations: 3
    bisect: {channel: u2, sign: both, tolerance: 0.005}
