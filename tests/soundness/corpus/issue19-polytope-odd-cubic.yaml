kind: polytope
name: issue19-polytope-odd-cubic
spec: "nlverify: 1\nname: issue19-polytope-odd-cubic\nparameters: {p: 0.0}\nplant:\n  states: {x1: 0,\
  \ x2: 0}\n  inputs: [u]\n  outputs: {y: x1}\n  dynamics: {x1: \"(-1 + (4.0)*(p**3 - p))*x1 + (0.5)*x2\
  \ + u\", x2: \"(-2.0)*x2\"}\ncontroller: {map: \"0\"}\nchecks: {lyapunov: {certificates: [polytope],\
  \ polytope: {parameters: {p: [-1.0, 1.0]}}}}\n"
truth:
  states:
  - x1
  - x2
  rhs:
  - (-1 + (4.0)*(p**3 - p))*x1 + (0.5)*x2
  - (-2.0)*x2
  box:
    p:
    - -1.0
    - 1.0
  per_axis: 9
note: 'issue 19 class 2: a11 = -1 + 4(p^3 - p) is -1 at p = -1, 0, 1 (midpoint = vertex average) but 0.54
  at p = -1/sqrt(3)'
