kind: map
name: harness-fa764bf-map-slow-0
spec: "nlverify: 1\nname: harness-fa764bf-map-slow-0\nplant:\n  class: L\n  output: [y]\n  M: identity\n\
  \  P: {tf: {num: [1], den: [1, 1]}}\n  F: [\"y**3/(10000**2 + y**2)\"]\ncontroller: {undo: {C_P: {gain:\
  \ 1}}}\ndisturbances: {u1: {bound: 0.5}, u2: {bound: 0.5}}\nchecks: {incremental: {maps: [F], samples:\
  \ 200, refine: 2}}\n"
truth:
  F: y**3/(10000**2 + y**2)
  family: slow
  stable: true
  lipschitz: 1.125
  spread: inf
  growth_order: null
note: 'found by the harness at fa764bf (class 3): F = y**3/(10000**2 + y**2) is globally Lipschitz (sup
  |F''| = 1.125, exact), but grows like a higher power up to |y| ~ 1e4, where the growth table stops;
  it was falsified as ''not incrementally stable: grows like R^p'''
