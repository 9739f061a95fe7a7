"""The ``lambda`` check: the λ feasibility program of the Youla-parametrized controller
C(λ) (docs/lambda-program.md), and C(λ*) re-simulated on the spec's plant.

Targets: ``program`` (proved: λ* satisfies the small-gain bound and every consistency
checkpoint, re-verified; falsified: the data are inconsistent with γ at a named
checkpoint; inconclusive otherwise) and ``tracking`` (C(λ*) against C₀ on the true
plant; absent when λ* = 0).
"""

from __future__ import annotations

from pydantic import BaseModel, Field

from nlverify.checks.registry import RunContext, register
from nlverify.evidence import LambdaProgramEvidence
from nlverify.model.system import System
from nlverify.spec.options import CheckOptions
from nlverify.verdicts import CheckResult, Verdict

IMPROVEMENT = 1e-6  # relative: below it the re-simulated errors are not told apart


class LambdaOptions(CheckOptions):
    """``max_iterations`` of the convex–concave procedure; it stops when the objective
    improves by less than ``tolerance`` (relative); an improvement on λ = 0 below
    ``min_improvement`` (relative) keeps λ* = 0."""

    max_iterations: int = Field(default=30, ge=1, le=1000)
    tolerance: float = Field(default=1e-6, gt=0, lt=1)
    min_improvement: float = Field(default=1e-6, ge=0, lt=1)


def _fmt(values: list[float]) -> str:
    return "[" + ", ".join(f"{v:.4g}" for v in values) + "]"


class LambdaCheck:
    name = "lambda"
    description = ("the λ program of the Youla-parametrized controller: small gain, "
                   "consistency with the data, predicted and re-simulated tracking")
    Options: type[BaseModel] = LambdaOptions

    def accepts(self, system: System, options: LambdaOptions) -> str | None:
        if system.lambda_program is None:
            return "the spec has no lambda_program block"
        return None

    def run(self, system: System, options: LambdaOptions, context: RunContext
            ) -> list[CheckResult]:
        from nlverify.youla.analysis import analyse

        context.progress("solving the λ program", 0.0)
        ev = analyse(system, max_iterations=options.max_iterations,
                     tolerance=options.tolerance, min_improvement=options.min_improvement)
        context.progress("λ program done", 1.0)
        metrics = {"lambda_l1": sum(abs(v) for v in ev.lam), "small_gain": ev.small_gain,
                   "iterations": len(ev.iterations), "solve_time_s": ev.solve_time_s}
        if ev.predicted_error is not None and ev.predicted_error_c0 is not None:
            metrics |= {"predicted_error": ev.predicted_error,
                        "predicted_error_c0": ev.predicted_error_c0}
        results = [CheckResult("lambda", "program", *_program_verdict(ev), metrics, ev)]
        if ev.measured_error_c0 is not None:
            tracking = {"measured_error_c0": ev.measured_error_c0}
            if ev.measured_error is not None:
                tracking["measured_error"] = ev.measured_error
            results.append(CheckResult("lambda", "tracking", *_tracking_verdict(ev), tracking,
                                       ev))
        return results


def _program_verdict(ev: LambdaProgramEvidence) -> tuple[Verdict, str]:
    if ev.status == "data_diverged":
        return Verdict.FALSIFIED, ev.reason
    if ev.status == "infeasible":
        return Verdict.FALSIFIED, (f"the data are inconsistent with ‖Q_p‖ < γ = {ev.gamma:g}: "
                                   f"{ev.reason}")
    if ev.status != "solved":
        return Verdict.INCONCLUSIVE, f"no admissible λ found: {ev.reason}"
    unmet = [c.t for c in ev.checkpoints if not c.satisfied]
    if unmet or ev.small_gain_certified > 1 or not ev.nominal_stable:
        why = (f"checkpoints {unmet} fail at λ*" if unmet else
               f"γ Σ|λᵢ|‖Q_ci‖∞ = {ev.small_gain_certified:.6g} > 1" if
               ev.small_gain_certified > 1 else "C(λ*) does not stabilize P0 numerically")
        return Verdict.INCONCLUSIVE, f"λ* = {_fmt(ev.lam)} failed its re-check: {why}"
    head = (f"λ* = 0, C0 kept ({ev.reason})" if not any(ev.lam) else
            f"λ* = {_fmt(ev.lam)}: γ‖λ*‖₁ = {ev.small_gain:.4g} ≤ 1, so C(λ*) stabilizes "
            f"every plant with ‖Q_p‖ < {ev.gamma:g}")
    return Verdict.PROVED, (f"{head}; consistent with the data at {len(ev.checkpoints)} "
                            f"checkpoints; predicted tracking error {ev.predicted_error:.4g} "
                            f"(C0: {ev.predicted_error_c0:.4g}) after {len(ev.iterations) - 1} "
                            "SOCP iterations")


def _tracking_verdict(ev: LambdaProgramEvidence) -> tuple[Verdict, str]:
    assert ev.measured_error_c0 is not None
    base = ev.measured_error_c0
    if ev.measured_error is None:
        return Verdict.FALSIFIED, (f"the spec's plant under C(λ*) diverges (escape at "
                                   f"t = {ev.measured_escape_time:.4g}); C0 tracks with "
                                   f"error {base:.4g}")
    text = (f"‖r - y‖₂ on [0, {ev.horizon:g}] re-simulated on the spec's plant: C(λ*) "
            f"{ev.measured_error:.4g} (predicted {ev.predicted_error or 0:.4g}), C0 "
            f"{base:.4g}")
    if ev.measured_error < base * (1 - IMPROVEMENT):
        return Verdict.PROVED, f"C(λ*) improves tracking: {text}"
    if ev.measured_error > base * (1 + IMPROVEMENT):
        return Verdict.FALSIFIED, f"C(λ*) tracks worse than C0: {text}"
    return Verdict.INCONCLUSIVE, f"C(λ*) and C0 track alike within 1e-6: {text}"


register(LambdaCheck())
