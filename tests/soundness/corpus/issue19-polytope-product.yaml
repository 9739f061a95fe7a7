kind: polytope
name: issue19-polytope-product
spec: "nlverify: 1\nname: issue19-polytope-product\nparameters: {p: 0.0, q: 0.0}\nplant:\n  states: {x1:\
  \ 0, x2: 0}\n  inputs: [u]\n  outputs: {y: x1}\n  dynamics: {x1: \"(-1 + (2.0)*p*q)*x1 + x2 + u\", x2:\
  \ \"(-1.0)*x2\"}\ncontroller: {map: \"0\"}\nchecks: {lyapunov: {certificates: [polytope], polytope:\
  \ {parameters: {p: [-1.0, 1.0], q: [-1.0, 1.0]}}}}\n"
truth:
  states:
  - x1
  - x2
  rhs:
  - (-1 + (2.0)*p*q)*x1 + x2
  - (-1.0)*x2
  box:
    p:
    - -1.0
    - 1.0
    q:
    - -1.0
    - 1.0
  per_axis: 9
note: 'issue 19 class 2: two parameters, a11 = -1 + 2pq reaches +1 at the vertices p = q = ±1'
