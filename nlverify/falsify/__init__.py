"""Falsification: Monte Carlo and adversarial disturbance campaigns, thresholds, sweeps."""
