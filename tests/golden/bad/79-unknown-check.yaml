nlverify: 1
name: bad
plant:
  states: {x1: 0, x2: 0}
  inputs: [u]
  outputs: {y: x1}
  dynamics: {x1: "x2", x2: "-x1 - x2 + u"}
controller:
  gain: 1
checks: [structure, montecarl]
