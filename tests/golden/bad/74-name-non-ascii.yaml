nlverify: 1
name: bad
plant:
  states: {x₁: 0, x2: 0}
  inputs: [u]
  outputs: {y: x₁}
  dynamics: {x₁: "x2", x2: "-x₁ - x2 + u"}
controller:
  gain: 1
