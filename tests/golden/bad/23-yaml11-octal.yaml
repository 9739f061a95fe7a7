nlverify: 1
name: bad
plant:
  class: L
  output: [y]
  P: {tf: {num: [1], den: [1, 0]}}
  F: ["y**2"]
controller:
  undo:
    C_P: {gain: 1}
disturbances:
  u1: {bound: 1.0}
  u2: {bound: 010}
