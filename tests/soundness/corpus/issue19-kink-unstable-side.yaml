kind: kink
name: issue19-kink-unstable-side
spec: "nlverify: 1\nname: issue19-kink-unstable-side\nplant:\n  states: {x1: 0}\n  inputs: [u]\n  outputs:\
  \ {y: x1}\n  dynamics: {x1: \"max(x1, -3*x1) + u\"}\ncontroller: {map: \"0\"}\nchecks: {lyapunov: {certificates:\
  \ [linearization]}}\n"
truth:
  states:
  - x1
  rhs:
  - Max(x1, -3*x1)
  stable: false
  exponent: inf
  piece_abscissae: []
note: 'issue 19 class 1: x'' = x for x > 0, x'' = -3x for x < 0; the average slope -1 was proved stable'
