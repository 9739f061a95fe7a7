"""The soundness harness of issue 19: truth oracles (oracles.py), hypothesis draws
(draws.py), cases, runs and judges (cases.py), and the regression corpus (corpus/*.yaml,
one Case each: the spec, its independently computed truth, and what was found)."""
