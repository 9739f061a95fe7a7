nlverify: 1
name: example15
title: "A bounded f whose L-form F is not incrementally stable; linear x feedback is stable"
source: "Appendix B, Example 15"
description: >
  x1' = x2 + f(x1), x2' = x3, x3' = u, y = x (all three states measured), f = tanh
  (bounded and incrementally stable). As an L(M, P, F) plant: P = (sI - A)^-1 B, the chain
  of three integrators with C = I, M = Phi(x) = (x1, x2 + f(x1), x3 + f'(x1)(x2 + f(x1))),
  and F(x) = f''(x1)(x2 + f(x1))^2 + f'(x1)(x3 + f'(x1)(x2 + f(x1))), the xi3' term. F is
  not incrementally stable (f'' does not vanish), so Lemma 10 does not apply to undo
  designs; but the linear state feedback u = -K x, K = (64, 48, 12) (the chain's poles at
  -4, -4, -4) is stable: the loop is linear Hurwitz plus the bounded term tanh(x1), and
  with tanh(x1) replaced by c x1 its characteristic polynomial
  s^3 + (12 - c) s^2 + (48 - 12 c) s + 64 - 48 c is Hurwitz for every slope c in [0, 1].
# expected (docs/catalog.md):
#   incremental: falsified for F (grows like f''(x1) x2^2); M = Phi is unimodular (the
#                report's claim) but not incrementally stable either (f'(x1) x2 term);
#                f = tanh itself is incrementally stable (proved)
#   montecarlo:  no_counterexample (the linear controller in x coordinates is stable)
plant:
  class: L
  output: [x1, x2, x3]
  M:
    map:
      - "x1"
      - "x2 + f(x1)"
      - "x3 + diff(f(x1), x1)*(x2 + f(x1))"
  P:
    ss:
      A: [[0, 1, 0], [0, 0, 1], [0, 0, 0]]
      B: [[0], [0], [1]]
      C: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
  F:
    - >-
      diff(f(x1), x1, 2)*(x2 + f(x1))**2
      + diff(f(x1), x1)*(x3 + diff(f(x1), x1)*(x2 + f(x1)))
  functions: {f: "tanh(s)"}
controller:
  # u = K e with e = r - y_hat = -(x1, x2, x3) - u2 (r = 0): linear state feedback in x
  gain: [[64, 48, 12]]
disturbances:
  u1: {bound: 0.5}
  u2: {bound: [0.1, 0.1, 0.1]}
checks: [structure, incremental]
expect: {incremental: falsified, "incremental:F": falsified, "incremental:M": falsified,
         "incremental:f": proved,
         "incremental:unimodular(M)": proved}
