nlverify: 1
name: bad
plant:
  states: {sin: 0, x2: 0}
  inputs: [u]
  outputs: {y: sin}
  dynamics: {sin: "x2", x2: "-sin - x2 + u"}
controller:
  gain: 1
