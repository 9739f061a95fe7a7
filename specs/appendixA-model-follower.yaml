nlverify: 1
name: appendixA-model-follower
title: "Appendix A: certainty-equivalence model follower under parameter mismatch"
source: "Appendix A, Section 4.3, eq. (23)"
description: >
  The Appendix A benchmark (f = -x1^2, theta = 1). A model of the plant with theta_hat,
  linearized exactly since its states are known, generates the feedforward:
  xi_m' = A xi_m + B v_m, y_m = xi_m1, v_m = C(r - y_m), u_m = v_m - theta_hat
  G1~(xi_m), and the feedback u = u_m + C_P(y_m - y) with C_P = C. The least sensitive of
  the four certainty-equivalence schemes.
# expected (docs/catalog.md), unit step from rest, "tracks" = bounded and |y(20) - 1| < 0.05:
#   tracks for theta_hat from 1 up to 3 (the report's Figure 9: 1.25 ... 3); ranked first
#   theta_hat = 1.5 (this file): tracks. A scipy solve_ivp run (LSODA, rtol 1e-9) of the
#   built loop: y(20) = 1.0022, 0.9975, 0.9897 for theta_hat = 2, 2.5, 3 (tracks)
#   lyapunov: the equilibrium y = r is locally exponentially stable, and the loop's
#   Jacobian (affine in theta_hat) has one common quadratic Lyapunov function on [1, 3]
parameters:
  theta_hat: 1.5
plant:
  states: {x1: 0, x2: 0, x3: 0}
  inputs: [u]
  outputs: {y: x1}
  parameters: {theta: 1.0}
  functions: {f: "-s**2"}      # also -tanh(alpha*s), -s**2/(alpha*s**2 + 1) in the report
  dynamics: {x1: "x2 + theta*f(x1)", x2: "x3", x3: "u"}
controller:
  model_follower:
    estimate: {theta: theta_hat}
    C: {tf: {num: [70.2223, 40.0553, 10], den: [1, 9.5219, 35.3333, 66.6297]}}
    C_P: same_as_C
reference: {step: 1.0}
checks:
  structure:
  lyapunov:             # the linearized loop: one quadratic V for every theta_hat in [1, 3]
    certificates: [linearization, polytope]
    polytope: {parameters: {theta_hat: [1.0, 3.0]}}
  montecarlo:           # nominal loop (no disturbance), theta_hat on a grid
    samples: 1
    families: [zero]
    adversarial: false
    tracking: {final: 0.05}  # tracks: bounded with |y(20) - 1| < 0.05
    extend: 2
    sweep: {parameter: theta_hat, values: [1.0, 1.005, 1.01, 1.05, 1.1, 1.25, 1.5, 2.0, 2.5, 3.0]}
expect: {montecarlo: no_counterexample, "montecarlo:theta_hat=3": no_counterexample,
         lyapunov: proved}
