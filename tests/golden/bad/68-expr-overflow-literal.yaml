nlverify: 1
name: bad
plant:
  states: {x1: 0, x2: 0}
  inputs: [u]
  outputs: {y: x1}
  dynamics: {x1: "x2", x2: "1e999*x1 + u"}
controller:
  gain: 1
