nlverify: 1
name: bad
plant:
  class: L
  output: [y]
  M: {map: ["y + tanh(y)"], inverse: ["z", "z"]}
  P: {tf: {num: [1], den: [1, 0]}}
  F: ["y**2"]
controller:
  undo:
    C_P: {gain: 1}
