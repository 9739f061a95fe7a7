kind: sampled
name: sampled-golden-ratio
spec: "nlverify: 1\nname: sampled-golden-ratio\nplant:\n  states: {x1: 0, x2: 0}\n  inputs: [u]\n  outputs:\
  \ {y: x1}\n  dynamics: {x1: \"x2 + (0.25)*x1**2\", x2: \"(1.0)*x1 + (0.75)*x2 + u\"}\ncontroller: {tf:\
  \ {num: [1.0, 1.0], den: [1.0, 1.0]}, sampling: {rate_hz: 2.0, method: euler}}\nreference: {step: 0}\n\
  checks: {lyapunov: {certificates: [linearization]}}\n"
truth:
  radius: 1.6194095039755494
  method: euler
  rate: 2.0
note: 'internal error (LinAlgError): two eigenvalues of the sampled loop with product 1 made A''PA - P
  = I singular in the instability proof and the Lyapunov equation; now the equation''s failure is a reason,
  and the instability proof tries sigma > 1 (A''PA - sigma^2 P > 0)'
