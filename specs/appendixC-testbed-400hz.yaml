nlverify: 1
name: appendixC-testbed-400hz
title: "Appendix C: the testbed's model follower and identifier as a 400 Hz sampled controller (RK4)"
source: "Appendix C (Kabuli, Bhat, Kosut, ACC 1993): Figures 10, 13 and 14"
description: >
  A representative model of the testbed (the report does not print its matrices; every
  number below is a choice documented in docs/catalog.md): an inertia wheel (yaw y = thw)
  driven through a compliant, damped coupling by the motor (thm, u the motor torque) and
  carrying a flexible beam (three clamped modes q1..q3). 10 states, relative degree 3
  from u to y, minimum phase with the lightly damped zero at 3.25 Hz (the clamped beam's
  first frequency) and the first flexible mode at 4.74 Hz. The wheel feels the periodic
  4 Hz disturbance torque w and the friction theta*f(y'), f = sat(40 s). The model
  follower (Figure 10): a signal generator, the plant's model with theta_hat and the smooth
  f^ = tanh(40 s), driven by w_hat, the estimate of the measured w by a gradient identifier
  of its first 7 harmonics (coefficients from zero, converging at the rate gain/2 = 5/s),
  linearized so that y_m''' = v_m = C(r - y_m); the inner loop u = u_m + 10 (y_m - y).
  follower = 0 switches the generator out (engage): u = 10 (r - y), Figure 13's top strip. Sampled at 400 Hz: the controller ODE (generator, identifier and C) advanced by one 4th-order Runge-Kutta step per sample with the measurements held, u held (zero-order hold).
# expected (docs/catalog.md): the report's discretization (Figures 13, 14): the controller
#   (generator, identifier, C) advanced by one RK4 step per 2.5 ms sample, u held. Against
#   follower = 0 the harmonics of y at 4..28 Hz are reduced by 25.6, 19.9, 15.1, 11.9,
#   9.95, 8.46, 7.23 dB in steady state (the report: 26, 26, 26, 16, 16, 16, 10): the held
#   feedforward and the sampled identifier leave a residual growing with the frequency
parameters:
  theta_hat: 0.3      # the report's theta = theta_hat = 0.3
  follower: 1         # 1: the model follower; 0: the inner loop C = 10 alone
plant:
  states: {thm: 0, wm: 0, thw: 0, ww: 0, q1: 0, v1: 0, q2: 0, v2: 0, q3: 0, v3: 0}
  inputs: [u]
  outputs: {y: thw, wd: w}    # the wheel's yaw, and the measured disturbance torque
  parameters: {theta: 0.3, Jm: 0.01, kc: 50, cc: 0.5, J: 0.1,
               s1: 0.245, s2: 0.1, s3: 0.05, F1: 3.25, F2: 15, F3: 40,
               z1: 0.02, z2: 0.02, z3: 0.02}
  functions:
    f: "sat(40*s)"            # the plant's friction
    fhat: "tanh(40*s)"        # its smooth design model, used by the generator
    # the wheel's acceleration: coupling torque, disturbance and friction d, the beam's
    # reaction; J - s1^2 - s2^2 - s3^2 is the wheel's inertia with the beam's modes free
    acc:
      args: [dth, dw, a1, b1, a2, b2, a3, b3, d]
      expr: "(kc*dth + cc*dw + d + s1*(2*z1*(2*pi*F1)*b1 + (2*pi*F1)**2*a1) + s2*(2*z2*(2*pi*F2)*b2 + (2*pi*F2)**2*a2) + s3*(2*z3*(2*pi*F3)*b3 + (2*pi*F3)**2*a3))/(J - s1**2 - s2**2 - s3**2)"
  dynamics:
    thm: wm
    wm: "(u - kc*(thm - thw) - cc*(wm - ww))/Jm"
    thw: ww
    ww: "acc(thm - thw, wm - ww, q1, v1, q2, v2, q3, v3, w - theta*f(ww))"
    q1: v1
    v1: "-s1*acc(thm - thw, wm - ww, q1, v1, q2, v2, q3, v3, w - theta*f(ww)) - 2*z1*(2*pi*F1)*v1 - (2*pi*F1)**2*q1"
    q2: v2
    v2: "-s2*acc(thm - thw, wm - ww, q1, v1, q2, v2, q3, v3, w - theta*f(ww)) - 2*z2*(2*pi*F2)*v2 - (2*pi*F2)**2*q2"
    q3: v3
    v3: "-s3*acc(thm - thw, wm - ww, q1, v1, q2, v2, q3, v3, w - theta*f(ww)) - 2*z3*(2*pi*F3)*v3 - (2*pi*F3)**2*q3"
controller:
  model_follower:
    estimate: {theta: theta_hat, f: fhat, w: w_hat}
    # the tracking compensator of the chain 1/s^3: closed-loop poles all at -10
    C: {tf: {num: [10000, 50000, 100000], den: [1, 50, 1000]}}
    C_P: {gain: 10}
    engage: follower
    identifiers:
      w_hat: {signal: wd, fundamental_hz: 4, harmonics: 7, gain: 10}
  sampling: {rate_hz: 400, method: rk4}   # one RK4 step of the controller per sample
disturbances:
  w:                          # 4 Hz periodic torque: 10 harmonics, the identifier fits 7
    periodic: {f0: 4, amplitudes: [0.02, 0.012, 0.008, 0.006, 0.004, 0.003, 0.002, 0.0015,
                                   0.001, 0.0008],
               phases: [0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5]}
reference: {step: -0.003}     # the base commanded a -3 mrad slew
checks:
  structure:
  harmonics:
    fundamental_hz: 4
    count: 7
    baseline: {set: {follower: 0}}
    min_reduction_db: 7
    settle: 8
    periods: 4
    substeps: 4           # plant steps of 0.625 ms per sample (the fastest mode is 42 Hz)
expect: {harmonics: no_counterexample, structure: proved}
