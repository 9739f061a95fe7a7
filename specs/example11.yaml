nlverify: 1
name: example11
title: "Undoing F = (.)^2 with C_P = 1 fails under a constant sensor bias"
source: "Appendix B, Example 11 (and Fact 12, Theorem 13)"
description: >
  The plant y' = y^2 + u is L(I, 1/s, (.)^2). The undo design C = C_P M + F with C_P = 1
  gives y' = -y in the nominal loop, but F = (.)^2 is not incrementally stable, and a
  constant sensor bias u2 <= -0.5 makes the loop diverge.
plant:
  class: L
  output: [y]
  M: identity
  P: {tf: {num: [1], den: [1, 0]}}
  F: ["y**2"]
controller:
  undo:
    C_P: {gain: 1}
disturbances:
  u1: {bound: 1.0}
  u2: {bound: 1.0}
checks: [structure, incremental]
expect: {incremental: falsified}
