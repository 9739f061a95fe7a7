"""The ``requirements`` check: the nominal linear loop's step response against the spec's
limits (overshoot, settling time, rise time, steady-state error).

These are properties of the linearization at x* (:mod:`nlverify.analysis.margins`), not
of the nonlinear loop. python-control's step response is the exact response at the
points of its time grid (the step is held exactly between them), so a grid value beyond
a limit is a point of the response that violates it: ``falsified``, with the time. A
response whose grid shows no violation is ``no_counterexample``: between the grid points
and past the horizon nothing was looked at. A loop with no linearization, or whose
linearization is unstable (the exact pole test), gets ``inconclusive``.
"""

from __future__ import annotations

import math

import sympy as sp
from pydantic import BaseModel

from nlverify.analysis.loop_linearization import Linearized, linearize_loop
from nlverify.analysis.margins import SETTLING_BAND, StepFigures, loop_figures, single_input_reason
from nlverify.certify.loop import certification_loop
from nlverify.checks.registry import RunContext, register
from nlverify.evidence import NoteEvidence
from nlverify.model.system import System
from nlverify.spec.models import REQUIREMENTS, Requirements
from nlverify.verdicts import CheckResult, Verdict

_ROUNDING = 1e-9  # relative: a figure this close to its limit is not called a violation


def nominal_linearization(system: System) -> tuple[dict[str, float], Linearized]:
    """x* (by state name) and the loop's linear parts there (:func:`linearize_loop`)."""
    cert_loop = certification_loop(system)
    center: dict[sp.Symbol, float] = dict(zip(system.loop.states,
                                              (float(c) for c in cert_loop.center),
                                              strict=True))
    named = {s.name: v for s, v in center.items()}
    if not cert_loop.found:
        return named, Linearized(None, "no equilibrium found from the spec's initial state")
    return named, linearize_loop(system, center)


class RequirementsCheck:
    name = "requirements"
    description = ("the nominal linear loop's step response (overshoot, settling and rise "
                   "time, steady-state error) against the spec's limits")
    Options: type[BaseModel] = Requirements

    def accepts(self, system: System, options: Requirements) -> str | None:
        return None

    def run(self, system: System, options: Requirements, context: RunContext
            ) -> list[CheckResult]:
        asked = {k: float(v) for k in REQUIREMENTS
                 if (v := getattr(options, k)) is not None}
        _, linearized = nominal_linearization(system)
        parts = linearized.parts
        why = linearized.reason or (single_input_reason(parts) if parts is not None else "")
        if parts is None or why:
            return [_result(k, limit, Verdict.INCONCLUSIVE, f"no linearization: {why}")
                    for k, limit in asked.items()]
        figures = loop_figures(parts)
        if figures.step is None:
            return [_result(k, limit, Verdict.INCONCLUSIVE,
                            "the linearized closed loop is unstable (exact pole test): its "
                            "step response has no figures") for k, limit in asked.items()]
        return [_judge(k, limit, figures.step) for k, limit in asked.items()]


def _judge(name: str, limit: float, step: StepFigures) -> CheckResult:
    """Falsified when a grid point of the response violates the limit; see the module."""
    h = step.grid_step
    value = {"overshoot": step.overshoot, "settling_time": step.settling_time,
             "rise_time": step.rise_time,
             "steady_state_error": abs(step.steady_state_error)}[name]
    # the grid's settling and rise times are within one step of the response's own: a
    # violation is claimed only when it survives that step
    seen = value - h if name in ("settling_time", "rise_time") else value
    tolerance = _ROUNDING * max(1.0, abs(limit))
    figures = {k: v for k, v in (("value", value), ("limit", limit), ("grid_step", h),
                                 ("horizon", step.horizon), ("peak", step.peak),
                                 ("peak_time", step.peak_time),
                                 ("final_value", step.final_value)) if math.isfinite(v)}
    what = {"overshoot": f"overshoot {100 * value:.4g} % (peak {step.peak:.6g} at t = "
                         f"{step.peak_time:.6g}, final value {step.final_value:.6g})",
            "settling_time": f"settling time ({100 * SETTLING_BAND:g} % band) {value:.6g}",
            "rise_time": f"rise time (10-90 %) {value:.6g}",
            "steady_state_error": f"steady-state error {value:.6g} (1 - DC gain)"}[name]
    shown = f"{100 * limit:g} %" if name == "overshoot" else f"{limit:g}"
    if not math.isfinite(value):
        why = (f"it is relative to the final value, here {step.final_value:.3g} (r → y has a "
               "zero at s = 0)" if math.isnan(step.overshoot) else
               f"the response did not settle within python-control's horizon "
               f"{step.horizon:.4g}")
        return _result(name, limit, Verdict.INCONCLUSIVE,
                       f"the step response has no {name.replace('_', ' ')}: {why}", figures)
    if seen > limit + tolerance:
        return _result(name, limit, Verdict.FALSIFIED,
                       f"{what} > {shown}: the linearized loop's unit step response (exact "
                       f"on python-control's grid, step {h:.3g}) violates it", figures)
    if value <= limit + tolerance:
        return _result(name, limit, Verdict.NO_COUNTEREXAMPLE,
                       f"{what} <= {shown} on the linearized loop's step response (grid "
                       f"step {h:.3g}, horizon {step.horizon:.4g}; between the grid points "
                       "and past the horizon nothing was seen)", figures)
    return _result(name, limit, Verdict.INCONCLUSIVE,
                   f"{what} is within one grid step ({h:.3g}) of {shown}", figures)


def _result(name: str, limit: float, verdict: Verdict, summary: str,
            figures: dict[str, float] | None = None) -> CheckResult:
    metrics = dict(figures or {"limit": limit})
    return CheckResult("requirements", name, verdict, summary, metrics=metrics,
                       evidence=NoteEvidence(reason=summary,
                                             details={"domain": "linearization at x*"}))


register(RequirementsCheck())
