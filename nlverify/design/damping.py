"""The nonlinear-damping controller of report §2.3.3.

With u = −β⁻¹(x)(α(x) + Kξ) + v the loop reads

    ξ̇ = (A − BK)ξ + d₄ + B β_d(x, d)(Δ(x, d) + v),
    Δ(x, d) = (α_d(x, d) + Kξ)/β_d(x, d) − (α(x) + Kξ)/β(x)

(α_d includes the actuator disturbance as β_d u1), and v = −δ sgn β · sgn(ξᵀP̄B) φ_Δ(x)
with |Δ| ≤ φ_Δ on the disturbance box makes ξᵀP̄B β_d (Δ + v) ≤ |β_d||ξᵀP̄B|(|Δ| − δφ_Δ)
≤ 0 for δ ≥ 1, so that V = ξᵀP̄ξ has
V̇ ≤ −ξᵀQξ + 2ξᵀP̄d₄: ξ → 0 when d₄ = 0, else ξ ends in a ball whose size d₄ sets.
"""

from __future__ import annotations

import dataclasses

import sympy as sp

from nlverify.design.bound import NoBound, lower_bound, magnitude_bound
from nlverify.design.form import CanonicalPlant
from nlverify.design.gain import LinearDesign
from nlverify.design.verify import BoundCheck, SignCheck, check_beta_sign, check_bound
from nlverify.errors import ModelError

MARGIN = sp.Rational(1, 10**9)
"""φ_Δ as written is (1 + MARGIN) times the constructed bound: it covers the rounding of
floating-point evaluation (and of coefficients without an exact decimal)."""


@dataclasses.dataclass(frozen=True)
class DampingDesign:
    """The designed controller and what it rests on (expressions in the plant states)."""

    plant: CanonicalPlant
    linear: LinearDesign
    delta_expr: sp.Expr  # Δ(x, d)
    phi: sp.Expr  # φ_Δ(x) as written, margin included
    sign_beta: int
    beta_sign: SignCheck
    bound_check: BoundCheck
    d4_bound: tuple[sp.Expr, ...]  # sup |d₄_i| over the box
    u: sp.Expr  # the control law, with the gain symbol δ

    def u_nominal(self, delta: sp.Symbol) -> sp.Expr:
        """The law with δ = 0: feedback linearization without damping."""
        return self.u.xreplace({delta: sp.Integer(0)})


def design_damping(plant: CanonicalPlant, linear: LinearDesign, delta: sp.Symbol,
                   samples: int = 4000, seed: int = 0) -> DampingDesign:
    """Build Δ, its bound φ_Δ (checked) and the damping law u for a canonical plant.

    Raises
    ------
    ModelError
        When β may vanish or change sign, or no bound φ_Δ can be constructed.
    """
    K = [sp.Rational(repr(float(k))) for k in linear.K]
    PB = [sp.Rational(repr(float(p))) for p in linear.PB]
    xi = plant.xi
    Kxi = sp.Add(*[k * e for k, e in zip(K, xi, strict=True)])
    box = dict(zip(plant.w, plant.w_bound, strict=True))
    beta_sign = check_beta_sign(plant, samples, seed)
    sign_beta = beta_sign.sign
    # u1 is inside α_d already (the form reads the plant with u + u1 for u)
    # One fraction over β β_d, written by hand: sp.together would clear the decimals of K
    # into large integers.
    if plant.beta_d == plant.beta:
        numerator, denominator = sp.expand(plant.alpha_d - plant.alpha), plant.beta
    else:
        numerator = sp.expand((plant.alpha_d + Kxi) * plant.beta
                              - (plant.alpha + Kxi) * plant.beta_d)
        denominator = plant.beta * plant.beta_d
    delta_expr = numerator / denominator
    try:
        # no disturbance reaches Δ (numerator 0): nothing to bound, whatever β is
        phi0 = magnitude_bound(numerator, box) / lower_bound(denominator, box) \
            if box and numerator != 0 else sp.Integer(0)
        d4_bound = tuple(magnitude_bound(e, box) if box else sp.Integer(0)
                         for e in plant.d4)
    except NoBound as exc:
        raise ModelError(f"no bounding function φ_Δ of the mismatch Δ = {delta_expr} can be "
                         f"built over the disturbance box: {exc.why}: {exc.term}",
                         field="plant.dynamics") from None
    phi = (1 + MARGIN) * phi0
    sgn_xi = sp.sign(sp.Add(*[p * e for p, e in zip(PB, xi, strict=True)]))
    u = -(plant.alpha + Kxi) / plant.beta - delta * sign_beta * sgn_xi * phi
    bound_check = check_bound(plant, delta_expr, phi, samples, seed)
    return DampingDesign(plant, linear, delta_expr, phi, sign_beta, beta_sign, bound_check,
                         d4_bound, u)

