kind: design
name: issue19-design-square-1.5
spec: "nlverify: 1\nname: issue19-design-square-1.5\nplant:\n  states: {y: 0}\n  outputs: {y: y}\n  dynamics:\
  \ {y: \"y**2 + (((1.5) + d1)**2)*u\"}\ncontroller: {map: \"0\"}\ndisturbances: {d1: {bound: 2.0}}\n\
  reference: {step: 1.0}\n"
truth:
  states:
  - y
  beta: ((1.5) + d1)**2
  beta_disturbance: d1
  box:
  - -2.0
  - 2.0
note: 'issue 19 class 5: beta = (1.5 + d)^2 vanishes at d = -1.5 inside |d| <= 2.0; the interval square
  from the endpoints gave a positive lower bound ''(proved)'''
