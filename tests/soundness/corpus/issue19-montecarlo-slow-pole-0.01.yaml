kind: montecarlo
name: issue19-montecarlo-slow-pole-0.01
spec: "nlverify: 1\nname: issue19-montecarlo-slow-pole-0.01\nplant:\n  states: {x1: 0}\n  inputs: [u]\n\
  \  outputs: {y: x1}\n  dynamics: {x1: \"-0.01*x1 + u\"}\ncontroller: {map: \"0\"}\ndisturbances: {u1:\
  \ {bound: 1.0}}\nchecks: {structure: {}, montecarlo: {samples: 6, horizon: 20, families: [constant,\
  \ vertex], adversarial: true, optimizer_iterations: 0, candidates: 4, keep_cases: 1, state_bound: 50.0}}\n"
truth:
  A:
  - - -0.01
  poles:
  - - -0.01
    - 0.0
note: 'issue 19 class 4: x'' = -0.01 x + u1 is stable (pole -0.01); montecarlo called its slow transient
  unbounded (''growing exponentially''), with a state_bound of 50 below the steady state 1/s (seen at
  fa764bf)'
