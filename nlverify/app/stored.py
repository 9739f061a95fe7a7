"""A stored result's system, rebuilt: the one way replay, results and report get it."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from nlverify.evidence import CaseEvidence
    from nlverify.falsify.options import MonteCarloOptions
    from nlverify.model.system import System
    from nlverify.store.db import StoredRun


def stored_system(run: StoredRun, text: str, evidence: CaseEvidence
                  ) -> tuple[MonteCarloOptions, System]:
    """The options and the System that a stored montecarlo result was computed with: the
    run's stored spec text with the result's own overrides (a sweep point's value).

    Raises
    ------
    SpecError, UsageError, pydantic.ValidationError
        When the stored text or options no longer validate (a run of another version).
    """
    from nlverify.falsify.options import MonteCarloOptions
    from nlverify.units import built_system

    options = MonteCarloOptions.model_validate(evidence.options)
    _, system = built_system(text, f"<spec of run {run.id}>", tuple(evidence.overrides.items()))
    return options, system


def run_system(run: StoredRun, text: str) -> System:
    """The System of a run as it was checked: its stored spec text with the run's --set
    overrides.

    Raises
    ------
    SpecError, UsageError
        When the stored text or overrides no longer validate (a run of another version).
    """
    from nlverify.units import built_system

    _, system = built_system(text, f"<spec of run {run.id}>", tuple(run.overrides.items()))
    return system
