kind: map
name: issue19-map-rational-100000
spec: "nlverify: 1\nname: issue19-map-rational-100000\nplant:\n  class: L\n  output: [y]\n  M: identity\n\
  \  P: {tf: {num: [1], den: [1, 1]}}\n  F: [\"100000*y/(1 + y**2/100)\"]\ncontroller: {undo: {C_P: {gain:\
  \ 1}}}\ndisturbances: {u1: {bound: 0.5}, u2: {bound: 0.5}}\nchecks: {incremental: {maps: [F]}}\n"
truth:
  F: 100000*y/(1 + y**2/100)
  family: rational
  stable: true
  lipschitz: 100000.0
  spread: 1000000.0
  growth_order: null
note: 'issue 19 class 3: globally Lipschitz with sup |F''| = 100000; was called ''grows like R^1'' from
  a table stopping at R = 1e4'
