nlverify: 1
campaign: appendixA-sensitivity
title: "Appendix A: the four certainty-equivalence schemes over theta_hat in [1, 4.5]"
description: >
  Each scheme's nominal loop (unit step from rest, no disturbance) at every theta_hat of
  the grid 1, 1.05, ..., 4.5 (71 points, 284 units); a point passes when the loop stays
  bounded with |y(20) - 1| < 0.05. The limits table shows how far each scheme tracks from
  theta_hat = 1 up, which ranks them (the report: state-x feedback lost by 1.005, the
  model follower tracking up to 3). Only points known independently are expectations;
  the others are reported (unexpected: report).
seed: 0
specs:
  - path: ../specs/appendixA-[!a]*.yaml  # the four schemes (not the adaptive designs)
    checks: [montecarlo]
    options: {montecarlo: {sweep: null}}
    grid: {axes: {theta_hat: {start: 1.0, stop: 4.5, step: 0.05}}}
    unexpected: report
    expect: {}
    scenarios:
      # theta_hat = theta: every scheme is the linear loop 1/s^3 with C(s)
      - when: {theta_hat: 1.0}
        expect: {montecarlo: no_counterexample}
      # the values below: scipy solve_ivp (LSODA, rtol 1e-9) of each built loop, as noted
      # in the specs; "lost" = escape or |y(20) - 1| >= 0.05
      - {spec: appendixA-state-x, when: {theta_hat: 1.05}, expect: {montecarlo: falsified}}
      - {spec: appendixA-observer-x, when: {theta_hat: 1.1},
         expect: {montecarlo: no_counterexample}}
      - {spec: appendixA-observer-x, when: {theta_hat: 1.5}, expect: {montecarlo: falsified}}
      - {spec: appendixA-observer-xi, when: {theta_hat: 1.25},
         expect: {montecarlo: no_counterexample}}
      - {spec: appendixA-observer-xi, when: {theta_hat: 1.5}, expect: {montecarlo: falsified}}
      - {spec: appendixA-model-follower, when: {theta_hat: 2.0},
         expect: {montecarlo: no_counterexample}}
      - {spec: appendixA-model-follower, when: {theta_hat: 3.0},
         expect: {montecarlo: no_counterexample}}
