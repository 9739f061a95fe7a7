nlverify: 1
campaign: report-catalog
title: "Every catalog spec with the verdict the report's analysis gives it (CI gate)"
description: >
  The specs of ../specs/ with their expected verdicts: the spec's own `expect:` unless an
  entry states its own, and per scenario where a grid varies a design parameter. Sample
  counts are small so that the whole campaign runs in about a minute on two cores; CI
  runs it on every change (.github/workflows/campaign.yml) and fails when a design's
  verdict changes.
seed: 0
junit: campaign-junit.xml
specs:
  # Example 11: F = (.)^2 is not incrementally stable; a constant sensor bias u2 <= -0.5
  # makes the undo design diverge (by hand: y' = -(1 + 2b) y - b(1 + b)).
  - path: ../specs/example11.yaml
    options: {montecarlo: {samples: 40}}
  # Example 14: the cubic C_P dominates; bounded for every bounded u1, u2.
  - path: ../specs/example14.yaml
    options: {montecarlo: {samples: 200}}
  - path: ../specs/example15.yaml
  # Section 2.6.3 Example 2: beta = 1 escapes for d(0) > 1.6194 (scipy LSODA, rtol 1e-10);
  # beta = 2 stays bounded for every |d(0)| <= 10.
  - path: ../specs/example2-observer-cubic.yaml
    checks: [structure, montecarlo]
    options: {montecarlo: {samples: 30}}
    grid: {axes: {beta: [1.0, 2.0]}}
    expect: {}
    scenarios:
      - when: {beta: 1.0}
        expect: {montecarlo: falsified, "montecarlo:bisect:u2+": falsified}
        metrics: ["montecarlo:bisect:u2+.threshold <= 1.64",
                  "montecarlo:bisect:u2+.passing >= 1.60"]
      - when: {beta: 2.0}
        expect: {montecarlo: no_counterexample}
  # Section 2.3.3: delta = 1 tracks for every admissible d1, d2; delta = 0 grows without
  # bound for a constant d1 > 1/2 (y' = (2 d1 - 1) y + ... is linear: no finite escape).
  - path: ../specs/sec233-nonlinear-damping.yaml
    checks: [structure, montecarlo]
    options: {montecarlo: {samples: 30}}
    grid: {axes: {delta: [1.0, 0.0]}}
    expect: {}
    scenarios:
      - when: {delta: 1.0}
        expect: {montecarlo: no_counterexample}
        metrics: ["montecarlo:loop.worst_final_error < 0.05"]
      - when: {delta: 0.0}
        expect: {"montecarlo:loop": falsified, "montecarlo:bisect:d1+": falsified}
        metrics: ["montecarlo:bisect:d1+.threshold <= 0.51",
                  "montecarlo:bisect:d1+.passing >= 0.49"]
  # the Lyapunov certificates of those two designs as written (beta = 1, delta = 1),
  # with the specs' own expectations
  - path: ../specs/example2-observer-cubic.yaml
    checks: [lyapunov]
  - path: ../specs/sec233-nonlinear-damping.yaml
    checks: [lyapunov]
  # Section 2.6.1 Example 1: the output-tracking law leaves unbounded zero dynamics; the
  # integrator-augmented design tracks with bounded states.
  - path: ../specs/example1-nmp.yaml
    options: {montecarlo: {samples: 20}}
    grid: {axes: {augmented: [0.0, 1.0]}}
    expect: {}
    scenarios:
      - when: {augmented: 0.0}
        expect: {montecarlo: falsified}
      - when: {augmented: 1.0}
        expect: {montecarlo: no_counterexample}
  # Appendix A: the four certainty-equivalence schemes, each with its own theta_hat sweep
  # (the spec's grid); appendixA-sensitivity.yaml runs the fine grid.
  - path: ../specs/appendixA-[!a]*.yaml
  # The two adaptive runs of Section 3.3.1: bounded, with a transient beyond
  # adaptive.peak_ratio against the frozen design (falsified, expected). The tanh run over
  # [0, 3] of its 10 s (cheaper): its peak |y - r| there is already 10 times the frozen
  # design's (limit 2); not the rational one, whose peak comes later (at 3 s it is 1.1
  # times). The full horizons and their metrics are tests/test_catalog_golden.py's.
  - path: ../specs/appendixA-adaptive-rational.yaml
  - path: ../specs/appendixA-adaptive-tanh.yaml
    options: {montecarlo: {horizon: 3}}
  - path: ../specs/appendixC-discrete-model-follower.yaml
  # Appendix C testbed (Figure 14): the harmonics of y with the model follower and its
  # 7-harmonic identifier against follower = 0, continuous (still falling at 8 s:
  # inconclusive) and at 400 Hz RK4 (steady, at least 7 dB at every harmonic). The
  # continuous run's harmonics, the campaign's most expensive unit, are judged with their
  # numbers by tests/test_catalog_golden.py; here only its structure.
  - path: ../specs/appendixC-testbed.yaml
    checks: [structure]
    expect: {structure: proved}
  - path: ../specs/appendixC-testbed-400hz.yaml
  # Section 2.4.1: the lambda program on consistent data (proved) and on data no plant
  # in the uncertainty set explains (falsified at the first checkpoint)
  - path: ../specs/sec241-lambda*.yaml
