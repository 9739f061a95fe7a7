"""The ``montecarlo`` check: bounded-disturbance searches, thresholds and sweeps.

Verdicts: ``falsified`` with the worst cases stored (replayable with ``nlverify replay``);
``inconclusive`` when no case fails but some are undecided (still growing at the end of a
horizon that cannot show the growth sustained, or a simulation beyond a proved bound);
or ``no_counterexample`` with the number of trajectories N and the rule-of-three bound
3/N on the failure probability under the sampling distribution. For a stable LTI loop
the ℓ₁ bound on y and x decides boundedness, and the summary states it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np
from pydantic import BaseModel

from nlverify.checks.registry import RunContext, register
from nlverify.errors import UsageError
from nlverify.evidence import (
    BisectionEvidence,
    KeptCase,
    StiffnessEvidence,
    SweepEvidence,
    SweepPoint,
)
from nlverify.falsify.options import MonteCarloOptions
from nlverify.model.adaptive import AdaptiveLoop
from nlverify.model.stability import stability
from nlverify.model.system import System
from nlverify.progress import Progress, no_progress
from nlverify.verdicts import CheckResult, Verdict

# The search, the engine and the optimizer are imported by the functions that run them:
# validate and a check's planning import this module for its options and accepts() only.
if TYPE_CHECKING:
    from nlverify.falsify.search import Search
    from nlverify.falsify.stiffness import Stiffness

KIND_WORDS = {"domain": "domain exit"}  # a kept case's kind, where its name is not a noun


class MonteCarloCheck:
    name = "montecarlo"
    simulates = True  # its kernel can be compiled ahead (nlverify.sim.background)
    description = ("random and adversarial bounded disturbances (u2 always included): "
                   "escape, unbounded growth, tracking bounds; thresholds and sweeps")
    Options: type[BaseModel] = MonteCarloOptions

    def accepts(self, system: System, options: MonteCarloOptions) -> str | None:
        if options.bisect is not None and system.channel(options.bisect.channel) is None:
            names = ", ".join(c.name for c in system.channels)
            raise UsageError(f"montecarlo bisect: no disturbance channel "
                             f"'{options.bisect.channel}' (channels: {names})")
        sweep = options.sweep
        if sweep is not None and sweep.parameter != "rate_hz" and \
                sweep.parameter not in system.parameters:
            known = ", ".join(sorted(system.parameters)) or "none"
            raise UsageError(f"montecarlo sweep: no parameter '{sweep.parameter}' "
                             f"(parameters: {known}, or rate_hz for the controller's "
                             "sampling rate)")
        if options.adaptive is not None:  # no adaptive options: nothing to refuse
            from nlverify.falsify import adaptive

            adaptive.check_options(system, options.adaptive)
        return None

    def run(self, system: System, options: MonteCarloOptions, context: RunContext
            ) -> list[CheckResult]:
        from nlverify.falsify import adaptive
        from nlverify.falsify.simulate import Simulator
        from nlverify.falsify.stiffness import too_stiff

        seed = context.seed if options.seed is None else options.seed
        results: list[CheckResult] = []
        if options.sweep is None:
            results.append(loop_result("loop", system, options, seed, context.overrides,
                                       context.progress, context.index_range))
            if AdaptiveLoop.of(system) is not None:
                results.append(adaptive.adaptive_result("adaptive", system, options, seed,
                                                        context.rebuild, {}))
        else:
            results.extend(sweep_results(system, options, seed, context))
        if options.bisect is not None:
            stiff = too_stiff(Simulator(system, options))
            if stiff is not None:
                results.append(_stiff_result(f"bisect:{options.bisect.channel}", stiff))
            else:
                results.extend(bisect_results(system, options, context.overrides))
        return results


def loop_result(target: str, system: System, options: MonteCarloOptions, seed: int,
                overrides: Mapping[str, float | str], progress: Progress = no_progress,
                index_range: tuple[int, int] | None = None) -> CheckResult:
    """The search's result, or ``inconclusive`` when the loop is too stiff for the
    engine's step (its simulations would blow up numerically)."""
    from nlverify.falsify.search import run_search
    from nlverify.falsify.simulate import Simulator
    from nlverify.falsify.stiffness import too_stiff

    stiff = too_stiff(Simulator(system, options))
    if stiff is not None:
        return _stiff_result(target, stiff)
    return search_result(target, run_search(system, options, seed, overrides, progress,
                                            index_range), system)


