"""Quadratic Lyapunov functions of a linear(ized) map z ↦ Az known only to an enclosure:
every true matrix lies within the exact entrywise radius R of the doubles A_m.

- The discrete Lyapunov equation AᵀPA − P = −I (scipy) and the decay-rate LMI
  AᵀPA ⪯ ρ²P, P ≻ 0 (cvxpy + Clarabel, bisection on ρ²) give a P; the contraction ρ is
  then re-verified in exact rationals for every matrix of the enclosure.
- An instability proof: P and σ ≥ 1 with AᵀPA − σ²P ≻ 0 for every matrix of the
  enclosure and zᵀPz > 0 for some z. Then ΔV = V(Az) − V(z) ≥ (σ² − 1)V(z) + c|z|² > 0
  wherever V ≥ 0, z ≠ 0, and the o(|z|²) of a nonlinear map does not change that near
  the fixed point: Chetaev's theorem for maps, orbits from arbitrarily close to the fixed
  point leave it. σ > 1 serves where σ = 1 cannot (two eigenvalues with λᵢλⱼ = 1 make
  the equation AᵀPA − P = I singular).

The enclosure enters through one margin: for A = A_m + E with |E| ≤ R entrywise,
‖AᵀPA − A_mᵀPA_m‖₂ ≤ 2‖E‖‖PA_m‖ + ‖E‖²‖P‖ ≤ δ = 2r‖PA_m‖_F + r²‖P‖_F with r = ‖R‖_F,
since the spectral norm is at most the Frobenius norm, and ‖E‖₂ ≤ ‖R‖₂. Each matrix
inequality is checked exactly at A_m with δ·I added on the side that needs it.
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings
from fractions import Fraction

import numpy as np

from nlverify.certify import exact
from nlverify.certify.solver import OPTIMAL, solve


@dataclasses.dataclass(frozen=True)
class Contraction:
    """V = zᵀPz with V(Az) ≤ ρ²V(z) for every A of the enclosure (ρ NaN: none verified)."""

    P: np.ndarray | None
    rho: float
    status: str
    reason: str = ""
    solve_time_s: float = 0.0

    @property
    def proved(self) -> bool:
        return bool(self.rho < 1)


def _stein(a: np.ndarray, q: np.ndarray) -> np.ndarray:
    """P with aᵀPa − P = −q (scipy); an ill-conditioned solve is not warned about, since
    whatever P it gives is checked exactly."""
    import scipy.linalg as sla

    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", sla.LinAlgWarning)
        return np.asarray(sla.solve_discrete_lyapunov(a.T, q))


def margin(mid: np.ndarray, radius: exact.RationalMatrix, p: exact.RationalMatrix
           ) -> Fraction:
    """δ ≥ ‖AᵀPA − A_mᵀPA_m‖₂ for every A within the radius of A_m (module docstring)."""
    a = [[exact.exact(v) for v in row] for row in mid]
    r = Fraction(exact.sqrt_up(sum((v * v for row in radius for v in row), Fraction(0))))
    pa = Fraction(exact.sqrt_up(sum((v * v for row in exact.matmul(p, a) for v in row),
                                    Fraction(0))))
    pf = Fraction(exact.sqrt_up(sum((v * v for row in p for v in row), Fraction(0))))
    return 2 * r * pa + r * r * pf


def _quadratic(mid: np.ndarray, p: exact.RationalMatrix) -> exact.RationalMatrix:
    a = [[exact.exact(v) for v in row] for row in mid]
    return exact.matmul(exact.transpose(a), exact.matmul(p, a))


def certified_rho(mid: np.ndarray, radius: exact.RationalMatrix, P: np.ndarray
                  ) -> tuple[float, str]:
    """The smallest ρ (rounded up) with AᵀPA ⪯ ρ²P for every A of the enclosure, checked
    exactly as ρ²P − A_mᵀPA_m − δI ⪰ 0; NaN with the reason when P is not positive
    definite or no ρ < 1 holds."""
    import scipy.linalg as sla

    p = exact.rational_matrix(P, symmetric=True)
    if not exact.is_psd(p, strict=True):
        return float("nan"), "P is not positive definite in exact arithmetic"
    delta = margin(mid, radius, p)
    apa = _quadratic(mid, p)
    pf = exact.to_float(p)
    top = float(sla.eigh(exact.to_float(apa) + float(delta) * np.eye(len(pf)), pf,
                         eigvals_only=True)[-1])
    if not np.isfinite(top) or top >= 1:
        return float("nan"), "AᵀPA ⪯ ρ²P holds for no ρ < 1 with this P"
    for grow in (1e-12, 1e-9, 1e-6, 1e-3):
        rho2 = exact.rational(top + grow * (1 - top))
        if rho2 >= 1:
            break
        lhs = exact.add((rho2, p), (Fraction(-1), apa), (-delta, exact.identity(len(p))))
        if exact.is_psd(lhs):
            return exact.sqrt_up(rho2), ""
    return float("nan"), "the contraction does not hold exactly for the rounded P"


def lyapunov_equation(mid: np.ndarray, radius: exact.RationalMatrix) -> Contraction:
    """P from AᵀPA − P = −I at A_m (scipy), with the ρ it certifies for the enclosure."""

    started = time.perf_counter()
    try:
        P = _stein(mid, np.eye(len(mid)))
    except (np.linalg.LinAlgError, ValueError):
        P = np.full(mid.shape, np.nan)
    P = (P + P.T) / 2
    if not np.isfinite(P).all():
        return Contraction(None, float("nan"), "singular",
                           "the Lyapunov equation A'PA - P = -I has no solution")
    P = P / np.max(np.abs(np.linalg.eigvalsh(P)))
    rho, reason = certified_rho(mid, radius, P)
    return Contraction(P, rho, "solved", reason, time.perf_counter() - started)


def decay_rate(mid: np.ndarray, radius: exact.RationalMatrix, tolerance: float = 1e-3,
               max_steps: int = 40) -> Contraction:
    """The smallest ρ with P ⪰ I, AᵀPA − ρ²P ⪯ −εI feasible at A_m (ε = 1 − ρ², which
    keeps the program scale-free and strict), by bisection on ρ² between the spectral
    radius² and 1, then re-verified for the enclosure."""
    import cvxpy as cp

    started = time.perf_counter()
    n = len(mid)
    rho2 = cp.Parameter(nonneg=True)
    slack = cp.Parameter(nonneg=True)
    P = cp.Variable((n, n), symmetric=True)
    problem = cp.Problem(cp.Minimize(0), [P >> np.eye(n),
                                          mid.T @ P @ mid - rho2 * P << -slack * np.eye(n)])

    def feasible(value: float) -> np.ndarray | None:
        rho2.value, slack.value = value, 1e-3 * (1 - value)
        return np.asarray(P.value) if solve(problem) == OPTIMAL else None

    lo = float(np.max(np.abs(np.linalg.eigvals(mid)))) ** 2
    hi = 1.0
    best = feasible(hi - 1e-3 * (hi - lo)) if lo < 1 else None
    if best is None:
        return Contraction(None, float("nan"), "infeasible",
                           "the decay-rate LMI is infeasible for every ρ < 1",
                           time.perf_counter() - started)
    hi = 1.0 - 1e-3 * (1.0 - lo)
    for _ in range(max_steps):
        if hi - lo <= tolerance * (1 - lo):
            break
        middle = (lo + hi) / 2
        found = feasible(middle)
        if found is not None:
            hi, best = middle, found
        else:
            lo = middle
    best = best / np.max(np.linalg.eigvalsh(best))  # stored with λ_max(P) = 1
    rho, reason = certified_rho(mid, radius, best)
    return Contraction(best, rho, OPTIMAL, reason, time.perf_counter() - started)


def instability(mid: np.ndarray, radius: exact.RationalMatrix) -> np.ndarray | None:
    """A rational z with zᵀPz > 0 for a P and σ ≥ 1 with AᵀPA − σ²P ≻ 0 for every A of the
    enclosure (an instability proof, module docstring), or None. P solves
    (A/σ)ᵀP(A/σ) − P = I at A_m (scipy), for σ = 1 or, where that equation is singular or
    the check fails, σ between 1 and the spectral radius: P is positive on the
    eigenvalues beyond σ."""

    n = len(mid)
    top = float(np.max(np.abs(np.linalg.eigvals(mid))))
    if not top > 1:
        return None
    for t in (0.0, 0.5, 0.25, 0.75):
        sigma2 = exact.rational(top ** (2 * t))
        if sigma2 < 1:
            continue
        scaled = mid / math.sqrt(float(sigma2))
        try:
            P = _stein(scaled, -np.eye(n))
        except (np.linalg.LinAlgError, ValueError):
            continue
        P = (P + P.T) / 2
        if not np.isfinite(P).all():
            continue
        values, vectors = np.linalg.eigh(P)
        if values[-1] <= 0:
            continue
        p = exact.rational_matrix(P / np.max(np.abs(values)), symmetric=True)
        delta = margin(mid, radius, p)
        lhs = exact.add((Fraction(1), _quadratic(mid, p)), (-sigma2, p),
                        (-delta, exact.identity(n)))
        z = [exact.rational(v) for v in vectors[:, -1]]
        if exact.is_psd(lhs, strict=True) and exact.quadratic_form(p, z) > 0:
            return np.array([float(v) for v in z])
    return None
