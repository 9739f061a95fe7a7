"""Re-run the counterexamples stored with a run and compare them with what was stored.

The spec is rebuilt from the exact text stored with the run (by content hash), with the
overrides the case was computed with; each stored batch of cases is re-run as
the same batch with the same options, so a deterministic engine reproduces the metrics
bit for bit.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from nlverify.app.stored import stored_system
from nlverify.errors import UsageError
from nlverify.evidence import CaseEvidence, KeptCase
from nlverify.falsify.search import replay_cases
from nlverify.store.db import Store


@dataclasses.dataclass(frozen=True)
class ReplayedCase:
    """One stored case: what was stored and what the re-run gave."""

    number: int
    target: str
    case: KeptCase
    stored: dict[str, Any]
    replayed: dict[str, Any]

    @property
    def exact(self) -> bool:
        # Every metric stored is reproduced; a case stored by an earlier version records
        # fewer of them (no window_error, left_domain) and is judged on those it has.
        return bool(self.stored) and all(
            key in self.replayed and self.replayed[key] == value
            for key, value in self.stored.items())

    def to_json(self) -> dict[str, Any]:
        return {"case": self.number, "target": self.target, "stage": self.case.stage,
                "family": self.case.family, "index": self.case.index,
                "kind": self.case.kind or None, "stored": self.stored,
                "replayed": self.replayed, "exact": self.exact}


@dataclasses.dataclass(frozen=True)
class Replay:
    """The outcome of ``nlverify replay``."""

    run_id: str
    spec_name: str
    cases: list[ReplayedCase]

    @property
    def exact(self) -> bool:
        return all(c.exact for c in self.cases)

    @property
    def exit_code(self) -> int:
        """0 when every case reproduced its stored metrics exactly, else 1."""
        return 0 if self.exact else 1

    def to_json(self) -> dict[str, Any]:
        return {"run_id": self.run_id, "spec": self.spec_name, "exact": self.exact,
                "cases": [c.to_json() for c in self.cases]}


def replay_run(db_path: str, run_id: str, case: int | None = None) -> Replay:
    """Replay case ``case`` (all cases when None) of a stored run's montecarlo results.

    Raises
    ------
    UsageError
        When the database or the run does not exist, the run has no stored cases, or
        ``case`` is out of range.
    """
    store = Store.open(db_path, readonly=True)  # also on a read-only mount
    try:
        run = store.run(run_id)
        if run is None:
            raise UsageError(f"no run '{run_id}' in {db_path} (give a run id, or a unique "
                             "prefix of one, as printed by `nlverify check`)")
        text = store.spec_text(run.spec_hash)
        stored = store.stored_cases(run.id, "montecarlo")
    finally:
        store.close()
    if not stored:
        raise UsageError(f"run {run.id} stored no montecarlo cases to replay")
    if case is not None and not 0 <= case < len(stored):
        raise UsageError(f"--case {case}: run {run.id} has cases 0 to {len(stored) - 1}")
    assert text is not None
    positions = sorted({s.position for s in stored if case is None or s.number == case})
    replayed: list[ReplayedCase] = []
    for position in positions:
        group = [s for s in stored if s.position == position]
        evidence = group[0].result.evidence
        assert isinstance(evidence, CaseEvidence)
        options, system = stored_system(run, text, evidence)
        metrics = replay_cases(system, options, [s.case for s in group])
        for item, again in zip(group, metrics, strict=True):
            if case is None or item.number == case:
                replayed.append(ReplayedCase(item.number, item.target, item.case,
                                             item.case.metrics.stored(), again))
    return Replay(run.id, run.spec_name, replayed)
