nlverify: 1
name: appendixA-state-x
title: "Appendix A: certainty-equivalence linearizing feedback on the measured state x"
source: "Appendix A, Sections 3.1-3.2, eqs. (11), (20)"
description: >
  The benchmark x1' = x2 + theta f(x1), x2' = x3, x3' = u, y = x1 with f = -x1^2 and
  theta = 1; the controller assumes theta_hat. With the whole state x measured, the
  certainty-equivalence law (20) is u = v - G1(x) psi_hat = v - theta_hat
  G1~(Phi_hat(x)), G1~(xi) = f''(xi1) xi2^2 + f'(xi1) xi3, with v = C(r - y) and C(s) the
  H2 tracking compensator for 1/s^3. At theta_hat = theta the loop from r to y is the
  linear loop 1/s^3 with C(s); the report finds tracking lost by theta_hat = 1.005.
# expected (docs/catalog.md), unit step from rest, "tracks" = bounded and |y(20) - 1| < 0.05:
#   theta_hat = 1 (--set theta_hat=1): tracks (the linear loop)
#   theta_hat = 1.005 (this file): lost -- the most sensitive of the four schemes;
#   a scipy solve_ivp run (LSODA, rtol 1e-9) of the built loop: theta_hat = 1.0025
#   gives y(20) = 1.0996 (lost), 1.005 escapes (|x| > 1e6) at t = 19.65;
#   montecarlo/sweep over theta_hat ranks it last (state-x < observer-x < observer-xi
#   < model follower)
parameters:
  theta_hat: 1.005
plant:
  states: {x1: 0, x2: 0, x3: 0}
  inputs: [u]
  outputs: {y: x1}
  parameters: {theta: 1.0}
  functions: {f: "-s**2"}      # also -tanh(alpha*s), -s**2/(alpha*s**2 + 1) in the report
  dynamics: {x1: "x2 + theta*f(x1)", x2: "x3", x3: "u"}
controller:
  state_feedback:
    estimate: {theta: theta_hat}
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
expect: {montecarlo: falsified, "montecarlo:theta_hat=1": no_counterexample,
         "montecarlo:theta_hat=1.005": falsified}
