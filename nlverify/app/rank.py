"""Rank designs by the robustness their montecarlo sweeps find (e.g. the Appendix A schemes
by the largest θ̂ up to which each tracks)."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

from nlverify.app.check import check_spec
from nlverify.errors import UsageError
from nlverify.evidence import SweepEvidence
from nlverify.falsify.options import Sweep
from nlverify.pipeline import prepare
from nlverify.progress import Progress, no_progress


@dataclasses.dataclass(frozen=True)
class RankEntry:
    """One spec's sweep outcome: the last passing grid value and the first failing one."""

    spec: str
    file: str
    parameter: str
    passing: float | None  # the sweep's limit: the last value passing from the grid's start
    start: float  # the grid's first value (the nominal design)
    first_failing: float | None
    summary: str
    run_id: str | None

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def rank_specs(paths: Sequence[str], *, db_path: str, command: str,
               progress: Progress = no_progress, store_results: bool = True
               ) -> list[RankEntry]:
    """Run the montecarlo sweep of every spec (each stored as a run) and rank them.

    All specs must sweep the same parameter; the most robust design comes first: the one
    whose passing run reaches farthest from its grid's first value (the nominal design).

    Raises
    ------
    UsageError
        When a spec's montecarlo check has no sweep, or the specs sweep different
        parameters.
    """
    # Validate every spec and its sweep before running anything, so a bad argument writes
    # nothing.
    sweeps = {path: _sweep(path) for path in paths}
    parameters = {path: s.parameter for path, s in sweeps.items()}
    starts = {path: float(s.values[0]) for path, s in sweeps.items()}
    if len(set(parameters.values())) > 1:
        listed = ", ".join(sorted(set(parameters.values())))
        raise UsageError(f"the specs sweep different parameters ({listed}); rank compares "
                         "designs on one parameter")
    entries = []
    for i, path in enumerate(paths):
        progress(f"rank: {path}", i / len(paths))
        run = check_spec(path, db_path=db_path, command=command, only="montecarlo",
                         store_results=store_results)
        if run.store_error is not None:  # a ranking half stored would mislead: stop here
            raise run.store_error
        parameter = parameters[path]
        sweep = next(r for r in run.results if isinstance(r.evidence, SweepEvidence))
        evidence = sweep.evidence
        assert isinstance(evidence, SweepEvidence)
        entries.append(RankEntry(run.prepared.loaded.spec.name, path, parameter,
                                 evidence.passing, starts[path], evidence.first_failing,
                                 sweep.summary, run.run_id))

    def robustness(e: RankEntry) -> float:
        # how far from the nominal design the passing run reaches, along the grid
        return float("-inf") if e.passing is None else abs(e.passing - e.start)

    return sorted(entries, key=robustness, reverse=True)


def _sweep(path: str) -> Sweep:
    plan = prepare(path, only="montecarlo").plan
    sweep = getattr(plan[0].options, "sweep", None)
    if not isinstance(sweep, Sweep):
        raise UsageError(f"{path}: its montecarlo check has no sweep; add "
                         "'sweep: {parameter: NAME, values: [...]}' to rank it")
    return sweep
