"""Batch campaigns: specs × scenario grids as work units, run, stored and judged."""
