nlverify: 1
name: example1-nmp
title: "Output tracking with non-minimum-phase zero dynamics vs. integrator augmentation"
source: "Section 2.6.1, Example 1"
description: >
  x1' = x2 + f(x1), x2' = 4(x2 - x1) + u, y = x2 - x1, f = (.)^3 (for f = 0 the transfer
  function is (s - 1)/(s - 2)^2). The states are measured (outputs y, x1, x2); one
  controller state eta' = r - y is the integrator of the augmented design. The parameter
  `augmented` selects the law: 0 (this file) the output-tracking law
  u = -4 y + x2 + f(x1) + alpha (r - y), which gives (y - r)' = -alpha (y - r) but leaves
  the zero dynamics x1' = x1 + f(x1) + r + (y(0) - r) e^(-alpha t), unbounded; 1
  (--set augmented=1) the integrator-augmented design: z = eta + x1 has relative degree 3,
  xi = (z, z', z'') = (eta + x1, r + x1 + f(x1), (1 + f'(x1))(x2 + f(x1))),
  xi3' = alpha(x) + beta(x1) u with beta = 1 + f'(x1), alpha(x) = f''(x1)(x2 + f)^2 +
  beta(x1)(4(x2 - x1) + f'(x1)(x2 + f)), and the law alpha(x) + beta(x1) u =
  -psi3 xi1 - psi2 xi2 - psi1 xi3 (the report's OCR'd +psi3 xi1 is a sign slip; with
  s^3 + psi1 s^2 + psi2 s + psi3 = (s + 2)^3 Hurwitz), so xi -> 0, y -> r with bounded
  states.
# expected (docs/catalog.md):
#   augmented = 0 (this file): y -> r but the states are unbounded (finite escape of
#     x1' = x1 + x1^3 + ...): montecarlo falsified
#   augmented = 1 (--set augmented=1): tracks with bounded states (x1 -> the real root of
#     x1^3 + x1 + r = 0, x2 -> -x1^3): montecarlo no_counterexample for small u1, u2
parameters:
  augmented: 0
  alpha: 1.0
  psi1: 6.0
  psi2: 12.0
  psi3: 8.0
plant:
  states: {x1: 0, x2: 0}
  inputs: [u]
  outputs: {y: "x2 - x1", x1: x1, x2: x2}
  functions: {f: "s**3"}
  dynamics: {x1: "x2 + f(x1)", x2: "4*(x2 - x1) + u"}
controller:
  ode:
    states: {eta: 0}
    dynamics: {eta: "r - y"}
    output: >-
      (1 - augmented)*(-4*y + x2 + f(x1) + alpha*(r - y))
      + augmented*(-psi3*(eta + x1) - psi2*(r + x1 + f(x1))
                   - psi1*(1 + diff(f(x1), x1))*(x2 + f(x1))
                   - diff(f(x1), x1, 2)*(x2 + f(x1))**2
                   - (1 + diff(f(x1), x1))*(4*(x2 - x1) + diff(f(x1), x1)*(x2 + f(x1)))
                  )/(1 + diff(f(x1), x1))
disturbances:
  u1: {bound: 0.1}
  u2: {bound: [0.01, 0.01, 0.01]}
reference: {step: 1.0}
checks:
  structure:
  montecarlo: {samples: 40}   # every state watched, not only y
expect: {montecarlo: falsified}
