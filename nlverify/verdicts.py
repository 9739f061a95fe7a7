"""The one vocabulary of outcomes, and the results that carry their evidence."""

from __future__ import annotations

import dataclasses
import enum
import math
from typing import Any


class Verdict(enum.StrEnum):
    """What a check concluded (docs/verdicts.md §1)."""

    PROVED = "proved"  # a certificate, re-verified numerically
    FALSIFIED = "falsified"  # a stored, replayable counterexample
    NO_COUNTEREXAMPLE = "no_counterexample"  # N samples found nothing (bound 3/N)
    INCONCLUSIVE = "inconclusive"  # with the reason

    @property
    def passed(self) -> bool:
        return self in (Verdict.PROVED, Verdict.NO_COUNTEREXAMPLE)


def json_number(value: Any) -> Any:
    """A number as stored and printed: NaN is null, ±inf is "inf"/"-inf" (JSON has neither)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None if math.isnan(value) else ("inf" if value > 0 else "-inf")
    return value


@dataclasses.dataclass
class CheckResult:
    """One check's outcome on one target, with the evidence behind it.

    ``metrics`` are numbers (shown in ``--json`` and stored), ``evidence`` is any JSON-able
    structure (witnesses, counterexamples, solver statuses).
    """

    check: str
    target: str
    verdict: Verdict
    summary: str
    metrics: dict[str, float] = dataclasses.field(default_factory=dict)
    evidence: dict[str, Any] = dataclasses.field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "check": self.check,
            "target": self.target,
            "verdict": str(self.verdict),
            "summary": self.summary,
            "metrics": {k: json_number(float(v)) for k, v in self.metrics.items()},
        }
        return out


class Outcome(enum.IntEnum):
    """Exit codes, the same for every command (docs/verdicts.md §4)."""

    PASSED = 0
    FAILED = 1
    USER_ERROR = 2
    INCONCLUSIVE = 3
    RUNTIME_ERROR = 4
    INTERRUPTED = 130

    @property
    def word(self) -> str:
        return {0: "passed", 1: "failed", 3: "inconclusive"}.get(int(self), self.name.lower())


_SEVERITY = [Verdict.PROVED, Verdict.NO_COUNTEREXAMPLE, Verdict.INCONCLUSIVE, Verdict.FALSIFIED]


def combined_verdict(verdicts: list[Verdict]) -> Verdict:
    """The verdict of a check over all its targets: the most severe one."""
    return max(verdicts, key=_SEVERITY.index) if verdicts else Verdict.INCONCLUSIVE


@dataclasses.dataclass(frozen=True)
class Expectation:
    """An ``expect:`` entry of a spec (``check`` or ``check:target``) and how it came out."""

    key: str
    expected: Verdict
    actual: Verdict | None  # None: the check produced no result for that key

    @property
    def met(self) -> bool:
        return self.actual == self.expected

    def to_json(self) -> dict[str, Any]:
        return {"key": self.key, "expected": str(self.expected),
                "actual": None if self.actual is None else str(self.actual), "met": self.met}


def judge(results: list[CheckResult], expect: dict[str, Verdict]
          ) -> tuple[Outcome, list[Expectation]]:
    """Combine results and expectations into the exit outcome.

    A check (or check:target) with an expectation passes exactly when its verdict matches;
    any other result passes on proved / no_counterexample, fails on falsified and leaves
    the run inconclusive otherwise.
    """
    expectations = []
    covered: set[int] = set()
    for key, expected in expect.items():
        check, _, target = key.partition(":")
        chosen = [i for i, r in enumerate(results)
                  if r.check == check and (not target or r.target == target)]
        covered.update(chosen)
        actual = combined_verdict([results[i].verdict for i in chosen]) if chosen else None
        expectations.append(Expectation(key, expected, actual))
    if any(not e.met for e in expectations):
        return Outcome.FAILED, expectations
    rest = [r.verdict for i, r in enumerate(results) if i not in covered]
    if Verdict.FALSIFIED in rest:
        return Outcome.FAILED, expectations
    if Verdict.INCONCLUSIVE in rest:
        return Outcome.INCONCLUSIVE, expectations
    return Outcome.PASSED, expectations
