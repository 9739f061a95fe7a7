nlverify: 1
name: audit-slow-divergence
title: "x' = eps x + u1: a constant bias b grows like (b/eps)(e^(eps t) - 1), eps = 0.01"
parameters: {eps: 0.01}
plant:
  states: {x: 0}
  inputs: [u]
  outputs: {y: x}
  dynamics: {x: "eps*x + u"}
controller: {map: "0*y"}
disturbances: {u1: {bound: 1.0}}
checks:
  montecarlo:
    samples: 12
    # the loop is linear with |rates| <= 0.02/s: RK4's error at 1e-2 is ~1e-12 relative, and
    # the extended runs reach 1000-2000 s (10 time constants): 1e-3 would cost 10x the steps
    dt: 0.01
    optimizer_iterations: 2
    bisect: {channel: u1, sign: positive}
