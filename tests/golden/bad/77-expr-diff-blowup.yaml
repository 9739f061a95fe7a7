nlverify: 1
name: bad
plant:
  states: {x1: 0, x2: 0}
  inputs: [u]
  outputs: {y: x1}
  dynamics: {x1: "x2", x2: "diff(tanh(tanh(tanh(tanh(x1)))), x1, 8) + u"}
controller:
  gain: 1