def _stiff_result(target: str, stiff: Stiffness) -> CheckResult:
    return CheckResult("montecarlo", target, Verdict.INCONCLUSIVE, stiff.message(),
                       {"stiffness": stiff.ratio, "step": stiff.step,
                        "fastest_mode": abs(stiff.eigenvalue)},
                       StiffnessEvidence(eigenvalue=[stiff.eigenvalue.real,
                                                     stiff.eigenvalue.imag]))


def describe(case: KeptCase, system: System) -> str:
    """A case in words: its family, the constant values or bounds, d(0)."""
    loop = system.loop
    family = case.family
    params = case.disturbance.params
    parts = []
    constant = set(params) <= {"offset"} or family in ("constant", "vertex")
    offsets = np.asarray(params.get("offset", [0.0] * len(loop.w)), dtype=float).reshape(-1)
    free = [(s, v) for s, v, b in zip(loop.w, offsets, loop.w_bound, strict=True) if b > 0]
    if constant and free:
        parts.append("constant " + ", ".join(f"{s.name} = {v + 0.0:.6g}" for s, v in free))
    elif free:
        parts.append(f"{family} disturbance")
    for i, bound in zip(loop.generated_states, loop.generated_initial_bound, strict=True):
        if bound > 0:
            parts.append(f"{loop.states[i].name}(0) = {case.x0[i] + 0.0:.6g}")
    return ", ".join(parts) or "no disturbance"


def _where(search: Search) -> str:
    return ", ".join(f"{stage} {search.failures[stage]}/{n}"
                     for stage, n in search.tried.items())


def search_result(target: str, search: Search, system: System | None = None
                    ) -> CheckResult:
    """The CheckResult of a search (the worst kept case first in the evidence)."""
    n = search.samples
    failures = sum(search.failures.values())
    kept = search.kept
    worst = kept[0] if kept else None
    metrics: dict[str, float] = {"samples": n, "failures": failures}
    if worst is not None:
        metrics["worst_margin"] = 0.0 if math.isnan(worst.margin) else worst.margin
        if not math.isnan(worst.metrics.escape_time):
            metrics["worst_escape_time"] = worst.metrics.escape_time
        if math.isfinite(worst.metrics.final_error):
            metrics["worst_final_error"] = abs(worst.metrics.final_error)
        if math.isfinite(worst.metrics.window_error):
            metrics["worst_window_error"] = worst.metrics.window_error
    evidence = search.evidence()
    bound = search.linear_bound
    proved = ("" if bound is None else
              f"; bounded for every admitted disturbance: {bound.describe()}")
    if bound is not None:
        metrics |= {"l1_bound_y": bound.y, "l1_bound_x": bound.x}
    if search.falsified and worst is not None:
        kinds = {k: sum(1 for c in kept if c.kind == k)
                 for k in ("escape", "domain", "unbounded", "tracking")}
        for kind, count in kinds.items():
            metrics[f"kept_{kind}"] = count
        what = describe(worst, system) if system is not None else worst.family
        # every case run is counted: failing, undecided (growth not shown sustained) or
        # bounded, so that the counts add up to what was run
        undecided = sum(search.undecided.values())
        rest = (f", {undecided} undecided, {n - failures - undecided} bounded" if undecided
                else "")
        return CheckResult("montecarlo", target, Verdict.FALSIFIED,
                           # "draw", not "case": case numbers are replay --case's
                           f"{KIND_WORDS.get(worst.kind, worst.kind)} under {what} "
                           f"(the first stored case, {worst.stage} draw "
                           f"#{worst.index}): {worst.reason}; {failures} of {n} cases "
                           f"fail{rest} ({_where(search)}){proved}", metrics, evidence)
    if search.inconclusive and worst is not None:
        undecided = sum(search.undecided.values())
        metrics["undecided"] = undecided
        what = describe(worst, system) if system is not None else worst.family
        where = ", ".join(f"{stage} {search.undecided.get(stage, 0)}/{count}"
                          for stage, count in search.tried.items())
        return CheckResult("montecarlo", target, Verdict.INCONCLUSIVE,
                           f"undecided under {what} (the first stored case, {worst.stage} "
                           f"draw #{worst.index}): {worst.reason}; {undecided} of {n} cases "
                           f"undecided ({where}), none fails", metrics, evidence)
    metrics["failure_bound"] = failure_bound(n)
    if system is not None and not search.channels:
        return CheckResult("montecarlo", target, Verdict.NO_COUNTEREXAMPLE,
                           "no disturbance is admitted (every channel absent): the nominal "
                           f"trajectory passes{proved}", metrics, evidence)
    return CheckResult("montecarlo", target, Verdict.NO_COUNTEREXAMPLE,
                       f"no counterexample in {n} trajectories ({_where(search)}): failure "
                       f"probability < {failure_bound(n):.2g} under the sampling distribution "
                       f"(95%, about 3/N){proved}", metrics, evidence)


