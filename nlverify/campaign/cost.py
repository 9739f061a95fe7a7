"""The order in which a campaign hands out its units: longest first.

Workers take the next unit as they finish one, so the campaign ends when its last units
end; starting the longest ones first leaves the short ones to fill the gaps (the
longest-processing-time rule: within 4/3 of the best schedule). How long a unit takes is
what the store recorded for the same unit key in an earlier campaign (keys are
deterministic: the spec's content, the scenario, the check and its options), when the
store has every unit to run; otherwise the plan's estimate, the simulated work of its
montecarlo search (trajectories × horizon × states × sweep points; a check that does not
simulate counts as none).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from nlverify.campaign.plan import PlannedUnit
    from nlverify.spec.load import LoadedSpec


def declared_states(spec: LoadedSpec) -> int:
    """The states the spec declares (plant and controller; a plant given as a transfer
    function or a file declares none here), at least 1: known before anything is built."""
    parts = (spec.spec.plant, spec.spec.controller)
    return max(1, sum(len(getattr(part, "states", None) or {}) for part in parts))


def estimated_cost(check: str, options: Mapping[str, Any], states: int) -> float:
    """The simulated work of one unit: trajectories × horizon × states × sweep points."""
    if check != "montecarlo":
        return 0.0
    samples = options.get("samples", 0)
    horizon = options.get("horizon", 0.0)
    sweep = options.get("sweep")
    points = len(sweep.get("values") or ()) if isinstance(sweep, Mapping) else 0
    return float(samples) * float(horizon) * max(states, 1) * max(points, 1)


def longest_first(units: Sequence[PlannedUnit], recorded: Mapping[str, float]
                  ) -> list[PlannedUnit]:
    """The units, longest first: by ``recorded`` seconds (unit key to seconds) when it
    has every unit, else by the plan's estimate; ties keep the plan's order."""
    if all(u.key in recorded for u in units):
        return sorted(units, key=lambda u: -recorded[u.key])
    return sorted(units, key=lambda u: -u.cost)


__all__ = ["declared_states", "estimated_cost", "longest_first"]
