"""Judge a campaign's cases on their stored results: expected verdicts and thresholds.

A case passes when every expected verdict holds, every threshold holds on every result it
names, every result without an expectation passed (proved or no_counterexample; unless
the entry says ``unexpected: report``) and no unit raised. Cases are judged on what the
store holds, so a resumed campaign is judged exactly like an uninterrupted one.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

from nlverify.campaign.model import Threshold
from nlverify.campaign.plan import Case
from nlverify.falsify.sweep import sweep_outcome
from nlverify.verdicts import CheckResult, Expectation, Outcome, judge


@dataclasses.dataclass(frozen=True)
class ThresholdCheck:
    """A threshold on the results it names: the failing (target, value) pairs, if any."""

    threshold: Threshold
    matched: int  # results of that check (and target) carrying the metric
    failing: tuple[tuple[str, float], ...]

    @property
    def held(self) -> bool:
        return self.matched > 0 and not self.failing

    def describe(self) -> str:
        if self.matched == 0:
            return f"{self.threshold.text}: no result carries this metric"
        if self.failing:
            shown = ", ".join(f"{t} = {v:.6g}" for t, v in self.failing[:3])
            return f"{self.threshold.text} does not hold: {shown}"
        return f"{self.threshold.text} holds"


@dataclasses.dataclass(frozen=True)
class CaseOutcome:
    """A case's stored results and how they measure up."""

    case: Case
    results: tuple[CheckResult, ...]
    result_runs: tuple[str, ...]  # the run each result is stored in
    outcome: Outcome  # of the expected verdicts and the results without expectations
    expectations: tuple[Expectation, ...]
    thresholds: tuple[ThresholdCheck, ...]
    errors: tuple[str, ...]  # units that raised
    skipped: tuple[str, ...]  # checks that do not apply to the design, with the reason
    seconds: float

    @property
    def run_ids(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(self.result_runs))

    @property
    def status(self) -> str:
        """passed | failed | error (a unit raised)."""
        if self.errors:
            return "error"
        ok = self.outcome is Outcome.PASSED and all(t.held for t in self.thresholds)
        return "passed" if ok else "failed"

    def problems(self) -> list[str]:
        """Each expectation that did not hold, in words."""
        out = [f"{e.key}: expected {e.expected}, got {e.actual or 'no result'}"
               for e in self.expectations if not e.met]
        out += [t.describe() for t in self.thresholds if not t.held]
        if self.outcome is not Outcome.PASSED and not out:
            out += [f"{r.check}:{r.target}: {r.verdict} with no expectation stated"
                    for r in self.results
                    if r.counts and not r.verdict.passed and not _covered(self, r)]
        return out + [f"error: {e}" for e in self.errors]

    def to_json(self) -> dict[str, Any]:
        return {"case": self.case.id, "spec": self.case.spec_name,
                "file": self.case.spec_file, "scenario": dict(self.case.scenario),
                "status": self.status, "problems": self.problems(),
                "runs": list(self.run_ids), "skipped": list(self.skipped),
                "seconds": self.seconds,
                "expectations": [e.to_json() for e in self.expectations],
                "thresholds": [{"threshold": t.threshold.text, "held": t.held,
                                "detail": t.describe()} for t in self.thresholds],
                "results": [r.to_json() for r in self.results]}


def _covered(outcome: CaseOutcome, result: CheckResult) -> bool:
    return any(e.key in (result.check, f"{result.check}:{result.target}")
               for e in outcome.expectations)


def judge_case(case: Case, runs: Sequence[tuple[str, Sequence[CheckResult]]],
               errors: Sequence[str], skipped: Sequence[str], seconds: float) -> CaseOutcome:
    """Judge a case on the stored results of its units, ``(run id, results)`` in check
    order, the errors of the units that raised and the checks skipped."""
    results = [r for _, rs in runs for r in rs]
    outcome, expectations = judge(results, dict(case.expect))
    if not case.judge_unexpected:  # only the stated expectations count
        met = all(e.met for e in expectations)
        outcome = Outcome.PASSED if met else Outcome.FAILED
    checks = tuple(_threshold(t, results) for t in case.thresholds)
    return CaseOutcome(case, tuple(results), tuple(run for run, rs in runs for _ in rs),
                       outcome, tuple(expectations), checks, tuple(errors), tuple(skipped),
                       seconds)


def _threshold(threshold: Threshold, results: Sequence[CheckResult]) -> ThresholdCheck:
    matched, failing = 0, []
    for r in results:
        if r.check != threshold.check or (threshold.target not in (None, r.target)):
            continue
        value = r.metrics.get(threshold.metric)
        if value is None:
            continue
        matched += 1
        if math.isnan(value) or not threshold.holds(value):
            failing.append((r.target, float(value)))
    return ThresholdCheck(threshold, matched, tuple(failing))


@dataclasses.dataclass(frozen=True)
class Limit:
    """Along a one-axis grid, in the grid's written order (from the nominal design away):
    the last value of the passing run from the first grid value, the first failing one
    (the limit of a design, e.g. in θ̂) and every passing interval in words."""

    spec: str
    axis: str
    passing_up_to: float | None
    first_failing: float | None
    passing: str
    points: int

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def limits(outcomes: Sequence[CaseOutcome], min_points: int = 3) -> list[Limit]:
    """The limit of every (entry, spec) whose grid has one numeric axis of at least
    ``min_points`` values (fewer are design switches such as beta 1 / 2, not a sweep); a
    point passes when every result of its case passed (proved or no_counterexample)."""
    groups: dict[tuple[int, str, str], list[tuple[float, bool]]] = {}
    for o in outcomes:
        scenario = o.case.scenario
        if len(scenario) != 1 or not isinstance(scenario[0][1], (int, float)) \
                or isinstance(scenario[0][1], bool):
            continue
        axis, value = scenario[0]
        passed = not o.errors and all(r.verdict.passed for r in o.results if r.counts)
        groups.setdefault((o.case.entry, o.case.spec_name, axis), []).append(
            (float(value), passed))
    out = []
    for (_, spec, axis), points in groups.items():
        if len(points) < min_points:
            continue
        found = sweep_outcome([v for v, _ in points], [p for _, p in points])
        out.append(Limit(spec, axis, found.limit, found.first_failing, found.passing_text(),
                         len(points)))
    return out


def summary(outcomes: Sequence[CaseOutcome]) -> Mapping[str, int]:
    counts = {"cases": len(outcomes), "passed": 0, "failed": 0, "error": 0}
    for o in outcomes:
        counts[o.status] += 1
    return counts
