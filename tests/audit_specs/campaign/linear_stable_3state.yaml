nlverify: 1
name: audit-linear-stable-3state
title: "1/(s+1)^3 with a PI controller (s + 0.5)/s: a stable linear loop"
description: >
  Characteristic polynomial s (s + 1)^3 + s + 0.5; every bounded (u1, u2) gives a
  bounded response.
plant:
  states: {x1: 0, x2: 0, x3: 0}
  inputs: [u]
  outputs: {y: x1}
  dynamics: {x1: "x2", x2: "x3", x3: "-x1 - 3*x2 - 3*x3 + u"}
controller: {tf: {num: [1, 0.5], den: [1, 0]}}
disturbances: {u1: {bound: 2.0}, u2: {bound: 2.0}}
checks:
  # a linear loop with modes of at most a few 1/s: RK4 at 1e-2 is far inside its accuracy
  # and stability; the 40 samples (the rule of three) stay
  montecarlo: {samples: 40, seed: 3, optimizer_iterations: 3, dt: 0.01}
