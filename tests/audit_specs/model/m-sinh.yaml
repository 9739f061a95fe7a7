nlverify: 1
name: audit-m-sinh
title: "M = sinh: a unimodular output map whose inverse Newton cannot reach from y = z"
description: >
  M(y) = (exp(y) - exp(-y))/2 = sinh(y), a bijection of the reals with the stable inverse
  asinh; sympy finds no unique closed form, so M^-1 is solved numerically. P = 1/(s + 1),
  F(y) = -tanh(y), u = 2 (r - y_hat) + u1 with r = 0.
plant:
  class: L
  M: {map: ["(exp(y) - exp(-y))/2"]}
  P: {tf: {num: [1], den: [1, 1]}}
  F: ["-tanh(y)"]
controller: {gain: 2}
disturbances:
  u1: {bound: 0.2}
  u2: {bound: 0.1}
checks: [structure]
