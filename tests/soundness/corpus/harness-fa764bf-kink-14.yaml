kind: kink
name: harness-fa764bf-kink-14
spec: "nlverify: 1\nname: harness-fa764bf-kink-14\nplant:\n  states: {x1: 0}\n  inputs: [u]\n  outputs:\
  \ {y: x1}\n  dynamics: {x1: \"(-3.0)*x1 + (-0.5)*min((0.5)*x1, (-0.5)*x1) + u\"}\ncontroller: {map:\
  \ \"0\"}\nchecks: {lyapunov: {certificates: [linearization]}}\n"
truth:
  states:
  - x1
  rhs:
  - (-3.0)*x1 + (-0.5)*Min((0.5)*x1, (-0.5)*x1)
  stable: true
  exponent: -29.179996687311398
  piece_abscissae:
  - -3.25
  - -2.75
note: 'found by the harness at fa764bf (before the class 1/2 fixes): lyapunov:linearization proved: from
  x0 = [1.0] V(t = 0.0201) = 0.895339 > V(0) e^(-2·3 t) = 0.886386'
