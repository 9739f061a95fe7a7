kind: kink
name: harness-fa764bf-kink-6
spec: "nlverify: 1\nname: harness-fa764bf-kink-6\nplant:\n  states: {x1: 0, x2: 0, x3: 0}\n  inputs: [u]\n\
  \  outputs: {y: x1}\n  dynamics: {x1: \"(-2.0)*x1 + (1.25)*x2 + (2.5)*x3 + (-0.5)*min((-0.25)*x1 + (2.75)*x2\
  \ + (2.0)*x3, (2.25)*x1 + (-3.0)*x2 + (2.0)*x3) + u\", x2: \"(-2.5)*x1 + (-3.0)*x2 + (-2.0)*x3 + (-2.75)*min((-0.25)*x1\
  \ + (2.75)*x2 + (2.0)*x3, (2.25)*x1 + (-3.0)*x2 + (2.0)*x3)\", x3: \"(2.0)*x1 + (1.5)*x2 + (0.5)*x3\
  \ + (0.75)*min((-0.25)*x1 + (2.75)*x2 + (2.0)*x3, (2.25)*x1 + (-3.0)*x2 + (2.0)*x3)\"}\ncontroller:\
  \ {map: \"0\"}\nchecks: {lyapunov: {certificates: [linearization]}}\n"
truth:
  states:
  - x1
  - x2
  - x3
  rhs:
  - (-2.0)*x1 + (1.25)*x2 + (2.5)*x3 + (-0.5)*Min((-0.25)*x1 + (2.75)*x2 + (2.0)*x3, (2.25)*x1 + (-3.0)*x2
    + (2.0)*x3)
  - (-2.5)*x1 + (-3.0)*x2 + (-2.0)*x3 + (-2.75)*Min((-0.25)*x1 + (2.75)*x2 + (2.0)*x3, (2.25)*x1 + (-3.0)*x2
    + (2.0)*x3)
  - (2.0)*x1 + (1.5)*x2 + (0.5)*x3 + (0.75)*Min((-0.25)*x1 + (2.75)*x2 + (2.0)*x3, (2.25)*x1 + (-3.0)*x2
    + (2.0)*x3)
  stable: false
  exponent: 8.055649842266169
  piece_abscissae:
  - 0.420660072
  - 3.532566147
note: 'found by the harness at fa764bf (before the class 1/2 fixes): lyapunov:linearization proved: proved
  stable, but a solution grows (exponent 8.06); piece abscissae [0.420660072, 3.532566147]'
