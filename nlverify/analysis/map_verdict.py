"""The incremental-stability verdict of one algebraic map: sympy proofs decide, sampling
re-checks them and gives the evidence where there is no proof."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import sympy as sp

from nlverify.analysis.growth_table import GrowthTable, SamplingPlan, estimate_growth
from nlverify.analysis.symbolic_bounds import (
    Bound,
    SymbolicAnalysis,
    Witness,
    analyse_symbolic,
    prove_unbounded,
)
from nlverify.evidence import GrowthEvidence, GrowthTableData
from nlverify.expr.parse import exact
from nlverify.progress import Progress, no_progress
from nlverify.verdicts import Finding, Verdict

# Fitted exponents below P_FLAT read as "ω flat in R", above P_GROWS as growth; between
# them the table cannot tell slow growth (e.g. logarithmic) from a flat tail.
P_FLAT = 0.03
P_GROWS = 0.15
_RAY_ROWS = 2  # δ rows of the table whose witnesses are tried as rays of a proof


@dataclasses.dataclass(frozen=True)
class MapAnalysis:
    """Everything known about one map: the symbolic analysis, the table, the verdict."""

    name: str
    inputs: tuple[sp.Symbol, ...]
    outputs: tuple[sp.Expr, ...]
    symbolic: SymbolicAnalysis
    table: GrowthTable
    finding: Finding

    @property
    def verdict(self) -> Verdict:
        return self.finding.verdict

    @property
    def exponent(self) -> float:
        return float(self.finding.metrics.get("p", math.nan))


def rising_slopes(radii: Sequence[float], omega: Sequence[float] | np.ndarray
                  ) -> tuple[float, float] | None:
    """(first, last) local log-log slope when it keeps rising over the fitted part of the
    table and ends at more than twice where it began: growth faster than a power of R
    (exp(u): the local slope is R itself); None otherwise."""
    slopes = local_slopes(radii, omega)
    if len(slopes) >= 2 and slopes[-1] > 2 * max(slopes[0], P_GROWS) and all(
            b >= a for a, b in zip(slopes, slopes[1:], strict=False)):
        return slopes[0], slopes[-1]
    return None


def growth_words(p: float, radii: Sequence[float], omega: Sequence[float] | np.ndarray,
                 metrics: dict[str, float] | None = None) -> str:
    """How ω(δ, R) grows, in words: like R^p, or faster than any power of R (then
    ``metrics['superpolynomial']`` is set to 1)."""
    rising = rising_slopes(radii, omega)
    if rising is None:
        return f"like R^{p:.2f}"
    if metrics is not None:
        metrics["superpolynomial"] = 1.0
    k = len(local_slopes(radii, omega))
    return (f"faster than any power of R (local log-log slope rising from {rising[0]:.3g} "
            f"to {rising[1]:.3g} over R = {radii[-k - 1]:g}…{radii[-1]:g}; fitted p = {p:.2f})")


def local_slopes(radii: Sequence[float], omega: Sequence[float] | np.ndarray) -> list[float]:
    """log-log slopes between neighbouring radii over the fitted (upper) part of the table."""
    r = np.asarray(radii, dtype=float)
    w = np.asarray(omega, dtype=float)
    k = min(len(r), max(3, (len(r) + 1) // 2))
    r, w = r[-k:], w[-k:]
    if np.any(w <= 0) or not np.all(np.isfinite(w)):
        return []
    return [float(x) for x in np.diff(np.log(w)) / np.diff(np.log(r))]


def grade_exponent(p: float, at: str, evidence: dict[str, Any],
                   words: str | None = None) -> tuple[Verdict, str] | None:
    """Falsified when ω(δ, R) grows with R, inconclusive in the band between flat and
    growing (the reason goes into ``evidence``), None when it is flat."""
    if p > P_GROWS:
        return (Verdict.FALSIFIED,
                f"not incrementally stable: ω(δ, R) grows {words or f'like R^{p:.2f}'}; {at}")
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
                target: str | None = None,
                parameters: Sequence[tuple[sp.Symbol, float, float]] = ()) -> MapAnalysis:
    """Decide whether the algebraic map ``inputs ↦ outputs`` is incrementally stable.

    The sampled table ω(δ, R) reaches only its largest radius, so it decides nothing
    alone: ``proved`` needs a sympy bound valid for every u (re-checked on the samples),
    ``falsified`` a proof that ω is unbounded in R (an exact polynomial or rational growth
    order, or a sympy limit along a ray or lattice through a sampled witness); a growing table
    without such a proof is ``inconclusive`` and names the radius it reached, a flat one
    ``no_counterexample``. ``parameters`` (symbol, lo, hi), e.g. the time t of a
    time-varying map, are sampled in their range and never perturbed; such a map is
    ``proved`` only by a sympy bound that holds whatever their values (sin(t·y): spread
    2), never by the finite range sampled.

    Example
    -------
    >>> y = sp.Symbol("y", real=True)
    >>> str(analyse_map("F", [y], [y**2], SamplingPlan(radii=(1.0, 10.0, 100.0))).verdict)
    'falsified'
    """
    inputs, outputs = tuple(inputs), tuple(outputs)
    symbolic = analyse_symbolic(inputs, outputs)
    table = estimate_growth(inputs, outputs, plan, progress, parameters)
    finding = _judge(target or name, inputs, outputs, symbolic, table, tuple(parameters))
    return MapAnalysis(name, inputs, outputs, symbolic, table, finding)


def _judge(target: str, inputs: tuple[sp.Symbol, ...], outputs: tuple[sp.Expr, ...],
           symbolic: SymbolicAnalysis, table: GrowthTable,
           parameters: tuple[tuple[sp.Symbol, float, float], ...] = ()) -> Finding:
    names = _fmt_names(inputs)
    exponents = [table.exponent(i) for i in range(len(table.deltas))]
    p = max((q for q in exponents if np.isfinite(q)), default=math.nan)
    i = pick_delta(table.deltas, exponents)
    # the largest radius where nothing overflowed: beyond it ω is only the largest finite
    # value seen, and the witness there is not a witness
    k = table.finite_radii()
    j = max(k, 1) - 1
    delta, r_max, w_max = table.deltas[i], table.radii[j], float(table.omega[i, j])
    metrics: dict[str, float] = {"p": p, "R_max": r_max, "delta": delta, "omega_R_max": w_max,
                                 "evaluations": float(table.evaluations),
                                 "non_finite": float(table.non_finite)}
    overflowed = table.overflow_cells()[:, -1] > 0
    for d, row, over in zip(table.deltas, table.omega, overflowed, strict=True):
        if not over:  # past an overflow ω(δ, R_max) is only the largest finite value seen
            metrics[f"phi_tilde({d:g})"] = float(row[-1])
    witness = _witness(table, i, j, parameters)
    evidence: dict[str, Any] = {"inputs": [s.name for s in inputs],
                                "table": GrowthTableData(**table.to_json()),
                                "symbolic": symbolic.to_json(), "witness": witness}
    held = ""
    if parameters:
        ranges = ", ".join(f"{s.name} in [{lo:g}, {hi:g}]" for s, lo, hi in parameters)
        evidence["sampled_parameters"] = ranges
        held = f" (time-varying: sampled over {ranges} only)"

    def result(verdict: Verdict, summary: str) -> Finding:
        return Finding(verdict, summary, metrics, GrowthEvidence(**evidence))

    if symbolic.singularities or table.nan:
        if symbolic.singularities:
            reason = symbolic.singularities[0]
        else:
            reason = (f"not finite at {names} = {_fmt(table.non_finite_example or ())} "
                      f"({table.non_finite} of {table.evaluations} evaluations)")
        evidence["reason"] = reason
        return result(Verdict.INCONCLUSIVE, f"cannot tell: {reason}")
    at_p = "".join(f", {s} = {x:.4g}" for s, x in witness.get("parameters", {}).items())
    at = (f"at R = {r_max:g}, {names} = {_fmt(witness['u'])}, v = {_fmt(witness['v'])}{at_p} "
          f"gives ‖Δ{target}‖ = {w_max:.4g} (δ = {delta:g})")
    fitted = (growth_words(p, table.radii[:k], table.omega[i, :k], metrics)
              if k >= 2 and p > P_GROWS else f"like R^{p:.2f}")
    order, form, no_bound = symbolic.growth_order, symbolic.growth_form, symbolic.reason
    if order is not None and parameters:
        # the order holds where the growing terms' coefficients do not vanish: at the
        # worst sampled parameter values, inside their range (−max(0, t − 100)·y² is 0 on
        # t <= 20, whatever its degree in y)
        assert table.witness_p is not None
        values = {s: exact(float(x)) for (s, _, _), x in zip(parameters, table.witness_p[i, j],
                                                              strict=True)}
        frozen = analyse_symbolic(inputs, [o.xreplace(values) for o in outputs])
        order = frozen.growth_order
        form = f"{frozen.growth_form} at {at_p.removeprefix(', ')}"
        if order is None:
            no_bound = (f"{symbolic.growth_form} whose growing terms vanish at "
                        f"{at_p.removeprefix(', ')}, the worst sampled")
    if order is not None:
        metrics["growth_order"] = float(order)
        return result(Verdict.FALSIFIED,
                      f"not incrementally stable: ω(δ, R) grows like R^{order} (exact: "
                      f"{form}; fitted p = {p:.2f}); {at}")
    phi = f"φ̃({delta:g}) ≈ {w_max:.4g}"
    cert = symbolic.certificate
    # A re-checked certificate is a proof for all R: it decides before the fitted slope,
    # which small-R saturation can tilt (sin with δ = 10 on R = 1, 10).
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
    overflows = (f" and {target} overflows beyond (at {names} = "
                 f"{_fmt(table.non_finite_example or ())})" if k < len(table.radii) else "")
    proof = prove_unbounded(inputs, outputs,
                            _ray_witnesses(table, exponents, i, j, parameters))
    if proof is not None:
        evidence["symbolic"] = {**evidence["symbolic"], "unbounded": proof.to_json()}
        return result(Verdict.FALSIFIED,
                      f"not incrementally stable: ω(δ, R) is unbounded in R, "
                      f"{proof.sentence(names, target)}; sampled, it grows {fitted} up to "
                      f"R = {r_max:g}{overflows}; {at}{held}")
    unproved = f"no proof that it is unbounded ({no_bound})"
    if overflows:
        grown = f"ω(δ, R) grows {fitted} up to R = {r_max:g}" if k >= 2 else \
            f"ω(δ, R) is sampled up to R = {r_max:g}"
        reason = f"{grown}{overflows}; {unproved}"
        evidence["reason"] = reason
        return result(Verdict.INCONCLUSIVE, f"cannot tell: {reason}; {at}{held}")
    if p > P_GROWS:
        reason = f"ω(δ, R) grows {fitted} up to R = {r_max:g}; {unproved}"
        evidence["reason"] = reason
        return result(Verdict.INCONCLUSIVE,
                      f"cannot tell: {reason}; {at}{held}; try larger radii")
    graded = grade_exponent(p, at + held, evidence)
    if graded is not None:
        return result(*graded)
    metrics["rule_of_three"] = 3.0 / table.evaluations
    return result(Verdict.NO_COUNTEREXAMPLE,
                  f"incrementally stable on the evidence: ω(δ, R) flat in R (p = {p:.2f}, "
                  f"{table.evaluations} samples){held}; {phi}"
                  + (f"; no sympy bound ({no_bound})" if no_bound else ""))


def _witness(table: GrowthTable, i: int, j: int,
             parameters: tuple[tuple[sp.Symbol, float, float], ...]) -> dict[str, Any]:
    """The sampled pair (u, v) of row i (a δ) at radius j, with its parameter values."""
    witness: dict[str, Any] = {"u": table.witness_u[i, j].tolist(),
                               "v": table.witness_v[i, j].tolist(), "delta": table.deltas[i],
                               "R": table.radii[j], "omega": float(table.omega[i, j])}
    if parameters:
        assert table.witness_p is not None
        witness["parameters"] = {s.name: float(x) for (s, _, _), x
                                 in zip(parameters, table.witness_p[i, j], strict=True)}
    return witness


def _ray_witnesses(table: GrowthTable, exponents: Sequence[float], i: int, j: int,
                   parameters: tuple[tuple[sp.Symbol, float, float], ...]) -> list[Witness]:
    """The witnesses at radius j to prove along: row i's (the one the summary shows), then
    the fastest-growing other one (each costs sympy limits: more rows rarely add one)."""
    order = [i] + sorted((r for r in range(len(table.deltas)) if r != i),
                         key=lambda r: -exponents[r] if np.isfinite(exponents[r]) else np.inf)
    found = []
    for r in order[:_RAY_ROWS]:
        fixed = {s: float(x) for (s, _, _), x in zip(
            parameters, table.witness_p[r, j] if table.witness_p is not None else (),
            strict=True)}
        found.append(Witness(tuple(table.witness_u[r, j]), tuple(table.witness_v[r, j]),
                             table.radii[j], fixed))
    return found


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