def failure_bound(n: int) -> float:
    """The 95% upper confidence bound on a failure probability after ``n`` clean samples.

    The exact one-sided bound 1 - 0.05^(1/n) (Clopper-Pearson with no failures), which
    the rule of three 3/n approximates for large n; for small n it stays below 1.
    """
    return 1.0 - 0.05 ** (1.0 / n)


def sweep_results(system: System, options: MonteCarloOptions, seed: int,
                  context: RunContext) -> list[CheckResult]:
    """One search per grid value of the swept parameter, then the largest passing one."""
    from nlverify.falsify import adaptive
    from nlverify.falsify.sweep import sweep_outcome

    sweep = options.sweep
    assert sweep is not None
    rate = sweep.parameter == "rate_hz"
    if not rate and context.rebuild is None:
        raise UsageError("montecarlo sweep: needs the spec to rebuild the system per value")
    point_options = options.model_copy(update={"sweep": None, "bisect": None} | (
        {"samples": sweep.samples} if sweep.samples else {}))
    results, passed = [], []
    adaptive_points: list[CheckResult] = []
    for i, value in enumerate(sweep.values):
        context.progress(f"montecarlo sweep: {sweep.parameter} = {value:g}",
                         i / len(sweep.values))
        if rate:  # the sampling rate is a simulation setting, carried by the options
            point, overrides = system, dict(context.overrides)
            options_here = point_options.model_copy(update={"rate_hz": value})
        else:
            assert context.rebuild is not None
            overrides = {**context.overrides, sweep.parameter: value}
            point, options_here = context.rebuild({sweep.parameter: value}), point_options
        result = with_exact_poles(loop_result(
            f"{sweep.parameter}={value:g}", point, options_here, seed, overrides
        ).with_metrics(**{sweep.parameter: value}), point, options_here)
        results.append(result)
        passed.append(result.verdict.passed)
        if AdaptiveLoop.of(point) is not None:  # the transient's cost per point (γ, θ)
            adaptive_points.append(adaptive.adaptive_result(
                f"adaptive:{sweep.parameter}={value:g}", point, options_here, seed,
                context.rebuild, {} if rate else {sweep.parameter: value}))
    outcome = sweep_outcome(sweep.values, passed)
    metrics: dict[str, float] = {"points": len(sweep.values), "passing": sum(passed)}
    if outcome.limit is not None:
        metrics["limit"] = outcome.limit
    if outcome.first_failing is not None:
        metrics["first_failing"] = outcome.first_failing
    table = [SweepPoint(value=v, verdict=str(r.verdict), summary=r.summary)
             for v, r in zip(sweep.values, results, strict=True)]
    name, start = sweep.parameter, sweep.values[0]
    held = (f"fails already at {name} = {start:g}, the grid's first value" if
            outcome.limit is None else "passes on the whole grid" if
            outcome.first_failing is None else
            f"holds from {name} = {start:g} to {outcome.limit:g}, first failure at "
            f"{outcome.first_failing:g}")
    summary = (f"{held}; passing set {outcome.passing_text()} on the grid "
               f"{', '.join(f'{v:g}' for v in sweep.values)} (in this order)")
    verdicts = {r.verdict for r in results}
    verdict = (Verdict.FALSIFIED if Verdict.FALSIFIED in verdicts else
               Verdict.INCONCLUSIVE if Verdict.INCONCLUSIVE in verdicts else
               Verdict.NO_COUNTEREXAMPLE)
    results.append(CheckResult("montecarlo", f"sweep:{sweep.parameter}", verdict, summary,
                               metrics, SweepEvidence(
                                   parameter=sweep.parameter, points=table,
                                   passing=outcome.limit, first_failing=outcome.first_failing,
                                   downward=sweep.values[0] > sweep.values[-1],
                                   intervals=[list(i) for i in outcome.intervals])))
    return results + adaptive_points


