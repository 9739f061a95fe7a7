nlverify: 1
name: audit-m-newton-montecarlo
title: "An M solved numerically at every step of a default montecarlo campaign"
description: >
  M(y) = y + y^5/5 + sin(y)/2 is strictly increasing (M' = 1 + y^4 + cos(y)/2 >= 1/2)
  and onto, but has no closed-form inverse: every step of every trajectory solves
  M(y) = C x_p by the damped Newton. P = 1/(s + 1), F(y) = -sin(y), u = 2 (r - y_hat) + u1
  with a unit step r = 0.5; the default montecarlo campaign (200 trajectories, box
  vertices, optimizer).
plant:
  class: L
  M: {map: ["y + y**5/5 + sin(y)/2"]}
  P: {tf: {num: [1], den: [1, 1]}}
  F: ["-sin(y)"]
controller: {gain: 2}
reference: {step: 0.5}
disturbances:
  u1: {bound: 0.2}
  u2: {bound: 0.1}
checks: [montecarlo]
