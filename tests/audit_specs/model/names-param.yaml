nlverify: 1
name: audit-names-param
title: "Parameters named z and xp1 next to an M solved numerically"
description: >
  M(y) = y + z tanh(y) with the parameter z = 0.5 (no inverse given, so M^-1 is solved
  numerically: its argument must not be the parameter z), P = 1/(s + 1), F(y) = xp1 y with
  the parameter xp1 = 2 (not P's realization state), u = -3 (y + u2) + u1.
parameters: {z: 0.5, xp1: 2.0}
plant:
  class: L
  M: {map: ["y + z*tanh(y)"]}
  P: {tf: {num: [1], den: [1, 1]}}
  F: ["xp1*y"]
controller: {gain: 3}
disturbances: {u1: {bound: 0.2}, u2: {bound: 0.1}}
checks: [structure]
