nlverify: 1
name: appendixA-adaptive-tanh
title: "Appendix A: adaptive certainty-equivalence tracking, f = -tanh(alpha x1)"
source: "Appendix A, Section 3.3.1 (second run), eqs. (13), (17)-(18); Figure 5"
description: >
  The Appendix A benchmark x1' = x2 + theta f(x1), x2' = x3, x3' = u with
  f = -tanh(alpha x1), alpha = 4, theta = -1, the whole state measured. The
  certainty-equivalence law u = C(r - y) - G1(x) psi_hat, psi = (theta, theta^2, theta^3),
  adapts psi_hat by the augmented-error law with gamma = 1, h1 = 1/(s+1) and
  h2 = (s+1) n_p (the report's choice that "will always work"; here n_p = H, the operator
  from W e_psi to y - T r, so the error is not filtered). psi_hat(0) = 0, r = 0.1.
# expected (docs/catalog.md): bounded over [0, 10] (psi_hat included), but the transient
#   is unacceptable: peak |y - r| 2.65 against 0.1 for the frozen design psi_hat = psi
#   (x26), peak |u| 6.03 against 0.83; adaptive.peak_ratio: 2 makes that a falsified
#   transient. Tracking is not seen: sup |y - r| = 1.03 over [9, 10], and y still swings
#   at t = 80 (y(80) = 1.10, scipy solve_ivp); W is not persistently exciting there.
plant:
  states: {x1: 0, x2: 0, x3: 0}
  inputs: [u]
  outputs: {y: x1}
  parameters: {theta: -1.0, alpha: 4.0}
  functions:
    f: "-tanh(alpha*s)"
    df: "-alpha*(1 - tanh(alpha*s)**2)"                       # f'
    d2f: "2*alpha**2*tanh(alpha*s)*(1 - tanh(alpha*s)**2)"    # f''
  dynamics: {x1: "x2 + theta*f(x1)", x2: "x3", x3: "u"}
parameters:
  gamma: 1.0
controller:
  adaptive:
    C: {tf: {num: [70.2223, 40.0553, 10], den: [1, 9.5219, 35.3333, 66.6297]}}
    psi:   # y''' = u + G1(x) psi (Appendix A, Section 2.2)
      psi1: {truth: theta, regressor: "x2**2*d2f(x1) + x3*df(x1)"}
      psi2: {truth: "theta**2", regressor: "2*x2*f(x1)*d2f(x1) + x2*df(x1)**2"}
      psi3: {truth: "theta**3", regressor: "f(x1)*df(x1)**2 + f(x1)**2*d2f(x1)"}
    law: {kind: augmented_error, gamma: gamma, h1: {tf: {num: [1], den: [1, 1]}}}
reference: {step: 0.1}
checks:
  structure:
  montecarlo:           # the nominal loop and its frozen twin, no disturbance
    samples: 1
    families: [zero]
    adversarial: false
    horizon: 10
    dt: 2.5e-4          # psi_hat needs it: at 1e-3 its RK4 error is 1e-2, here 3e-5
    extend: 2
    adaptive: {peak_ratio: 2}   # "the transient responses are unacceptable"
  lyapunov:             # not applicable to the adaptive loop (listed with the reason)
expect: {"montecarlo:loop": no_counterexample, "montecarlo:adaptive": falsified}
