"""Quadratic Lyapunov functions of linear(ized) loops: the Lyapunov equation (scipy), the
decay-rate LMI and a common quadratic function of a polytope of matrices (cvxpy).

Every certificate is re-verified in rationals: P ≻ 0 and −(AᵀP + PA) − 2αP ⪰ 0 for the
exact binary values of A, so the rate reported is one that holds.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from fractions import Fraction

import numpy as np

from nlverify.certify import exact
from nlverify.certify.solver import OPTIMAL, solve


@dataclasses.dataclass(frozen=True)
class LinearCertificate:
    """V = xᵀPx with V' ≤ −2·rate·V for every matrix given (rate NaN: none certified)."""

    P: np.ndarray | None
    rate: float
    status: str
    verified: bool
    reason: str
    solve_time_s: float = 0.0
    steps: int = 0

    @property
    def proved(self) -> bool:
        return self.verified and self.rate > 0


def certified_rate(matrices: Sequence[np.ndarray], P: np.ndarray) -> tuple[float, str]:
    """The largest α (rounded down) with −(AᵀP + PA) − 2αP ⪰ 0 for every A, checked exactly;
    NaN with the reason when P is not positive definite or no α > 0 holds."""
    import scipy.linalg as sla

    p = exact.rational_matrix(P, symmetric=True)
    if not exact.is_psd(p, strict=True):
        return float("nan"), "P is not positive definite in exact arithmetic"
    pf = exact.to_float(p)
    alphas = []
    for a in matrices:
        lyap = -(a.T @ pf + pf @ a)
        alphas.append(float(sla.eigh(lyap, 2 * pf, eigvals_only=True)[0]))
    alpha = min(alphas)
    if not np.isfinite(alpha) or alpha <= 0:
        return float("nan"), "AᵀP + PA is not negative definite"
    for shrink in (1e-12, 1e-9, 1e-6, 1e-3):
        candidate = exact.rational(alpha * (1 - shrink))
        if all(_holds(a, p, candidate) for a in matrices):
            return float(candidate), ""
    return float("nan"), "the LMI does not hold exactly for the rounded P"


def _holds(a: np.ndarray, p: exact.RationalMatrix, alpha: Fraction) -> bool:
    ar = [[exact.exact(v) for v in row] for row in a]
    pa = exact.matmul(p, ar)
    lhs = exact.add((Fraction(-1), exact.transpose(pa)), (Fraction(-1), pa), (-2 * alpha, p))
    return exact.is_psd(lhs)


def lyapunov_equation(a: np.ndarray) -> LinearCertificate:
    """P̄ from AᵀP̄ + P̄A + I = 0 (scipy), with the decay rate it certifies."""
    import scipy.linalg as sla

    started = time.perf_counter()
    if np.max(np.linalg.eigvals(a).real) >= 0:
        return LinearCertificate(None, float("nan"), "not_hurwitz", False,
                                 "A has an eigenvalue with nonnegative real part", 0.0)
    P = sla.solve_continuous_lyapunov(a.T, -np.eye(len(a)))
    P = (P + P.T) / 2
    rate, reason = certified_rate([a], P)
    return LinearCertificate(P, rate, "solved", np.isfinite(rate), reason,
                             time.perf_counter() - started)


class _RateLMI:
    """P ⪰ I, AᵀP + PA + 2αP ⪯ −I for every A, α a cvxpy Parameter so that the bisection
    re-solves without recompiling (scale-free: any strict solution scales to this one)."""

    def __init__(self, matrices: Sequence[np.ndarray]) -> None:
        import cvxpy as cp

        n = len(matrices[0])
        self.alpha = cp.Parameter(nonneg=True)
        self.P = cp.Variable((n, n), symmetric=True)
        constraints = [self.P >> np.eye(n)]
        for a in matrices:
            constraints.append(a.T @ self.P + self.P @ a + 2 * self.alpha * self.P
                               << -np.eye(n))
        self.problem = cp.Problem(cp.Minimize(0), constraints)

    def __call__(self, alpha: float) -> tuple[str, np.ndarray | None]:
        self.alpha.value = alpha
        status = solve(self.problem)
        return status, (np.asarray(self.P.value) if status == OPTIMAL else None)


def decay_rate(matrices: Sequence[np.ndarray], tolerance: float = 1e-3, max_steps: int = 40
               ) -> LinearCertificate:
    """The largest common decay rate α by bisection on the LMI, each step a cvxpy SDP;
    infeasible at α = 0: no common quadratic Lyapunov function exists."""
    started = time.perf_counter()
    lmi = _RateLMI(matrices)
    status, P = lmi(0.0)
    if P is None:
        return LinearCertificate(None, float("nan"), status, False,
                                 f"the LMI is {status} at rate 0 (solver status {status})",
                                 time.perf_counter() - started, 1)
    hi = min(-float(np.max(np.linalg.eigvals(a).real)) for a in matrices)
    lo, best, steps = 0.0, P, 1
    while hi - lo > tolerance * max(hi, 1e-12) and steps < max_steps:
        mid = (lo + hi) / 2
        _, P_mid = lmi(mid)
        steps += 1
        if P_mid is not None:
            lo, best = mid, P_mid
        else:
            hi = mid
    best = best / np.max(np.linalg.eigvalsh(best))  # shown and stored with λ_max(P) = 1
    rate, reason = certified_rate(matrices, best)
    return LinearCertificate(best, rate, OPTIMAL, np.isfinite(rate), reason,
                             time.perf_counter() - started, steps)
