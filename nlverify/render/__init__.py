"""Rendering for the terminal (rich): with the CLI (nlverify/cli/) the only part that
knows rich and click.

One module per job, each importable as ``render.<module>``: :mod:`~nlverify.render.base`
(consoles, JSON, errors, cells, plain tables), :mod:`~nlverify.render.runs` (verdict tables
and what follows a check run), :mod:`~nlverify.render.store` (stored runs, queries,
replays, reports), :mod:`~nlverify.render.progress` (progress bars and lines),
:mod:`~nlverify.render.specs` (validate, the catalog, designs written),
:mod:`~nlverify.render.simulate` (simulate, bench), :mod:`~nlverify.render.linear` (linear)
and :mod:`~nlverify.render.campaign`.
"""

from nlverify.render import base, campaign, linear, progress, runs, simulate, specs, store

__all__ = ["base", "campaign", "linear", "progress", "runs", "simulate", "specs",
           "store"]
