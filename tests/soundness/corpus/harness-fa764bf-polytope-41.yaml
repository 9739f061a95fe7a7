kind: polytope
name: harness-fa764bf-polytope-41
spec: "nlverify: 1\nname: harness-fa764bf-polytope-41\nparameters: {p: 0.0, q: -1.0}\nplant:\n  states:\
  \ {x1: 0, x2: 0}\n  inputs: [u]\n  outputs: {y: x1}\n  dynamics: {x1: \"(-2.0 + (-4.0)*q**2 + (1.0)*p**2)*x1\
  \ + (2.75)*x2 + u\", x2: \"(-2.25 + (-4.0)*p**2)*x1 + (-2.0)*x2\"}\ncontroller: {map: \"0\"}\nchecks:\
  \ {lyapunov: {certificates: [polytope], polytope: {parameters: {p: [-1.5, 1.5], q: [-1.5, -0.5]}}}}\n"
truth:
  states:
  - x1
  - x2
  rhs:
  - (-2.0 + (-4.0)*q**2 + (1.0)*p**2)*x1 + (2.75)*x2
  - (-2.25 + (-4.0)*p**2)*x1 + (-2.0)*x2
  box:
    p:
    - -1.5
    - 1.5
    q:
    - -1.5
    - -0.5
  per_axis: 9
note: 'found by the harness at fa764bf (before the class 1/2 fixes): lyapunov:polytope proved: at {''p'':
  -1.125, ''q'': -1.5} J''P + PJ + 2·1.363·P has the eigenvalue 0.000604749 > 0: V does not decrease at
  the claimed rate'
