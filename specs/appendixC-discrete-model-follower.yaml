nlverify: 1
name: appendixC-discrete-model-follower
title: "Appendix C: the model follower as a 400 Hz sampled controller (RK4)"
source: "Appendix C (discretization of the Appendix A model follower)"
description: >
  The Appendix A model follower (eq. 23, f = -x1^2, theta = 1, C_P = C) implemented as a
  sampled-data controller at 400 Hz with zero-order hold on u, the controller ODE advanced
  by one 4th-order Runge-Kutta step per sample (the controller split into its LTI part in
  feedback with the algebraic nonlinearity u_m = v_m - theta_hat G1~(xi_m)).
# expected (docs/catalog.md):
#   rk4 at 400 Hz reproduces the continuous-time loop (appendixA-model-follower) to
#   plotting accuracy; cruder discretizations (euler, or much lower rates) degrade
#   lyapunov: the sampled loop's fixed point y = r is locally exponentially stable: the
#   one-step map's Jacobian has spectral radius 0.9997678 (near e^(-0.0929/400) of the
#   continuous loop's abscissa -0.0929), a contraction rho = 0.9997679 per period certified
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
  sampling: {rate_hz: 400, method: rk4}
reference: {step: 1.0}
checks:
  structure:
  lyapunov:             # the sampled loop's one-step map, linearized at its fixed point
    certificates: [linearization]
expect: {"lyapunov:linearization": proved}
