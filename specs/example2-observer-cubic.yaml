nlverify: 1
name: example2-observer-cubic
title: "Cubic cancellation on an estimate with a decaying error: beta = 1 escapes"
source: "Section 2.6.3, Example 2 (equations 2.1-2.3)"
description: >
  y' = y^3 + u with the law u = -alpha y_hat - beta y_hat^3 on the estimate
  y_hat = y + d, where the estimation error decays, d' = -d (eq. 2.1), from an unknown
  d(0) with |d(0)| <= 10. The loop is y' = -alpha (y + d) + y^3 - beta (y + d)^3 (2.2).
  beta > 1 (--set beta=2): y stays bounded for every d(0) (the (1 - beta) y^4 term of V'
  in (2.3) dominates). beta = 1, the exact cancellation, is only locally stable: for
  d(0) large enough y escapes in finite time.
# expected (docs/catalog.md):
#   beta = 1 (this file): montecarlo falsified, with the critical d(0) reported.
#     Independent check (scipy LSODA, rtol 1e-10, alpha = 1, y(0) = 0): escape for
#     d(0) > 1.6194 (to |y| = 1e6 within 20 s), bounded below.
#   beta = 2 (--set beta=2): montecarlo no_counterexample for |d(0)| <= 10.
#   lyapunov: with V from the linearization's Lyapunov equation, {V <= c} lies in the
#     region of attraction; for y(0) = 0 it certifies |d(0)| <= 1.158 (< 1.6194).
parameters:
  alpha: 1.0
  beta: 1.0
plant:
  states: {y: 0}
  inputs: [u]
  outputs: {y: y}
  dynamics: {y: "y**3 + u"}
controller:
  map: "-alpha*y - beta*y**3"      # y here is the measured y_hat = y + u2
disturbances:
  u2: {dynamics: "-u2", initial_bound: 10.0}   # d' = -d, |d(0)| <= 10
checks:
  structure:
  montecarlo:            # the critical d(0): smallest escaping initial value of u2
    samples: 60
    bisect: {channel: u2, sign: positive, tolerance: 0.01}
  lyapunov:              # a certified set of d(0) (with y(0) = 0), inside the threshold
    certificates: [linearization, region_of_attraction]
expect: {montecarlo: falsified, lyapunov: proved}
