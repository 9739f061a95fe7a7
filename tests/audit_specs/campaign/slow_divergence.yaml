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
    optimizer_iterations: 2
    bisect: {channel: u1, sign: positive}
