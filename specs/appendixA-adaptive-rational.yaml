nlverify: 1
name: appendixA-adaptive-rational
title: "Appendix A: adaptive certainty-equivalence tracking, f = -x1^2/(alpha x1^2 + 1)"
source: "Appendix A, Section 3.3.1 (first run), eqs. (13), (17)-(18); Figure 4"
description: >
  The Appendix A benchmark x1' = x2 + theta f(x1), x2' = x3, x3' = u with
  f = -x1^2/(alpha x1^2 + 1), alpha = 0.05, theta = 1, the whole state measured. The
  certainty-equivalence law u = C(r - y) - G1(x) psi_hat, psi = (theta, theta^2, theta^3),
  adapts psi_hat by the augmented-error law with gamma = 10, h1 = 1/(s+1) and
  h2 = (s+1) n_p (the report's choice that "will always work"; here n_p = H, the operator
  from W e_psi to y - T r, so the error is not filtered). psi_hat(0) = 0, r = 1.
# expected (docs/catalog.md): bounded over [0, 10] (psi_hat included), but the transient
#   is unacceptable: peak |y - r| 33.3 against 1 for the frozen design psi_hat = psi
#   (x33; the frozen loop is the linear one, |y - r| largest at t = 0), peak |u| 57.5
#   against 5.28; adaptive.peak_ratio: 2 makes that a falsified transient. Tracking is not
#   seen: sup |y - r| = 16.9 over [9, 10], and y still swings at t = 80 (y(80) = -9.7,
#   scipy solve_ivp) with this factorization; the report does not give its own.
plant:
  states: {x1: 0, x2: 0, x3: 0}
  inputs: [u]
  outputs: {y: x1}
  parameters: {theta: 1.0, alpha: 0.05}
  functions:
    f: "-s**2/(alpha*s**2 + 1)"
    df: "-2*s/(alpha*s**2 + 1)**2"                 # f'
    d2f: "(6*alpha*s**2 - 2)/(alpha*s**2 + 1)**3"  # f''
  dynamics: {x1: "x2 + theta*f(x1)", x2: "x3", x3: "u"}
parameters:
  gamma: 10.0
controller:
  adaptive:
    C: {tf: {num: [70.2223, 40.0553, 10], den: [1, 9.5219, 35.3333, 66.6297]}}
    psi:   # y''' = u + G1(x) psi (Appendix A, Section 2.2)
      psi1: {truth: theta, regressor: "x2**2*d2f(x1) + x3*df(x1)"}
      psi2: {truth: "theta**2", regressor: "2*x2*f(x1)*d2f(x1) + x2*df(x1)**2"}
      psi3: {truth: "theta**3", regressor: "f(x1)*df(x1)**2 + f(x1)**2*d2f(x1)"}
    law: {kind: augmented_error, gamma: gamma, h1: {tf: {num: [1], den: [1, 1]}}}
reference: {step: 1.0}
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
