nlverify: 1
name: bad
plant:
  states: {x1: 0, x2: 0}
  inputs: [u]
  functions:
    f0: "sin(s) + cos(s)"
    f1: "f0(f0(s) + 1) + f0(2*s)"
    f2: "f1(f1(s) + 1) + f1(2*s)"
    f3: "f2(f2(s) + 1) + f2(2*s)"
    f4: "f3(f3(s) + 1) + f3(2*s)"
  outputs: {y: x1}
  dynamics: {x1: "x2", x2: "-x1 - x2 + u"}
controller:
  gain: 1
