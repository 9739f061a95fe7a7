kind: states_box
name: issue19-statesbox-sin
spec: "nlverify: 1\nname: issue19-statesbox-sin\nplant:\n  states: {x1: 0, x2: 0}\n  inputs: [u]\n  outputs:\
  \ {y: x1}\n  dynamics: {x1: \"-x1 + (2.0)*sin(x2) + u\", x2: \"(-1.0)*x2 + (0.5)*x1\"}\ncontroller:\
  \ {map: \"0\"}\nchecks: {lyapunov: {certificates: [polytope], polytope: {states: {x1: [-2.0, 2.0], x2:\
  \ [-2.0, 2.0]}}}}\n"
truth:
  states:
  - x1
  - x2
  rhs:
  - -x1 + (2.0)*sin(x2)
  - (-1.0)*x2 + (0.5)*x1
  box:
    x1:
    - -2.0
    - 2.0
    x2:
    - -2.0
    - 2.0
  per_axis: 9
note: 'issue 19 class 2: a states box over a sin Jacobian crashed with an internal PolynomialError (exit
  4)'
