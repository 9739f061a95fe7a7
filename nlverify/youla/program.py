"""The λ program and its convex–concave procedure (docs/lambda-program.md §3–4).

    minimize    ‖D ξ − Σ λᵢ U Q_ci ξ‖₂ on [0, T]
    subject to  ‖λ‖₁ ≤ 1/γ                                   (small gain)
                ‖η₁‖_[0,t] ≤ γ ‖η₂(λ)‖_[0,t]  at every checkpoint t   (consistency)

The consistency constraints are reverse-convex. At an iterate λₖ each is replaced by
⟨η₂(λ), η₂(λₖ)⟩_t / ‖η₂(λₖ)‖_t ≥ ‖η₁‖_t / γ, which implies it (Cauchy–Schwarz), so every
iterate is feasible for the original constraints; each step is an SOCP (Clarabel).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence

import numpy as np

from nlverify.errors import is_solver_panic
from nlverify.youla.signals import ProgramSignals, trapezoid_weights, truncated_norm

MARGIN = 1e-7  # the linearized constraints are tightened by this relative amount
PROOF_MARGIN = 1e-9  # infeasibility is claimed only beyond this relative gap


@dataclasses.dataclass(frozen=True)
class Iteration:
    """One iterate: its exact objective, the solver's status, whether it was kept."""

    lam: tuple[float, ...]
    objective: float
    status: str
    accepted: bool
    solve_time_s: float


@dataclasses.dataclass(frozen=True)
class Checkpoint:
    """A checkpoint t: ‖η₁‖_t, γ‖η₂(λ*)‖_t, and the largest γ‖η₂(λ)‖_t over ‖λ‖₁ ≤ 1/γ
    (a convex function of λ: attained at a vertex ±eᵢ/γ of the ball)."""

    t: float
    eta1_norm: float
    gamma_eta2_norm: float
    reachable: float

    @property
    def satisfied(self) -> bool:
        return self.eta1_norm <= self.gamma_eta2_norm


@dataclasses.dataclass(frozen=True, eq=False)
class ProgramSolution:
    """The outcome: ``status`` is solved, infeasible (``failing`` names the checkpoint
    no admissible λ can satisfy), no_start or solver_failed (``reason`` says why)."""

    status: str
    lam: np.ndarray
    objective_0: float
    objective: float
    budget: float
    iterations: tuple[Iteration, ...]
    checkpoints: tuple[Checkpoint, ...]
    failing: Checkpoint | None
    reason: str


class _Problem:
    """The data of the program in reduced form (QR of the tracking map)."""

    def __init__(self, s: ProgramSignals, gamma: float, checkpoints: Sequence[float],
                 horizon: float) -> None:
        self.gamma = gamma
        self.k = s.eta2_basis.shape[1]
        self.times = tuple(float(c) for c in checkpoints)
        roots = [np.sqrt(trapezoid_weights(s.t, c)) for c in self.times]
        self.E0 = np.stack([r * s.eta2_0 for r in roots])            # (n_c, n)
        self.EB = np.stack([r[:, None] * s.eta2_basis for r in roots])  # (n_c, n, k)
        self.eta1 = np.array([truncated_norm(s.eta1, r * r) for r in roots])
        w = np.sqrt(trapezoid_weights(s.t, horizon))
        Q, self.R = np.linalg.qr(w[:, None] * s.track_basis)
        r0 = w * s.track_0
        self.z = Q.T @ r0
        self.rest = float(np.linalg.norm(r0 - Q @ self.z))

    def eta2_norms(self, lam: np.ndarray) -> np.ndarray:
        return np.linalg.norm(self.E0 + self.EB @ lam, axis=1)

    def objective(self, lam: np.ndarray) -> float:
        return float(np.hypot(np.linalg.norm(self.z - self.R @ lam), self.rest))

    def feasible(self, lam: np.ndarray, margin: float = 0.0) -> bool:
        return bool(np.all(self.gamma * self.eta2_norms(lam) >= self.eta1 * (1 + margin)))

    def vertices(self, radius: float) -> np.ndarray:
        eye = np.eye(self.k) * radius
        return np.vstack([eye, -eye])


def _checkpoints(p: _Problem, lam: np.ndarray) -> tuple[Checkpoint, ...]:
    reach = np.max([p.eta2_norms(v) for v in p.vertices(1 / p.gamma)], axis=0)
    at = p.eta2_norms(lam)
    return tuple(Checkpoint(t, float(e), float(p.gamma * a), float(p.gamma * r))
                 for t, e, a, r in zip(p.times, p.eta1, at, reach, strict=True))


