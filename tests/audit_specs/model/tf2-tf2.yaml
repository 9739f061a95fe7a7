nlverify: 1
name: audit-tf2-tf2
title: "Second-order unstable tf plant with a second-order biproper tf controller"
description: >
  P(s) = (s + 3)/(s^2 + s - 2) (poles 1, -2) as an L(I, P, 0) plant, C(s) =
  (4 s^2 + 6 s + 2)/(s^2 + 2 s + 5) on e = r - y_hat, u = C e + u1.
  Closed-loop characteristic polynomial den_P den_C + num_P num_C.
plant:
  class: L
  P: {tf: {num: [1, 3], den: [1, 1, -2]}}
  F: ["0"]
controller:
  tf: {num: [4, 6, 2], den: [1, 2, 5]}
disturbances:
  u1: {bound: 0.3}
  u2: {bound: 0.2}
reference: {step: 1.5}
checks: [structure]
