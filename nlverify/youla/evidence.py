"""The typed evidence of the λ program (kind ``lambda_program``)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict


class _Frozen(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class LambdaIteration(_Frozen):
    """One iterate of the convex–concave procedure (the first is the start)."""

    lam: list[float]
    objective: float
    status: str
    accepted: bool
    solve_time_s: float


class LambdaCheckpoint(_Frozen):
    """‖η₁‖_t against γ‖η₂(λ*)‖_t and the largest γ‖η₂(λ)‖_t any admissible λ reaches."""

    t: float
    eta1_norm: float
    gamma_eta2_norm: float
    reachable: float
    satisfied: bool


class LambdaProgramEvidence(_Frozen):
    """λ*, the small-gain margin, the iterations and the tracking errors.

    ``status``: solved, infeasible (``failing_checkpoint`` is the time no admissible λ
    satisfies), data_diverged (the spec's plant diverges under C0), no_start or
    solver_failed. Errors are ‖r − y‖₂ on [0, horizon];
    ``measured_*`` are None where the loop was not re-simulated (λ* = 0 or no solution).
    """

    kind: Literal["lambda_program"] = "lambda_program"
    status: str
    reason: str
    gamma: float
    budget: float
    lam: list[float]
    small_gain: float  # γ ‖λ*‖₁
    small_gain_certified: float  # γ Σ |λᵢ| ‖Q_ci‖∞ with the certified upper bounds
    basis_norms: list[float]  # certified upper bounds of ‖Q_ci‖∞
    bezout_residual: float
    iterations: list[LambdaIteration]
    checkpoints: list[LambdaCheckpoint]
    failing_checkpoint: float | None
    horizon: float
    predicted_error_c0: float | None  # None where no program was solved
    predicted_error: float | None
    measured_error_c0: float | None
    measured_error: float | None
    measured_escape_time: float | None
    nominal_stable: bool  # C(λ*) stabilizes P0 (its closed-loop poles, recomputed)
    controller: dict[str, list[float]]  # C(λ*) as num/den
    data: str  # "simulation" or the CSV file
    filtering: str
    simulation: str
    solve_time_s: float
