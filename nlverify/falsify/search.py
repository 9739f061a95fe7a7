"""One bounded-disturbance search on one System: random stage, box vertices, optimizer.

The cases kept (the worst, failing ones first) are re-simulated together as one batch
whose metrics are stored; ``nlverify replay`` re-runs exactly that batch, which is what
makes "reproduces its stored metrics exactly" hold bit for bit.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from typing import Any

import numpy as np

from nlverify.evidence import KeptCase, SearchEvidence, json_number
from nlverify.falsify import adversarial
from nlverify.falsify.cases import (
    CaseBatch,
    family_settings,
    from_records,
    random_cases,
    vertex_cases,
)
from nlverify.falsify.classify import KINDS, Classified, LinearBound, classify, linear_bound
from nlverify.falsify.options import MonteCarloOptions
from nlverify.falsify.simulate import Simulator
from nlverify.model.system import System
from nlverify.progress import Progress, no_progress

CRITERION = (
    "bounded: for a continuous LTI loop with poles proved stable, every case, by the l1 "
    "bound on y and x (a simulation beyond it is undecided: the engine's step); domain: a "
    "state becomes non-finite because an expression leaves its domain (sqrt or "
    "log of a negative number, a division through zero), at the time and in the "
    "expression stated; escape: |x| reaches the state bound B (within T, or within the "
    "extended runs) and then "
    "grows faster than exponentially (B to B^1.5 in under a quarter of the time from B^0.5 "
    "to B); unbounded: reaches B without that, or in runs extended to E/4, E/2 and E "
    "sup|x| grows by the growth ratio from [0, E/2] to [0, E] (for a constant disturbance "
    "sup|x| itself, at any amplitude; for a time-varying one 1 + sup|x|) and the growth is "
    "sustained: the exponential rates of sup|x| (or of the distance to an unstable "
    "equilibrium it keeps leaving) over [E/4, E/2] and [E/2, E] agree within 25% of the "
    "later one, or its exponents of t do; E = max(extend*T, "
    "time_constants/a), a the smallest |Re lambda| of the loop's Jacobian at its nominal "
    "equilibrium and of the controller, at most horizon_budget*T (a loop with kinks: "
    "4*extend*T); unless (constant "
    "disturbance) it settles on an equilibrium with Hurwitz Jacobian (within "
    "equilibrium_tolerance*(1 + |x*|) at E, or its distance shrinking from E/2 to E at "
    "half the linearization's slowest rate a or faster, or halving); undecided: growth by "
    "the growth ratio that is not sustained, or on a horizon the budget cut short of "
    "time_constants/a (still growing at T = E); tracking: sup|r - y| over the "
    "final window (settings.tracking_window) or after the transient over its bound")


@dataclasses.dataclass(frozen=True)
class Search:
    """What a search tried and the cases it keeps (records with their metrics)."""

    tried: dict[str, int]  # cases per stage
    failures: dict[str, int]  # failing cases per stage
    families: dict[str, int]  # random cases per family
    kept: list[KeptCase]  # worst first
    settings: dict[str, Any]
    optimizer: dict[str, float]
    options: dict[str, Any]
    overrides: dict[str, float | str]
    channels: list[str]
    index_range: tuple[int, int] | None = None
    undecided: dict[str, int] = dataclasses.field(default_factory=dict)  # per stage
    linear_bound: LinearBound | None = None  # the l1 bound that decided boundedness

    @property
    def inconclusive(self) -> bool:
        """No counterexample, but some case neither bounded nor failing."""
        return not self.falsified and any(self.undecided.values())

    @property
    def samples(self) -> int:
        return sum(self.tried.values())

    @property
    def falsified(self) -> bool:
        return any(self.failures.values())

    def evidence(self) -> SearchEvidence:
        return SearchEvidence(tried=self.tried, failures=self.failures, families=self.families,
                              cases=self.kept, settings=self.settings,
                              optimizer=self.optimizer, options=self.options,
                              overrides=self.overrides, channels=self.channels,
                              criterion=CRITERION,
                              index_range=None if self.index_range is None
                              else list(self.index_range))


def driven_channels(system: System) -> list[str]:
    """The channels the search drives: every free or generated one not absent (u2
    included whenever the spec allows it, Fact 12)."""
    return [c.name for c in system.channels if not c.absent]


def run_search(system: System, options: MonteCarloOptions, seed: int,
               overrides: Mapping[str, float | str] | None = None,
               progress: Progress = no_progress,
               index_range: tuple[int, int] | None = None) -> Search:
    """Random stage, then (``options.adversarial``) vertices and the optimizer.

    ``index_range`` (start, stop): only the random cases with index in [start, stop), and
    the adversarial stages only in the chunk that starts at 0, so that chunks of one
    search together try exactly what the whole search tries.
    """
    sim = Simulator(system, options)
    loop = system.loop
    progress("montecarlo: random stage", 0.0)
    stages: list[Classified] = []
    families = family_settings(options.families, options.family_options, sim.rate_hz,
                               options.horizon)
    random = random_cases(loop, options.families, options.samples, seed, options.horizon,
                          families)
    if index_range is not None:
        start, stop = index_range
        random = random.select(np.flatnonzero((random.index >= start)
                                               & (random.index < stop)))
    within = dataclasses.replace(sim, progress=lambda message, fraction: progress(
        f"montecarlo: random stage, {message}", 0.4 * fraction))
    stages.append(classify(sim, random, within.run(random)))
    optimizer: dict[str, float] = {}
    if options.adversarial and (index_range is None or index_range[0] == 0):
        progress("montecarlo: box vertices", 0.4)
        vertices = vertex_cases(loop)
        stages.append(classify(sim, vertices, sim.run(vertices)))
        progress("montecarlo: optimizer", 0.5)
        sinusoid = family_settings(["sinusoid"], options.family_options, sim.rate_hz,
                                   options.horizon)["sinusoid"]
        searching = dataclasses.replace(sim, progress=lambda message, fraction: progress(
            f"montecarlo: optimizer, {message}", 0.5 + 0.45 * fraction))
        best, optimizer = adversarial.optimize(searching, seed, sinusoid)
        if len(best):
            stages.append(classify(sim, best, sim.run(best)))
    progress("montecarlo: confirming the kept cases", 0.95)
    kept = _keep(sim, stages, options.keep_cases)
    return Search(
        tried={c.cases.stage: len(c.cases) for c in stages},
        failures={c.cases.stage: int(c.failed.sum()) for c in stages},
        families=_random_families(options),
        kept=kept, settings=sim.settings_json() | {"family_options": families},
        optimizer=optimizer,
        options=options.model_dump(mode="json"), overrides=dict(overrides or {}),
        index_range=index_range,
        channels=driven_channels(system),
        undecided={c.cases.stage: int(c.undecided.sum()) for c in stages},
        linear_bound=linear_bound(sim))


def _random_families(options: MonteCarloOptions) -> dict[str, int]:
    counts = np.full(len(options.families), options.samples // len(options.families))
    counts[: options.samples % len(options.families)] += 1
    return {f: int(c) for f, c in zip(options.families, counts, strict=True) if c}


def _keep(sim: Simulator, stages: list[Classified], limit: int) -> list[KeptCase]:
    """The worst cases over all stages (failing first), re-simulated as one batch."""
    scored = []
    for judged in stages:
        escape = np.nan_to_num(judged.outcomes.escape_time, nan=np.inf)
        growth = np.nan_to_num(judged.growth_rate, nan=0.0)
        for k in judged.order()[:limit]:
            rank = KINDS.index(judged.kind[k])
            # the order of Classified.order across stages: escapes and domain exits
            # earliest first, unbounded fastest growth first (not by margin: a huge
            # tracking error at T of a case that diverges only later must not hide a
            # faster divergence)
            first = (escape[k] if rank <= KINDS.index("domain") else -growth[k]
                     if judged.kind[k] == "unbounded" else 0.0)
            scored.append((rank, first, -judged.margin[k], judged, int(k)))
    scored.sort(key=lambda item: item[:3])
    failing = [s for s in scored if s[0] < KINDS.index("bounded")]
    records: list[dict[str, Any]] = []
    seen: set[str] = set()
    for _, _, _, judged, k in failing or scored:
        record = judged.record(k)
        # The same signal and initial state drawn twice (a random corner of the box that
        # the vertex stage also tries) is one counterexample, kept once.
        same = json.dumps([record["disturbance"]["params"], record["x0"]], sort_keys=True)
        if same in seen:
            continue
        seen.add(same)
        records.append(record | {
            "reason": judged.reason[k],
            "growth_rate": _num(judged.growth_rate[k]), "margin": _num(judged.margin[k])})
        if len(records) == limit:
            break
    return confirm(sim, records)


def confirm(sim: Simulator, records: list[dict[str, Any]]) -> list[KeptCase]:
    """The cases of the records (as the search wrote them), re-simulated as one batch,
    with those metrics: what is stored, and what ``replay`` reproduces."""
    cases = [KeptCase.model_validate(r) for r in records]
    if not cases:
        return []
    metrics = replay_cases(sim.system, sim.options, cases)
    return [KeptCase.model_validate(c.record() | {"metrics": m})
            for c, m in zip(cases, metrics, strict=True)]


def replay_cases(system: System, options: MonteCarloOptions, cases: list[KeptCase]
                 ) -> list[dict[str, float | str | None]]:
    """Re-run the stored batch of kept cases; the metrics of each, as stored.

    Cases judged on an extended run carry its ``horizon`` and are re-run to it, as one
    batch per horizon (in the order of the cases), so that their metrics show the
    escape time the verdict rests on.
    """
    sim = Simulator(system, options)
    metrics: list[dict[str, float | str | None]] = [{} for _ in cases]
    horizons = [c.horizon for c in cases]
    for horizon in dict.fromkeys(horizons):
        rows = [k for k, h in enumerate(horizons) if h == horizon]
        out = sim.run(from_records([cases[k].record() for k in rows], len(system.loop.w)),
                      None if horizon is None else float(horizon))
        for j, k in enumerate(rows):
            metrics[k] = {key: _num(v) for key, v in out.row(j).items()}
    return metrics


def _num(value: float) -> float | str | None:
    """JSON-safe, as every stored metric: NaN (no escape) is null, ±inf is "inf"/"-inf"."""
    return json_number(float(value))


__all__ = ["Search", "CRITERION", "CaseBatch", "driven_channels", "replay_cases",
           "run_search"]
