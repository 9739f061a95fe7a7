"""The incremental-stability verdict of one algebraic map: sympy bounds plus sampling."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import sympy as sp

from nlverify.analysis.incremental import (
    GrowthTable,
    Progress,
    SamplingPlan,
    estimate_growth,
    growth_exponent,
    no_progress,
)
from nlverify.analysis.symbolic_bounds import Bound, SymbolicAnalysis, analyse_symbolic
from nlverify.verdicts import CheckResult, Verdict

# Fitted exponents below P_FLAT read as "ω flat in R", above P_GROWS as growth; between
# them the table cannot tell slow growth (e.g. logarithmic) from a flat tail.
P_FLAT = 0.03
P_GROWS = 0.15
CHECK = "incremental"


@dataclasses.dataclass(frozen=True)
class MapAnalysis:
    """Everything known about one map: the symbolic analysis, the table, the verdict."""

    name: str
    inputs: tuple[sp.Symbol, ...]
    outputs: tuple[sp.Expr, ...]
    symbolic: SymbolicAnalysis
    table: GrowthTable
    result: CheckResult

    @property
    def verdict(self) -> Verdict:
        return self.result.verdict

    @property
    def exponent(self) -> float:
        return float(self.result.metrics.get("p", math.nan))


def grade_exponent(p: float, at: str, evidence: dict[str, Any]) -> tuple[Verdict, str] | None:
    """Falsified when ω(δ, R) grows with R, inconclusive in the band between flat and
    growing (the reason goes into ``evidence``), None when it is flat."""
    if p > P_GROWS:
        return Verdict.FALSIFIED, f"not incrementally stable: ω(δ, R) grows like R^{p:.2f}; {at}"
    if p >= P_FLAT:
        evidence["reason"] = f"growth exponent p = {p:.3f} between {P_FLAT} and {P_GROWS}"
        return (Verdict.INCONCLUSIVE,
                f"cannot tell: ω(δ, R) grows slowly (p = {p:.3f}); try larger radii")
    return None


def _fmt(values: np.ndarray | Sequence[float]) -> str:
    items = [f"{float(x):.4g}" for x in values]
    return items[0] if len(items) == 1 else "(" + ", ".join(items) + ")"


def pick_delta(deltas: Sequence[float], exponents: Sequence[float]) -> int:
    """The δ shown in sentences: the one closest to 1 on a log scale, unless ω grows in R
    for another δ only (then the fastest-growing one)."""
    i = int(np.argmin([abs(math.log10(d)) for d in deltas]))
    p = np.where(np.isnan(exponents), -np.inf, np.asarray(exponents, dtype=float))
    if p[i] <= P_GROWS and np.max(p) > P_GROWS:
        i = int(np.argmax(p))
    return i


def analyse_map(name: str, inputs: Sequence[sp.Symbol], outputs: Sequence[sp.Expr],
                plan: SamplingPlan, progress: Progress = no_progress,
                target: str | None = None) -> MapAnalysis:
    """Decide whether the algebraic map ``inputs ↦ outputs`` is incrementally stable.

    ``proved`` needs a sympy certificate that the sampled ω never exceeds; ``falsified``
    comes with the witness (u, v) at the largest radius; ``inconclusive`` names the reason.

    Example
    -------
    >>> y = sp.Symbol("y", real=True)
    >>> str(analyse_map("F", [y], [y**2], SamplingPlan(radii=(1.0, 10.0, 100.0))).verdict)
    'falsified'
    """
    inputs, outputs = tuple(inputs), tuple(outputs)
    symbolic = analyse_symbolic(inputs, outputs)
    table = estimate_growth(inputs, outputs, plan, progress)
    result = _judge(target or name, inputs, symbolic, table)
    return MapAnalysis(name, inputs, outputs, symbolic, table, result)


def _judge(target: str, inputs: tuple[sp.Symbol, ...], symbolic: SymbolicAnalysis,
           table: GrowthTable) -> CheckResult:
    names = _fmt_names(inputs)
    exponents = [table.exponent(i) for i in range(len(table.deltas))]
    p = max(exponents)
    i = pick_delta(table.deltas, exponents)
    delta, r_max, w_max = table.deltas[i], table.radii[-1], float(table.omega[i, -1])
    metrics: dict[str, float] = {"p": p, "R_max": r_max, "delta": delta, "omega_R_max": w_max,
                                 "evaluations": float(table.evaluations),
                                 "non_finite": float(table.non_finite)}
    for d, row in zip(table.deltas, table.omega, strict=True):
        metrics[f"phi_tilde({d:g})"] = float(row[-1])
    witness = {"u": table.witness_u[i, -1].tolist(), "v": table.witness_v[i, -1].tolist(),
               "delta": delta, "R": r_max, "omega": w_max}
    evidence: dict[str, Any] = {"inputs": [s.name for s in inputs], "table": table.to_json(),
                "symbolic": symbolic.to_json(), "witness": witness}

    def result(verdict: Verdict, summary: str) -> CheckResult:
        return CheckResult(CHECK, target, verdict, summary, metrics, evidence)

    if table.non_finite and not table.nan and not symbolic.singularities:
        overflow = _overflow(target, names, table, metrics, evidence)
        if overflow is not None:
            return overflow
    if symbolic.singularities or table.non_finite:
        if symbolic.singularities:
            reason = symbolic.singularities[0]
        else:
            reason = (f"not finite at {names} = {_fmt(table.non_finite_example or ())} "
                      f"({table.non_finite} of {table.evaluations} evaluations)")
        evidence["reason"] = reason
        return result(Verdict.INCONCLUSIVE, f"cannot tell: {reason}")
    at = (f"at R = {r_max:g}, {names} = {_fmt(witness['u'])}, v = {_fmt(witness['v'])} "
          f"gives ‖Δ{target}‖ = {w_max:.4g} (δ = {delta:g})")
    if symbolic.growth_order is not None:
        k = symbolic.growth_order
        metrics["growth_order"] = float(k)
        return result(Verdict.FALSIFIED,
                      f"not incrementally stable: ω(δ, R) grows like R^{k} (exact, polynomial "
                      f"of degree {k + 1}; fitted p = {p:.2f}); {at}")
    graded = grade_exponent(p, at, evidence)
    if graded is not None:
        return result(*graded)
    phi = f"φ̃({delta:g}) ≈ {w_max:.4g}"
    cert = symbolic.certificate
    if cert is not None:
        bounds = np.array([cert.phi(d) for d in table.deltas])
        violated = table.omega > bounds[:, None] * (1 + 1e-9) + 1e-12
        evidence["certificate_rechecked"] = not bool(violated.any())
        if not violated.any():
            metrics["lipschitz"] = cert.lipschitz
            metrics["spread"] = cert.spread
            return result(Verdict.PROVED,
                          f"incrementally stable: ‖Δ{target}‖ <= {_phi_text(cert)} for every "
                          f"{names} (sympy bound, re-checked on {table.evaluations} samples); "
                          f"{phi}")
        evidence["reason"] = "the sympy bound is exceeded by a sample"
        return result(Verdict.INCONCLUSIVE,
                      "cannot tell: a sample exceeds the symbolic increment bound")
    metrics["rule_of_three"] = 3.0 / table.evaluations
    return result(Verdict.NO_COUNTEREXAMPLE,
                  f"incrementally stable on the evidence: ω(δ, R) flat in R (p = {p:.2f}, "
                  f"{table.evaluations} samples); {phi}"
                  + (f"; no sympy bound ({symbolic.reason})" if symbolic.reason else ""))


def _fmt_names(inputs: Sequence[sp.Symbol]) -> str:
    names = [s.name for s in inputs]
    return names[0] if len(names) == 1 else "(" + ", ".join(names) + ")"


def _phi_text(cert: Bound) -> str:
    if cert.lipschitz == 0 or cert.spread == 0:
        return "0"
    terms = []
    if math.isfinite(cert.lipschitz):
        terms.append(f"{cert.lipschitz:.4g}·δ")
    if math.isfinite(cert.spread):
        terms.append(f"{cert.spread:.4g}")
    return terms[0] if len(terms) == 1 else f"min({', '.join(terms)})"


def _overflow(target: str, names: str, table: GrowthTable, metrics: dict[str, float],
              evidence: dict[str, Any]) -> CheckResult | None:
    """``falsified`` when values overflow (no NaN, no singularity) at large R while ω
    grows over the radii that stayed finite; None when that growth is not clear."""
    k = table.finite_radii()
    if k < 3:
        return None
    exponents = [growth_exponent(table.radii[:k], row[:k]) for row in table.omega]
    p = max(exponents)
    if p <= P_GROWS:
        return None
    i = int(np.argmax(exponents))
    metrics.update({"p": p, "R_max": table.radii[k - 1], "delta": table.deltas[i],
                    "omega_R_max": float(table.omega[i, k - 1])})
    witness = {"u": table.witness_u[i, k - 1].tolist(), "v": table.witness_v[i, k - 1].tolist(),
               "delta": table.deltas[i], "R": table.radii[k - 1],
               "omega": float(table.omega[i, k - 1])}
    evidence["witness"] = witness
    where = _fmt(table.non_finite_example or ())
    return CheckResult(CHECK, target, Verdict.FALSIFIED,
                       f"not incrementally stable: ω(δ, R) grows like R^{p:.2f} up to R = "
                       f"{table.radii[k - 1]:g} and {target} overflows beyond (at {names} = "
                       f"{where}); at R = {witness['R']:g}, {names} = {_fmt(witness['u'])}, "
                       f"v = {_fmt(witness['v'])} gives ‖Δ{target}‖ = {witness['omega']:.4g}",
                       metrics, evidence)
