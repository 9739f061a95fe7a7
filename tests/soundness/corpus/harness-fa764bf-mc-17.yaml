kind: montecarlo
name: harness-fa764bf-mc-17
spec: "nlverify: 1\nname: harness-fa764bf-mc-17\nplant:\n  states: {x1: 0, x2: 0}\n  inputs: [u]\n  outputs:\
  \ {y: x1}\n  dynamics: {x1: \"-0.01*x1 + x2\", x2: \"-0.5*x2 + u\"}\ncontroller: {map: \"-0.0005*y\"\
  }\ndisturbances: {u1: {bound: 1.0}}\nchecks: {structure: {}, montecarlo: {samples: 6, horizon: 20, families:\
  \ [constant, vertex], adversarial: true, optimizer_iterations: 0, candidates: 4, keep_cases: 1, state_bound:\
  \ 50.0}}\n"
truth:
  A:
  - - -0.01
    - 1.0
  - - -0.0005
    - -0.5
  poles:
  - - -0.011022542024882953
    - 0.0
  - - -0.49897745797511706
    - 0.0
note: 'found by the harness at fa764bf (class 4): montecarlo:loop falsified: falsified (unbounded), but
  the LTI loop''s poles [-0.011023+0.j -0.498977+0.j] are all stable: every solution under bounded inputs
  is bounded'
