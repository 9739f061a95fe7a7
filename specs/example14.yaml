nlverify: 1
name: example14
title: "Undoing F = (.)^2 with the nonlinear C_P = I + (.)^3 is stable"
source: "Appendix B, Example 14 (proof of the claim in the Appendix)"
description: >
  The plant of Example 11, y' = y^2 + u = L(I, 1/s, (.)^2), with the undo design
  C = C_P M + F and the nonlinear C_P = I + (.)^3, so that u = u1 - C(u2 + y) gives
  y' = u1 + y^2 - (y + u2) - (y + u2)^2 - (y + u2)^3. F is still not incrementally
  stable (Theorem 13 does not cover this design), yet the cubic term dominates: with
  V = y^2, V' < 0 for |y| large enough, for every bounded u1, u2.
# expected (docs/catalog.md):
#   incremental: falsified   (F = (.)^2 is not incrementally stable, growth order 1)
#   lyapunov:    proved      (V = y^2 certifies ultimate boundedness for |u1|, |u2| <= 1)
#   montecarlo:  no_counterexample (bounded for bounded u1, u2 -- including sensor bias)
plant:
  class: L
  output: [y]
  M: identity
  P: {tf: {num: [1], den: [1, 0]}}          # 1/s
  F: ["y**2"]
controller:
  undo:
    C_P: {map: ["e + e**3"]}                # C_P = I + (.)^3 acting on e = M r - M y_hat
disturbances:
  u1: {bound: 1.0}
  u2: {bound: 1.0}
checks:
  structure:
  incremental:
  montecarlo: {samples: 1000, optimizer_iterations: 4}
  lyapunov:               # V = y^2: ultimate bound |y| <= 2.5222 (true worst case 2.5214)
expect: {lyapunov: proved, "lyapunov:ultimate_bound": proved, montecarlo: no_counterexample, incremental: falsified, "incremental:F": falsified, "incremental:theory": inconclusive}
