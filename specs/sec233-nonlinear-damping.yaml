nlverify: 1
name: sec233-nonlinear-damping
title: "Nonlinear damping against bounded disturbances inside the nonlinearity"
source: "Section 2.3.3, Example"
description: >
  y' = u + (y + d1)^2 + d2 with unknown bounded d1, d2. The law u = -y^2 - (y - r) + v
  cancels the nominal y^2; the nonlinear damping term v = -delta sgn(y - r)(alpha1 +
  alpha2 |y|) dominates the mismatch 2 y d1 + d1^2 + d2, since |d1^2 + d2| <= alpha1
  and 2 |d1| <= alpha2 (here |d1|, |d2| <= 1, so alpha1 = 2, alpha2 = 2). With
  V = (y - r)^2 / 2, V' <= -(y - r)^2 for delta >= 1: asymptotic tracking of the step r for
  every admissible disturbance. delta = 0 (--set delta=0) removes the damping.
# expected (docs/catalog.md):
#   delta = 1 (this file): lyapunov proved, montecarlo no_counterexample (y -> r). The SOS
#     certificate proves exponential tracking: V = (y - r)^2 has V' <= -1.9 V for every
#     admissible d1, d2 (the exact rate is 2: V' = -2V at d1 = d2 = 1, y > r, where the
#     damping exactly matches the mismatch). V' is concave in (d1, d2) on each sign piece,
#     so it is checked at the box's vertices, where the tight identity keeps an interior
#     solution that rounds exactly.
#   delta = 0 (--set delta=0): the report claims a finite escape time for any mismatch.
#     Worked by hand: y' = (2 d1 - 1) y + r + d1^2 + d2 is LINEAR in y, so no finite
#     escape is possible for bounded d1, d2; a constant d1 > 1/2 gives exponential growth
#     (falsified), d1 = 1/2 with r + 1/4 + d2 != 0 linear growth, d1 < 1/2 stays bounded
#     (a steady-state tracking error). The tool must report this, not repeat the claim.
parameters:
  delta: 1
  alpha1: 2.0
  alpha2: 2.0
plant:
  states: {y: 0}
  inputs: [u]
  outputs: {y: y}
  dynamics: {y: "u + (y + d1)**2 + d2"}
controller:
  map: "-y**2 - (y - r) - delta*sign(y - r)*(alpha1 + alpha2*abs(y))"
disturbances:
  d1: {bound: 1.0}
  d2: {bound: 1.0}
reference: {step: 1.0}
checks:
  structure:
  montecarlo:
    samples: 60
    tracking: {final: 0.05}
    bisect: {channel: d1, sign: both, criterion: bounded}   # smallest d1 that unbounds
  lyapunov:             # V = (y - r)^2 on the four sign pieces of the damping term
    tolerance: 0.05
    epsilon: 1.9        # V' <= -1.9 V: |y - r| <= |y(0) - r| e^(-0.95 t)
expect: {montecarlo: no_counterexample, lyapunov: proved}
