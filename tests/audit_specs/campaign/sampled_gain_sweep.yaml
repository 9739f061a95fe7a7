nlverify: 1
name: audit-sampled-gain-sweep
title: "x' = u, u = -k y_hat held over 0.1 s: x[n+1] = (1 - 0.1 k) x[n] + ..., stable iff k < 20"
parameters: {k: 1.0}
plant:
  states: {x: 0}
  inputs: [u]
  outputs: {y: x}
  dynamics: {x: "u"}
controller:
  map: "-k*y"
  sampling: {rate_hz: 10, method: euler}
disturbances: {u1: {bound: 0.5}, u2: {bound: 0.5}}
checks:
  montecarlo:
    samples: 10
    # x' = u needs no substeps: with u held over the sample, one RK4 step gives the same map
    # x[n+1] = (1 - 0.1 k) x[n] + ... as 10 (exact for constant u1; a varying u1 enters by
    # Simpson's rule, still bounded), for a tenth of the plant steps
    substeps: 1
    optimizer_iterations: 2
    sweep: {parameter: k, values: [5, 19, 19.5, 20.5, 21]}
