kind: map
name: issue19-map-rational-30000
spec: "nlverify: 1\nname: issue19-map-rational-30000\nplant:\n  class: L\n  output: [y]\n  M: identity\n\
  \  P: {tf: {num: [1], den: [1, 1]}}\n  F: [\"30000*y/(1 + y**2)\"]\ncontroller: {undo: {C_P: {gain:\
  \ 1}}}\ndisturbances: {u1: {bound: 0.5}, u2: {bound: 0.5}}\nchecks: {incremental: {maps: [F]}}\n"
truth:
  F: 30000*y/(1 + y**2)
  family: rational
  stable: true
  lipschitz: 30000.0
  spread: 30000.0
  growth_order: null
note: 'issue 19 class 3: globally Lipschitz with sup |F''| = 30000; was called ''grows like R^1'' from
  a table stopping at R = 1e4'