def _solve_step(p: _Problem, lam_k: np.ndarray, budget: float
                ) -> tuple[np.ndarray | None, str, float]:
    import cvxpy as cp

    e = p.E0 + p.EB @ lam_k
    size = np.linalg.norm(e, axis=1, keepdims=True)
    # A checkpoint where η₂(λₖ) = 0 is admissible only with η₁ = 0 there: 0 ≥ 0 holds.
    g = np.divide(e, size, out=np.zeros_like(e), where=size > 0)
    a = np.einsum("cn,cnk->ck", g, p.EB)
    b = np.einsum("cn,cn->c", g, p.E0)
    lam = cp.Variable(p.k)
    objective = cp.norm(cp.hstack([p.z - p.R @ lam, np.array([p.rest])]))
    constraints = [cp.norm1(lam) <= budget,
                   b + a @ lam >= p.eta1 * (1 + MARGIN) / p.gamma]
    problem = cp.Problem(cp.Minimize(objective), constraints)
    started = time.perf_counter()
    try:
        problem.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:
        return None, f"solver_error: {exc}", time.perf_counter() - started
    except BaseException as exc:
        if not is_solver_panic(exc):
            raise
        return None, f"solver_error: Clarabel failed ({exc})", time.perf_counter() - started
    elapsed = time.perf_counter() - started
    value = lam.value
    return (None if value is None else np.asarray(value, dtype=float)), str(problem.status), \
        elapsed


def solve_program(signals: ProgramSignals, gamma: float, checkpoints: Sequence[float],
                  horizon: float, budget: float, *, max_iterations: int = 30,
                  tolerance: float = 1e-6, min_improvement: float = 1e-6) -> ProgramSolution:
    """Run the convex–concave procedure from the best admissible start.

    Parameters
    ----------
    signals
        ξ, η₁, η₂(λ) and the tracking error's affine form on the log.
    gamma
        The gain bound ‖Q_p‖ < γ.
    checkpoints, horizon
        The times of the consistency constraints; the end of the objective's interval.
    budget
        The ℓ₁ bound on λ the solver enforces (1/γ, or less where the basis norms round
        above 1).
    max_iterations, tolerance
        The procedure stops when the objective improves by less than ``tolerance``
        (relative) or after ``max_iterations`` steps.
    min_improvement
        A relative improvement on λ = 0 below this keeps λ* = 0 (C₀ itself).
    """
    p = _Problem(signals, gamma, checkpoints, horizon)
    zero = np.zeros(p.k)
    objective_0 = p.objective(zero)
    starts = [zero, *p.vertices(budget)]
    admissible = [v for v in starts if p.feasible(v, MARGIN)]
    if not admissible:
        return _no_start(p, objective_0, budget)
    lam = min(admissible, key=p.objective)
    current = p.objective(lam)
    history = [Iteration(tuple(lam.tolist()), current, "start", True, 0.0)]
    status, reason = "solved", "the objective stopped improving"
    for _ in range(max_iterations):
        step, solver_status, elapsed = _solve_step(p, lam, budget)
        if step is None or solver_status not in ("optimal", "optimal_inaccurate"):
            history.append(Iteration(tuple(lam.tolist()), current, solver_status, False,
                                     elapsed))
            if len(history) == 2:
                status = "solver_failed"
            reason = f"the solver answered {solver_status}"
            break
        value = p.objective(step)
        feasible = p.feasible(step) and np.sum(np.abs(step)) <= 1 / gamma
        keep = feasible and value <= current
        history.append(Iteration(tuple(step.tolist()), value, solver_status, keep, elapsed))
        if not feasible:
            reason = ("the solver's step was not feasible for the original constraints "
                      "(solver tolerance); the last feasible iterate is kept")
            break
        if not keep:
            reason = "the objective stopped improving (the step's was not lower)"
            break
        improvement = current - value
        lam, current = step, value
        if improvement <= tolerance * max(current, 1e-300):
            break
    else:
        reason = f"stopped after {max_iterations} iterations"
    if status == "solved" and p.feasible(zero) and \
            objective_0 - current <= min_improvement * objective_0:
        lam, current = zero, objective_0
        reason = (f"no admissible λ improves on λ = 0 by more than {min_improvement:g} "
                  f"(relative; ‖λ‖₁ ≤ {budget:.3g}): λ* = 0, C(λ*) = C0")
    return ProgramSolution(status, lam, objective_0, current, budget, tuple(history),
                           _checkpoints(p, lam), None, reason)


def _no_start(p: _Problem, objective_0: float, budget: float) -> ProgramSolution:
    """No admissible start: infeasible where one checkpoint fails at every vertex of
    the ℓ₁ ball (its reachable maximum), else undecided."""
    zero = np.zeros(p.k)
    checks = _checkpoints(p, zero)
    failing = next((c for c in checks if c.reachable < c.eta1_norm * (1 - PROOF_MARGIN)),
                   None)
    if failing is not None:
        reason = (f"no λ with ‖λ‖₁ ≤ 1/γ is consistent with the data: at t = {failing.t:g}, "
                  f"max γ‖η₂(λ)‖ = {failing.reachable:.6g} < ‖η₁‖ = {failing.eta1_norm:.6g}")
        return ProgramSolution("infeasible", zero, objective_0, objective_0, budget, (),
                               checks, failing, reason)
    return ProgramSolution("no_start", zero, objective_0, objective_0, budget, (), checks,
                           None, "neither λ = 0 nor a vertex of the ℓ₁ ball satisfies every "
                           "checkpoint, and no single checkpoint is unreachable")
