nlverify: 1
name: sec241-lambda
title: "λ program: a Youla update of C0 = 1 for 1/(s+1) with an unmodelled lag"
source: "Section 2.4.1"
description: >
  The true plant is the nominal P0 = 1/(s+1) with an unmodelled lag 1/(0.2 s + 1); C0 = 1
  leaves a steady-state error of 1/2. Its Youla parameter Q_p has H∞ norm 0.192, inside
  gamma = 0.5. The program mixes three stable Q_ci of norm 1 within |λ|_1 <= 2 and the
  re-simulated C(λ*) tracks the unit step with about a third of C0's L2 error.
plant:
  states: {x1: 0, x2: 0}
  inputs: [u]
  outputs: {y: x1}
  dynamics: {x1: "x2", x2: "5*(u - x1 - 1.2*x2)"}
controller: {gain: 1}
reference: {step: 1.0}
lambda_program:
  P0: {tf: {num: [1], den: [1, 1]}}
  gamma: 0.5
  basis:
    - {gain: 1}
    - {tf: {num: [1], den: [1, 1]}}
    - {tf: {num: [2], den: [1, 2]}}
  data:
    simulate: {horizon: 10, dt: 0.01}
  checkpoints: [2.5, 5, 7.5, 10]
checks: [structure, lambda]
expect: {lambda: proved}
