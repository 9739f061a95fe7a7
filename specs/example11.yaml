nlverify: 1
name: example11
title: "Undoing F = (.)^2 with C_P = 1 fails under a constant sensor bias"
source: "Appendix B, Example 11 (and Fact 12, Theorem 13)"
description: >
  The plant y' = y^2 + u is L(I, 1/s, (.)^2). The undo design C = C_P M + F with C_P = 1
  gives y' = -y in the nominal loop, but F = (.)^2 is not incrementally stable, and a
  constant sensor bias u2 <= -0.5 makes the loop diverge.
# expected (docs/catalog.md):
#   incremental: falsified (F = (.)^2, growth order 1); theory: Lemma 10 does not apply
#   montecarlo:  falsified, the counterexample stored. By hand, for a constant bias
#     u2 = b and u1 = 0: y' = -(y + b) + y^2 - (y + b)^2 = -(1 + 2 b) y - b (1 + b),
#     linear in y: unbounded exactly when b <= -0.5 (exponential growth for b < -0.5,
#     linear drift y' = 1/4 at b = -0.5), not a finite escape.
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
#   lyapunov: the nominal equilibrium is locally stable (linearization proved), but no
#     certificate of ultimate boundedness exists (the SOS programs are infeasible), nor a
#     robust region (u2 = -0.5 drifts y at 1/4 from everywhere): not proved, and the
#     montecarlo counterexample shows why.
checks: [structure, incremental, lyapunov, montecarlo]
expect: {incremental: falsified, montecarlo: falsified, "lyapunov:linearization": proved,
         "lyapunov:ultimate_bound": inconclusive, "lyapunov:robust_region": inconclusive}
