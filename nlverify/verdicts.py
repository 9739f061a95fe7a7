"""The one vocabulary of outcomes, and the results that carry their evidence."""

from __future__ import annotations

import dataclasses
import enum
from collections.abc import Mapping, Sequence
from typing import Any

from nlverify.evidence import NO_EVIDENCE, Evidence, decode_number, json_number


class Verdict(enum.StrEnum):
    """What a check concluded (docs/verdicts.md §1)."""

    PROVED = "proved"  # a certificate, re-verified numerically
    FALSIFIED = "falsified"  # a stored, replayable counterexample
    NO_COUNTEREXAMPLE = "no_counterexample"  # N samples found nothing (bound 3/N)
    INCONCLUSIVE = "inconclusive"  # with the reason

    @property
    def passed(self) -> bool:
        return self in (Verdict.PROVED, Verdict.NO_COUNTEREXAMPLE)


@dataclasses.dataclass(frozen=True)
class CheckResult:
    """One check's outcome on one target, with the evidence behind it.

    ``metrics`` are numbers (shown in ``--json`` and stored); ``evidence`` is the typed
    record the verdict rests on (see :mod:`nlverify.evidence`).
    """

    check: str
    target: str
    verdict: Verdict
    summary: str
    metrics: Mapping[str, float] = dataclasses.field(default_factory=dict)
    evidence: Evidence = NO_EVIDENCE

    def __post_init__(self) -> None:
        # a private copy: a caller's dict changed later must not change the result
        object.__setattr__(self, "metrics", _numbers(self.metrics))

    @property
    def counts(self) -> bool:
        """Whether the result enters the verdicts (of its check, the design, the run): not
        a certificate that was not sought, listed with the reason only (docs/verdicts.md
        §2)."""
        return self.evidence.kind != "not_sought"

    def replace(self, **changes: Any) -> CheckResult:
        """This result with some fields changed (results are immutable)."""
        return dataclasses.replace(self, **changes)

    def with_metrics(self, **extra: float) -> CheckResult:
        """This result with more metrics."""
        return self.replace(metrics={**self.metrics, **extra})

    def to_json(self, *, evidence: bool = True) -> dict[str, Any]:
        """The result as JSON (``--json`` and the store); ``evidence=False`` leaves the
        evidence out (the compact form of the terminal's ``--json``)."""
        out: dict[str, Any] = {
            "check": self.check,
            "target": self.target,
            "verdict": str(self.verdict),
            "summary": self.summary,
            "metrics": {k: json_number(v) for k, v in self.metrics.items()},
        }
        if not self.counts:
            out["counts"] = False
        if evidence:
            out["evidence"] = self.evidence.to_json()
        return out

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> CheckResult:
        """The result :meth:`to_json` wrote."""
        return cls(str(data["check"]), str(data["target"]), Verdict(data["verdict"]),
                   str(data["summary"]),
                   {k: decode_number(v) for k, v in data.get("metrics", {}).items()},
                   Evidence.from_json(data["evidence"]) if "evidence" in data
                   else NO_EVIDENCE)


def _numbers(metrics: Mapping[str, float]) -> dict[str, float]:
    # counts stay integers (JSON shows 200, not 200.0); everything else is a float
    return {k: v if isinstance(v, int) and not isinstance(v, bool) else float(v)
            for k, v in metrics.items()}


@dataclasses.dataclass(frozen=True)
class Finding:
    """A verdict with its summary, metrics and evidence, as an analysis concludes it;
    the check that ran the analysis makes it a :class:`CheckResult` on a target."""

    verdict: Verdict
    summary: str
    metrics: Mapping[str, float] = dataclasses.field(default_factory=dict)
    evidence: Evidence = NO_EVIDENCE

    def __post_init__(self) -> None:
        object.__setattr__(self, "metrics", _numbers(self.metrics))

    def result(self, check: str, target: str) -> CheckResult:
        return CheckResult(check, target, self.verdict, self.summary, self.metrics,
                           self.evidence)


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


def design_verdict(results: Sequence[CheckResult]) -> Verdict:
    """The design's verdict over a run's results that count (:attr:`CheckResult.counts`)."""
    return combined_verdict([r.verdict for r in results if r.counts])


def deciding_checks(results: Sequence[CheckResult]) -> list[str]:
    """The checks whose combined verdict is the design verdict (the ones that decided it),
    in the order they ran; none when no result counts."""
    counted = [r for r in results if r.counts]
    verdict = design_verdict(counted)
    checks = dict.fromkeys(r.check for r in counted)
    return [c for c in checks
            if combined_verdict([r.verdict for r in counted if r.check == c]) == verdict]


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

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Expectation:
        """The expectation :meth:`to_json` stored (``met`` follows from the verdicts)."""
        actual = data.get("actual")
        return cls(str(data["key"]), Verdict(data["expected"]),
                   None if actual is None else Verdict(actual))


def judge(results: list[CheckResult], expect: dict[str, Verdict]
          ) -> tuple[Outcome, list[Expectation]]:
    """Combine results and expectations into the exit outcome (docs/verdicts.md §4).

    A check (or check:target) with an expectation passes exactly when its verdict matches;
    any other result passes on proved / no_counterexample, fails on falsified and leaves
    the run inconclusive otherwise. A run in which no result counts (every check skipped,
    every certificate not sought) checked nothing: inconclusive, never passed.
    """
    results = [r for r in results if r.counts]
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
    if not results:
        return Outcome.INCONCLUSIVE, expectations
    rest = [r.verdict for i, r in enumerate(results) if i not in covered]
    if Verdict.FALSIFIED in rest:
        return Outcome.FAILED, expectations
    if Verdict.INCONCLUSIVE in rest:
        return Outcome.INCONCLUSIVE, expectations
    return Outcome.PASSED, expectations
