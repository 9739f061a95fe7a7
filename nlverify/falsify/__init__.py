"""Falsification: Monte Carlo and adversarial disturbance searches, thresholds, sweeps."""
