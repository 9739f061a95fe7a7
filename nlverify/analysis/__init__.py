"""Analyses behind the checks: incremental stability of maps, unimodularity, theory verdicts."""
