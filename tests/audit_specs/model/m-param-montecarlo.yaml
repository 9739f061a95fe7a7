nlverify: 1
name: audit-m-param-montecarlo
title: "A parameter inside an M solved numerically, through the montecarlo check"
description: >
  M(y) = y + a tanh(y), a = 0.5, no closed-form inverse: the Newton solve must receive a,
  and the loop Jacobian (equilibria, stiffness) must differentiate M^-1 (implicitly).
parameters: {a: 0.5}
plant:
  class: L
  M: {map: ["y + a*tanh(y)"]}
  P: {tf: {num: [1], den: [1, 1]}}
  F: ["2*y"]
controller: {gain: 3}
disturbances: {u1: {bound: 0.2}, u2: {bound: 0.1}}
checks:
  montecarlo: {samples: 2, families: [constant], adversarial: false, horizon: 0.5, extend: 1.5}
