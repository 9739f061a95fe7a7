nlverify: 1
name: sec241-lambda-inconsistent
title: "λ program: data inconsistent with gamma (the true gain is ten times P0's)"
source: "Section 2.4.1"
description: >
  The true plant 10/(s+1) lies far outside the assumed bound: its Youla parameter Q_p
  has H∞ norm 1.64 > gamma = 0.5. No λ with |λ|_1 <= 1/gamma makes the logged data
  consistent, and the check names the first checkpoint that no admissible λ satisfies.
plant:
  states: {x1: 0}
  inputs: [u]
  outputs: {y: x1}
  dynamics: {x1: "-x1 + 10*u"}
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
expect: {lambda: falsified}