def with_exact_poles(result: CheckResult, system: System, options: MonteCarloOptions
                     ) -> CheckResult:
    """A sweep point of a sampled LTI loop with its exact discrete poles: the spectral
    radius |z|max as a metric, and ``falsified`` where the exact Schur test (the
    structure check's) says not stable, |z| >= 1, whatever the finite search saw."""
    from nlverify.analysis.sampled_loop import sampled_loop_or_error
    from nlverify.falsify.simulate import Simulator

    sampling = Simulator(system, options).sampling
    if sampling is None:
        return result
    loop = sampled_loop_or_error(system, *sampling)
    if loop.matrix is None:  # not linear time-invariant: the search alone decides
        return result
    poles = stability(loop.matrix, "discrete")
    result = result.with_metrics(spectral_radius=poles.abscissa)
    if poles.stable or result.verdict == Verdict.FALSIFIED:
        return result
    rate, method = sampling
    return result.replace(verdict=Verdict.FALSIFIED, summary=(
        f"not stable at {rate:g} Hz ({method}): the exact discrete poles reach |z| = "
        f"{poles.abscissa:.6g} (Schur test on the loop's one-step map: |z| >= 1 is not "
        f"stable); the search alone: {result.summary}"))


def bisect_results(system: System, options: MonteCarloOptions,
                   overrides: Mapping[str, float | str]) -> list[CheckResult]:
    """One result per sign: the smallest falsifying amplitude, with its case stored."""
    from nlverify.falsify.bisect import bisect
    from nlverify.falsify.search import confirm
    from nlverify.falsify.simulate import Simulator

    assert options.bisect is not None
    sim = Simulator(system, options)
    found = system.channel(options.bisect.channel)
    what = "initial value" if found is not None and found.generated else "constant bias"
    results = []
    for answer in bisect(sim, options.bisect):
        target = f"bisect:{answer['channel']}{answer['sign']}"
        tol = answer["tolerance"]
        evidence = BisectionEvidence(bisect={k: v for k, v in answer.items() if k != "case"},
                                     options=options.model_dump(mode="json"),
                                     overrides=dict(overrides),
                                     settings=sim.settings_json())
        if answer["threshold"] is None:
            results.append(CheckResult(
                "montecarlo", target, Verdict.NO_COUNTEREXAMPLE,
                f"no {what} of {answer['channel']} up to {answer['passing_up_to']:g} "
                "falsifies", {"max_amplitude": answer["max_amplitude"], "tolerance": tol},
                evidence))
            continue
        evidence = evidence.model_copy(update={"cases": confirm(
            sim, [answer["case"] | {"reason": answer["reason"]}])})
        results.append(CheckResult(
            "montecarlo", target, Verdict.FALSIFIED,
            f"smallest falsifying {what} {answer['channel']} = {answer['threshold']:.4g} "
            f"(to {tol:g}; {answer['passing']:.4g} passes): {answer['reason']}",
            {"threshold": answer["threshold"], "passing": answer["passing"],
             "tolerance": tol}, evidence))
    return results


register(MonteCarloCheck())
