kind: polytope
name: harness-fa764bf-polytope-83
spec: "nlverify: 1\nname: harness-fa764bf-polytope-83\nparameters: {p: -0.5, q: 0.0}\nplant:\n  states:\
  \ {x1: 0, x2: 0}\n  inputs: [u]\n  outputs: {y: x1}\n  dynamics: {x1: \"(-1.0 + (-2.0)*q**2)*x1 + (-2.5)*x2\
  \ + u\", x2: \"(0.25 + (2.0)*(p**3 - p))*x1 + (-3.0)*x2\"}\ncontroller: {map: \"0\"}\nchecks: {lyapunov:\
  \ {certificates: [polytope], polytope: {parameters: {p: [-1.5, 0.5], q: [-1.0, 1.0]}}}}\n"
truth:
  states:
  - x1
  - x2
  rhs:
  - (-1.0 + (-2.0)*q**2)*x1 + (-2.5)*x2
  - (0.25 + (2.0)*(p**3 - p))*x1 + (-3.0)*x2
  box:
    p:
    - -1.5
    - 0.5
    q:
    - -1.0
    - 1.0
  per_axis: 9
note: 'found by the harness at fa764bf (before the class 1/2 fixes): lyapunov:polytope proved: at {''p'':
  -1.5, ''q'': -0.75} the Jacobian has the eigenvalue real part 0.427718 >= 0'
