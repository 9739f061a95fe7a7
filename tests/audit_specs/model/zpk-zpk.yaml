nlverify: 1
name: audit-zpk-zpk
title: "The tf2-tf2 loop written as zeros, poles and gain"
description: >
  P = (s + 3)/((s - 1)(s + 2)), C = 4 (s + 1)(s + 0.5)/((s + 1)^2 + 4): the same
  operators as tf2-tf2.yaml, so the same closed loop.
plant:
  class: L
  P: {zpk: {zeros: [-3], poles: [1, -2], gain: 1}}
  F: ["0"]
controller:
  zpk: {zeros: [-1, -0.5], poles: [[-1, 2]], gain: 4}
disturbances:
  u1: {bound: 0.3}
  u2: {bound: 0.2}
reference: {step: 1.5}
checks: [structure]
