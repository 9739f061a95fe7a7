nlverify: 1
name: audit-saddle-node-u1
title: "x' = -x + x^2 + u1: bounded from x(0) = 0 iff the constant actuator bias is <= 1/4"
description: >
  Equilibria x = (1 +- sqrt(1 - 4b))/2 exist iff b <= 1/4; from 0 the trajectory settles
  on the smaller one. For b = 1/4 + eps it passes the bottleneck near x = 1/2 slowly and
  then escapes: x' = (x - 1/2)^2 + eps reaches infinity at
  t = (pi/2 + atan(1/(2 sqrt(eps))))/sqrt(eps), 4.712 for b = 1/2.
plant:
  states: {x: 0}
  inputs: [u]
  outputs: {y: x}
  dynamics: {x: "-x + x**2 + u"}
controller:
  map: "0*y"
disturbances:
  u1: {bound: 0.5}
checks:
  montecarlo:
    samples: 20
    optimizer_iterations: 3
    bisect: {channel: u1, sign: positive, tolerance: 0.005}
