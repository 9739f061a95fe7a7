nlverify: 1
campaign: benchmark
title: "Scaling benchmark: the 400 Hz RK4 model follower over theta_hat in [1, 3]"
description: >
  The Appendix C sampled model follower (the loop `nlverify bench` simulates: 400 Hz,
  one RK4 controller step per sample, 10 plant substeps) as 9 work units, one per
  theta_hat on the grid 1, 1.25, ..., 3, each the nominal step response plus 8 random
  bounded-disturbance trajectories. Each unit builds and compiles its own model, so the
  units are independent and of similar size: the campaign measures units per second of
  an executor (README: the scaling figure).
seed: 0
specs:
  - path: ../specs/appendixC-discrete-model-follower.yaml
    checks: [montecarlo]
    options:
      montecarlo: {samples: 8, families: [zero, constant, sinusoid], adversarial: false,
                   tracking: {final: 0.05}, extend: 2}
    grid: {axes: {theta_hat: {start: 1.0, stop: 3.0, step: 0.25}}}
    # the spec admits no disturbance: every family is the nominal loop, which tracks
    expect: {montecarlo: no_counterexample}
