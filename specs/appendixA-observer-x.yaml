nlverify: 1
name: appendixA-observer-x
title: "Appendix A: certainty-equivalence law on an observer of x"
source: "Appendix A, Section 4.1, eq. (21)"
description: >
  The Appendix A benchmark (f = -x1^2, theta = 1) with only y = x1 measured. An observer
  in x coordinates, x_hat' = (A - L c^T) x_hat + B u + F1(x_hat) theta_hat + L y, feeds the
  linearizing law u = v - G1(x_hat) psi_hat, v = C(r - y). The report gives no observer
  gain; L = (18, 107, 210) puts the observer poles at -5, -6, -7 (docs/catalog.md).
# expected (docs/catalog.md), unit step from rest, "tracks" = bounded and |y(20) - 1| < 0.05:
#   theta_hat = 1: tracks (zero initial conditions: the observer error stays zero)
#   theta_hat = 1.2 (this file): the report's largest perturbation (Figure 6): tracks.
#   A scipy solve_ivp run (LSODA, rtol 1e-9) of the built loop: y(20) = 0.99995,
#   1.00026, 1.0250 for theta_hat = 1.1, 1.2, 1.3 (tracks); 1.5 escapes at t = 6.04
parameters:
  theta_hat: 1.2
plant:
  states: {x1: 0, x2: 0, x3: 0}
  inputs: [u]
  outputs: {y: x1}
  parameters: {theta: 1.0}
  functions: {f: "-s**2"}      # also -tanh(alpha*s), -s**2/(alpha*s**2 + 1) in the report
  dynamics: {x1: "x2 + theta*f(x1)", x2: "x3", x3: "u"}
controller:
  observer:
    coordinates: x
    estimate: {theta: theta_hat}
    L: [18, 107, 210]
    C: {tf: {num: [70.2223, 40.0553, 10], den: [1, 9.5219, 35.3333, 66.6297]}}
reference: {step: 1.0}
checks:
  structure:
  montecarlo:           # nominal loop (no disturbance), theta_hat on a grid
    samples: 1
    families: [zero]
    adversarial: false
    tracking: {final: 0.05}  # tracks: bounded with |y(20) - 1| < 0.05
    extend: 2
    sweep: {parameter: theta_hat, values: [1.0, 1.005, 1.01, 1.05, 1.1, 1.25, 1.5, 2.0, 2.5, 3.0]}
expect: {montecarlo: falsified}
