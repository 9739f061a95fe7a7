"""Work units: one check of one spec text under given overrides, runnable in any process.

A unit carries everything it needs (the spec text, not a path), so a worker on another
machine computes exactly what the planning process described; ``run_unit`` is pure given
the unit and keeps the Systems it built for the units that follow in the same process.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from nlverify.verdicts import CheckResult

if TYPE_CHECKING:
    from nlverify.model.system import System


@dataclasses.dataclass(frozen=True)
class WorkUnit:
    """One check of one spec text with its resolved options and seed."""

    spec_text: str
    spec_hash: str
    spec_file: str
    overrides: tuple[tuple[str, str | float], ...]  # --set, in order
    check: str  # one check name
    options: Mapping[str, Any]  # resolved options (JSON-able)
    seed: int
    index_range: tuple[int, int] | None = None  # a chunk of random samples; None: all

    @property
    def key(self) -> str:
        """Deterministic: the spec hash, overrides, check and range."""
        data = [self.spec_hash, [list(o) for o in self.overrides], self.check,
                None if self.index_range is None else list(self.index_range)]
        return hashlib.sha256(json.dumps(data).encode()).hexdigest()[:16]


# Systems built in this process, by (spec hash, overrides): a worker that runs many units
# of one spec builds and compiles its model once.
_SYSTEMS: dict[tuple[str, tuple[tuple[str, float], ...]], System] = {}


def _system(unit: WorkUnit, extra: Mapping[str, float] | None = None) -> System:
    from nlverify.model.build import build_system
    from nlverify.spec.load import load_spec_text

    overrides = {name: float(value) for name, value in unit.overrides} | dict(extra or {})
    key = (unit.spec_hash, tuple(overrides.items()))
    if key not in _SYSTEMS:
        _SYSTEMS[key] = build_system(load_spec_text(unit.spec_text, unit.spec_file), overrides)
    return _SYSTEMS[key]


def run_unit(unit: WorkUnit) -> list[CheckResult]:
    """Run the unit's check; its results (empty when the check does not apply)."""
    from nlverify.checks.registry import RunContext
    from nlverify.pipeline import plan_checks
    from nlverify.spec.load import load_spec_text

    loaded = load_spec_text(unit.spec_text, unit.spec_file)
    (planned,) = plan_checks(loaded, only=unit.check, only_options=unit.options)
    system = _system(unit)
    if not planned.check.applies(system):
        return []
    context = RunContext(seed=unit.seed,
                         overrides={name: float(value) for name, value in unit.overrides},
                         rebuild=lambda extra: _system(unit, extra))
    return planned.check.run(system, planned.options, context)
