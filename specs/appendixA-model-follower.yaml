nlverify: 1
name: appendixA-model-follower
title: "Appendix A: certainty-equivalence model follower under parameter mismatch"
source: "Appendix A, Section 4.3, eq. (23)"
parameters:
  theta_hat: 1.5
plant:
  states: {x1: 0, x2: 0, x3: 0}
  inputs: [u]
  outputs: {y: x1}
  parameters: {theta: 1.0}
  functions: {f: "-s**2"}
  dynamics: {x1: "x2 + theta*f(x1)", x2: "x3", x3: "u"}
controller:
  model_follower:
    estimate: {theta: theta_hat}
    C: {tf: {num: [70.2223, 40.0553, 10], den: [1, 9.5219, 35.3333, 66.6297]}}
    C_P: same_as_C
reference: {step: 1.0}
checks: [structure]
