"""The incremental-stability verdict of a dynamic map from its paired-simulation table."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import sympy as sp

from nlverify.analysis.dynamic import TIME_GROWTH, DynamicTable
from nlverify.analysis.linear_gain import LinearBlock, incremental_gain
from nlverify.analysis.map_verdict import grade_exponent, pick_delta
from nlverify.evidence import GrowthEvidence, GrowthTableData
from nlverify.verdicts import Finding, Verdict

METHOD = "paired RK4 simulations"


def judge_dynamic(target: str, inputs: Sequence[sp.Symbol], table: DynamicTable
                  ) -> Finding:
    """``falsified`` when the block diverges, its deviation grows with time or with R;
    ``no_counterexample`` when ω(δ, R) is flat in R and settles in time.

    Example
    -------
    >>> from nlverify.analysis.dynamic import DynamicPlan, paired_simulation
    >>> x, u = sp.symbols("x u", real=True)
    >>> t = paired_simulation([x], [0.0], [-x + u], [x], [u],
    ...                       DynamicPlan(radii=(1.0, 10.0, 100.0), deltas=(1.0,)))
    >>> str(judge_dynamic("C", [u], t).verdict)
    'no_counterexample'
    """
    exponents = [table.exponent(i) for i in range(len(table.deltas))]
    finite = [p for p in exponents if np.isfinite(p)]
    p = max(finite) if finite else float("inf")
    i = pick_delta(table.deltas, [q if np.isfinite(q) else np.inf for q in exponents])
    growth = table.time_growth()
    w = float(table.omega[i, -1])
    metrics = {"p": p, "R_max": table.radii[-1], "delta": table.deltas[i], "omega_R_max": w,
               "time_growth": growth, "horizon": table.horizon,
               "trajectories": float(table.trajectories)}
    for d, row in zip(table.deltas, table.omega, strict=True):
        metrics[f"phi_tilde({d:g})"] = float(row[-1])
    names = ", ".join(s.name for s in inputs)
    evidence: dict[str, Any] = {"inputs": [s.name for s in inputs],
                                "table": GrowthTableData(**table.to_json()),
                                "witness": table.witness[i][-1], "method": METHOD}

    def result(verdict: Verdict, summary: str) -> Finding:
        return Finding(verdict, summary, metrics, GrowthEvidence(**evidence))

    if table.divergence_confirmed is False:
        evidence["reason"] = ("the fixed-step RK4 run diverged, but an implicit solver "
                              "(Radau) integrates the same run to the horizon")
        if table.nominal_blowup is not None:
            evidence["witness"] = table.nominal_blowup
        return result(Verdict.INCONCLUSIVE,
                      f"cannot tell: the fixed-step simulation ({table.steps} RK4 steps to "
                      f"t = {table.horizon:g}) diverged where an implicit solver did not "
                      f"(fast or stiff dynamics); raise the incremental option 'steps'")
    if table.nominal_blowup is not None:
        evidence["witness"] = table.nominal_blowup
        b = table.nominal_blowup
        return result(Verdict.FALSIFIED,
                      f"not stable: the output diverges under the bounded input {names} = "
                      f"{b['u']} within t <= {table.horizon:g}")
    wit = evidence["witness"]
    at = (f"{names} = {wit['u']} and v = {wit['v']} give ‖Δu‖ = {w:.4g} by "
          f"t = {wit.get('horizon', table.horizon):g}")
    if not np.isfinite(w):
        return result(Verdict.FALSIFIED, f"not incrementally stable: the perturbed run "
                      f"diverges; {at}")
    if growth > TIME_GROWTH:
        longer = (f", still at t = {table.extended['horizon']:g}" if table.extended else "")
        return result(Verdict.FALSIFIED,
                      f"not stable: the output deviation keeps growing with time (×{growth:.2f} "
                      f"over the second half of the horizon{longer}); {at}")
    graded = grade_exponent(p, at, evidence)
    if graded is not None:
        return result(*graded)
    d = table.deltas[i]
    return result(Verdict.NO_COUNTEREXAMPLE,
                  f"incrementally stable on the evidence: ω(δ, R) flat in R (p = {p:.2f}) over "
                  f"{table.trajectories} simulations to t = {table.horizon:g}; "
                  f"φ̃({d:g}) >= {float(table.omega[i, -1]):.4g} (the largest deviation "
                  f"the input family found: a lower estimate)")


LINEAR_RECHECK = 1e-3  # relative slack of the simulated ω over γ δ (RK4 and grid errors)


def linear_verdict(simulated: Finding, block: LinearBlock, table: DynamicTable | None
                   ) -> Finding:
    """``proved`` for a linear block with A Hurwitz: φ̃(δ) = γ δ with γ the induced
    sup-norm gain, re-checked against the paired simulations (which never exceed it);
    the simulated finding otherwise, with the gain in its evidence. ``table`` None: the
    block was too stiff to simulate, and the proof rests on A alone."""
    gamma = incremental_gain(block)
    if gamma is None:
        return simulated
    assert isinstance(simulated.evidence, GrowthEvidence)
    metrics = {**simulated.metrics, "incremental_gain": gamma}
    linear = {"A": block.A.tolist(), "B": block.B.tolist(), "C": block.C.tolist(),
              "D": block.D.tolist(), "incremental_gain": gamma}
    evidence = simulated.evidence.model_copy(update={"linear": linear,
                                                     "simulated": simulated.summary})
    if table is None:
        return Finding(Verdict.PROVED,
                       f"incrementally stable: the block is linear with A Hurwitz, so "
                       f"‖Δu‖ <= γ δ with γ = ‖h‖₁ = {gamma:.4g} (the induced sup-norm "
                       f"gain); not simulated ({simulated.evidence.reason or ''})",
                       metrics, evidence)
    bound = gamma * np.asarray(table.deltas)[:, None]
    if not np.all(np.isfinite(table.omega)) or np.any(
            table.omega > bound * (1 + LINEAR_RECHECK) + 1e-12):
        return Finding(Verdict.INCONCLUSIVE,
                       f"cannot tell: the block is linear with A Hurwitz (gain {gamma:.4g}) "
                       f"but a simulation exceeds γ δ", metrics,
                       evidence.model_copy(update={
                           "reason": "a paired simulation exceeds the linear gain",
                           "simulated": None}))
    for d in table.deltas:
        metrics[f"phi_tilde({d:g})"] = gamma * d
    return Finding(Verdict.PROVED,
                   f"incrementally stable: the block is linear with A Hurwitz, so "
                   f"‖Δu‖ <= γ δ with γ = ‖h‖₁ = {gamma:.4g} (the induced sup-norm gain); "
                   f"{table.trajectories} paired simulations stay below it", metrics,
                   evidence)
