nlverify: 1
name: appendixA-observer-xi
title: "Appendix A: certainty-equivalence law on an observer of xi"
source: "Appendix A, Section 4.2, eq. (22)"
description: >
  The Appendix A benchmark (f = -x1^2, theta = 1) with only y = x1 measured. An observer
  in the linearizing coordinates, xi_hat' = (A - L c^T) xi_hat + B[u + theta_hat
  G1~(xi_hat)] + L y, feeds u = v - theta_hat G1~(xi_hat), v = C(r - y), so that the
  observer's last row is driven by v alone. L = (18, 107, 210): observer poles -5, -6, -7.
# expected (docs/catalog.md), unit step from rest, "tracks" = bounded and |y(20) - 1| < 0.05:
#   theta_hat = 1: tracks; the report perturbs theta_hat to 1.25, 1.5, 1.75, 2 (Figure 7)
#   theta_hat = 2 (this file): lost. A scipy solve_ivp run (LSODA, rtol 1e-9) of the
#   built loop: 1.25 tracks (y(20) = 1.0070), 1.5 lost (y(20) = 42.5), 1.75 and 2
#   escape (t = 12.9, 8.4) -- with this L less robust than the observer in x
parameters:
  theta_hat: 2.0
plant:
  states: {x1: 0, x2: 0, x3: 0}
  inputs: [u]
  outputs: {y: x1}
  parameters: {theta: 1.0}
  functions: {f: "-s**2"}      # also -tanh(alpha*s), -s**2/(alpha*s**2 + 1) in the report
  dynamics: {x1: "x2 + theta*f(x1)", x2: "x3", x3: "u"}
controller:
  observer:
    coordinates: xi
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
