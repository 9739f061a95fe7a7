"""Stable coprime factors of the nominal loop and the controller family C(λ).

For P₀ = b/a and C₀ = n_c/d_c with φ = a d_c + b n_c Hurwitz and a Hurwitz m with
deg m = deg a: U = b/m, V = a/m, N = n_c m/φ, D = d_c m/φ, so that U N + V D = 1
(docs/lambda-program.md §1).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from nlverify.errors import ModelError
from nlverify.youla.transfer import Rational

BEZOUT_TOLERANCE = 1e-9


@dataclasses.dataclass(frozen=True, eq=False)
class CoprimeFactors:
    """P₀ = U/V, C₀ = N/D with U N + V D = 1, all four stable."""

    P0: Rational
    C0: Rational
    U: Rational
    V: Rational
    N: Rational
    D: Rational
    phi: np.ndarray  # closed-loop characteristic polynomial a d_c + b n_c
    m: np.ndarray  # the Hurwitz polynomial of the plant factors
    bezout_residual: float  # max |U N + V D − 1| on the frequency grid

    def controller(self, Q: Rational) -> Rational:
        """C = (N + V Q)/(D − U Q), written over polynomials without cancellation.

        With Q = q_n/q_d: C = (n_c m² q_d + a φ q_n)/(d_c m² q_d − b φ q_n).
        """
        b, a = self.P0.num, self.P0.den
        n_c, d_c = self.C0.num, self.C0.den
        m2 = np.polymul(self.m, self.m)
        num = np.polyadd(np.polymul(np.polymul(n_c, m2), Q.den),
                         np.polymul(np.polymul(a, self.phi), Q.num))
        den: np.ndarray = np.polysub(np.polymul(np.polymul(d_c, m2), Q.den),
                         np.polymul(np.polymul(b, self.phi), Q.num))
        return Rational(num, den)


def frequency_grid(*systems: Rational, points: int = 400) -> np.ndarray:
    """Frequencies (rad/s) from 1e-3 below the slowest to 1e3 above the fastest pole or zero."""
    roots = np.concatenate([np.concatenate([np.roots(g.num) if g.num.size > 1 else [],
                                            np.roots(g.den) if g.den.size > 1 else []])
                            for g in systems] or [np.zeros(0)])
    mags = np.abs(roots[np.abs(roots) > 0]) if roots.size else np.zeros(0)
    low = 1e-3 * (mags.min() if mags.size else 1.0)
    high = 1e3 * (mags.max() if mags.size else 1.0)
    return np.concatenate([[0.0], np.logspace(np.log10(low), np.log10(high), points)])


def default_m(a: np.ndarray) -> np.ndarray:
    """A Hurwitz m with deg m = deg a: the roots of a reflected into Re s < 0, those
    within 0.1·max(1, |root|) of the imaginary axis (integrators, lightly damped
    modes) moved to Re s = −max(1, |root|), so that V = a/m is well scaled."""
    roots = np.roots(a) if a.size > 1 else np.zeros(0)
    scale = np.maximum(1.0, np.abs(roots))
    re = -np.abs(roots.real)
    re = np.where(-re < 0.1 * scale, -scale, re)
    return np.real(np.poly(re + 1j * roots.imag)) if roots.size else np.ones(1)


def coprime_factors(P0: Rational, C0: Rational, m: Sequence[float] | None = None
                    ) -> CoprimeFactors:
    """The factors of the nominal loop, with the Bezout identity and stability checked.

    Raises
    ------
    ModelError
        When P₀ or C₀ is improper, C₀ does not stabilize P₀ (φ not Hurwitz), or the
        identity or a factor's stability fails numerically.
    """
    if not P0.proper:
        raise ModelError("P0 is improper (numerator degree above the denominator's)",
                         field="lambda_program.P0")
    if not C0.proper:
        raise ModelError("C0 is improper (numerator degree above the denominator's)",
                         field="lambda_program.C0")
    b, a = P0.num, P0.den
    n_c, d_c = C0.num, C0.den
    phi = np.polyadd(np.polymul(a, d_c), np.polymul(b, n_c))
    loop_poles = np.roots(phi) if np.trim_zeros(phi, "f").size > 1 else np.zeros(0)
    if loop_poles.size and np.max(loop_poles.real) >= 0:
        listed = ", ".join(f"{p.real:.4g}{p.imag:+.4g}j" for p in loop_poles)
        raise ModelError(f"C0 does not stabilize P0: the roots of a d_c + b n_c are {listed}; "
                         "the factorization needs a stabilizing C0", field="lambda_program.C0")
    if abs(np.trim_zeros(phi, "f")[0]) < 1e-12 * max(1.0, float(np.max(np.abs(phi)))):
        raise ModelError("the loop P0, C0 is ill posed (1 + P0 C0 = 0 at s = ∞)",
                         field="lambda_program.C0")
    mm = default_m(a) if m is None else np.asarray(m, dtype=float)
    if mm.size != a.size or (mm.size > 1 and np.max(np.roots(mm).real) >= 0):
        raise ModelError(f"m must be Hurwitz of degree {a.size - 1} (the degree of P0's "
                         "denominator)", field="lambda_program.m")
    factors = dict(U=Rational(b, mm), V=Rational(a, mm), N=Rational(np.polymul(n_c, mm), phi),
                   D=Rational(np.polymul(d_c, mm), phi))
    for name, g in factors.items():
        if not (g.proper and g.stable()):
            raise ModelError(f"the factor {name} is not proper and stable (poles "
                             f"{np.round(g.poles, 6).tolist()})", field="lambda_program")
    U, V, N, D = factors["U"], factors["V"], factors["N"], factors["D"]
    s = 1j * frequency_grid(P0, C0, U, V, N, D)
    residual = float(np.max(np.abs(U(s) * N(s) + V(s) * D(s) - 1.0)))
    if residual > BEZOUT_TOLERANCE:
        raise ModelError(f"the Bezout identity U N + V D = 1 fails numerically (residual "
                         f"{residual:.2e} > {BEZOUT_TOLERANCE:g} on the frequency grid); the "
                         "loop is too badly conditioned", field="lambda_program")
    return CoprimeFactors(P0, C0, U, V, N, D, phi, mm, residual)


def combination(basis: Sequence[Rational], lam: Sequence[float] | np.ndarray) -> Rational:
    """Q_c = Σ λᵢ Q_ci."""
    total = Rational.constant(0.0)
    for q, weight in zip(basis, lam, strict=True):
        if weight != 0.0:
            total = total + q.scaled(float(weight))
    return total
