"""Taylor models of a non-polynomial loop on a box: polynomials with uncertain coefficients.

Each right-hand side, expanded, is p(z) + Σ_μ μ(z)·G_μ(z): p and the monomials μ are
polynomial in the variables z (the centred states ξ = x − x*, and the disturbances w where
the loop keeps them), and each G_μ collects the non-polynomial factors (sin, tanh, exp,
sqrt, 1/(...), ...) that μ multiplies. G_μ is replaced by its Taylor polynomial of order
k_μ at z = 0 plus the Lagrange remainder

    G_μ(z) = Σ_{|α| ≤ k} D^α G_μ(0)/α! z^α + Σ_{|α| = k+1} D^α G_μ(θz)/α! z^α,  θ ∈ (0, 1),

and each remainder coefficient D^α G_μ(θz)/α! is enclosed over the box R (which holds 0,
so θz ∈ R for z ∈ R) with python-flint arb (:mod:`nlverify.expr.enclosure`, on sub-boxes
whose hull is taken) as m_α ± r_α. The model is

    f(z) = p(z) + Σ_μ μ(z)·[T_μ(z) + Σ_α (m_α + δ_α) z^α],   |δ_α| ≤ r_α,

an identity that holds at every z ∈ R for some δ(z) in the box (the true coefficient), so
a polynomial inequality proved for every δ of the box holds for the true loop on R. The
remainders vanish at z = 0 to order k_μ + 1: x* stays an equilibrium of every member of
the model. k_μ is the largest order whose terms μ·z^α stay within the model's degree
(at least 0). Only smooth functions (the function registry's declaration) are expanded,
and only where every Taylor coefficient at 0 is rational.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Mapping, Sequence
from fractions import Fraction

import sympy as sp

from nlverify.certify import exact
from nlverify.certify.polynomial import is_polynomial
from nlverify.expr.enclosure import Interval, NoInterval, compile_enclosure
from nlverify.expr.functions import is_smooth

_MAX_COEFFICIENTS = 6  # 2^6 vertex programs at most
_SUB_BOXES = 64  # the remainder's enclosure: the hull over this many sub-boxes of R


class NoModel(Exception):  # noqa: N818 - an outcome, like NoInterval
    """No Taylor model on this box; the message says why."""


@dataclasses.dataclass(frozen=True)
class TaylorModel:
    """The polynomial model of a loop on a box: ``rhs`` over (z, δ), |δ_j| ≤ ``bounds[j]``."""

    variables: tuple[sp.Symbol, ...]
    rhs: tuple[sp.Expr, ...]
    coefficients: tuple[sp.Symbol, ...]
    bounds: tuple[Fraction, ...]
    remainders: tuple[str, ...]  # per coefficient, where it sits, in words

    def vertices(self) -> list[tuple[str, tuple[sp.Expr, ...]]]:
        """The model at each vertex of the box of δ, labelled by its signs: where a
        condition is affine in δ, it holds for every δ of the box when it holds at every
        vertex."""
        out = []
        for signs in itertools.product((1, -1), repeat=len(self.coefficients)):
            values = {d: sp.Rational(s) * _rational(b)
                      for d, s, b in zip(self.coefficients, signs, self.bounds, strict=True)}
            label = "remainder coefficients at m " + " ".join(
                "+r" if s > 0 else "-r" for s in signs) if signs else "polynomial"
            out.append((label, tuple(sp.expand(e.xreplace(values)) for e in self.rhs)))
        return out


def taylor_model(rhs: Sequence[sp.Expr], variables: Sequence[sp.Symbol],
                 box: Mapping[sp.Symbol, tuple[Fraction, Fraction]], degree: int,
                 names: Sequence[str]) -> TaylorModel:
    """The Taylor model of ``rhs`` (one expression per state, named by ``names``) over
    ``box`` (a centred range per variable, holding 0), of the given degree.

    Raises
    ------
    NoModel
        A non-smooth function, an irrational Taylor coefficient, a remainder with no
        enclosure on the box, or more uncertain coefficients than the vertex programs allow.
    """
    variables = tuple(variables)
    coefficients: list[sp.Symbol] = []
    bounds: list[Fraction] = []
    remainders: list[str] = []
    out = []
    for name, e in zip(names, rhs, strict=True):
        polynomial, groups = _split(e, variables)
        model = polynomial
        for monomial, G in groups.items():
            if not is_smooth(G):
                raise NoModel(f"{name}': {G} is not smooth (a kink or a jump): no Taylor "
                              "model; its pieces are not split here")
            own = tuple(v for v in variables if v in G.free_symbols)
            order = max(0, degree - sum(monomial) - 1)
            mu = sp.Mul(*[v ** k for v, k in zip(variables, monomial, strict=True)])
            terms = [_taylor_term(G, own, alpha) for alpha in _exponents(len(own), order)]
            for alpha in _exponents(len(own), order + 1, exact_degree=True):
                lo, hi = _remainder(G, own, alpha, box)
                mid = exact.rational(float((lo + hi) / 2))
                radius = Fraction(exact.up(max(hi - mid, mid - lo)))
                power = sp.Mul(*[v ** k for v, k in zip(own, alpha, strict=True)])
                term = _rational(mid)
                if radius > 0:
                    delta = sp.Dummy(f"delta{len(coefficients) + 1}")
                    coefficients.append(delta)
                    bounds.append(radius)
                    remainders.append(f"{name}': the factor {G} of {mu} at {power}, "
                                      f"coefficient in [{float(lo):.6g}, {float(hi):.6g}]")
                    term = term + delta
                terms.append(term * power)
            model = model + mu * sp.Add(*terms)
        out.append(_rational_polynomial(sp.expand(model), (*variables, *coefficients), name))
    if len(coefficients) > _MAX_COEFFICIENTS:
        raise NoModel(f"{len(coefficients)} remainder coefficients; at most "
                      f"{_MAX_COEFFICIENTS} (2^{_MAX_COEFFICIENTS} vertex programs): lower "
                      "taylor_degree or the number of non-polynomial terms")
    return TaylorModel(variables, tuple(out), tuple(coefficients), tuple(bounds),
                       tuple(remainders))


def _split(e: sp.Expr, variables: tuple[sp.Symbol, ...]
           ) -> tuple[sp.Expr, dict[tuple[int, ...], sp.Expr]]:
    """e = p + Σ_μ μ·G_μ: the polynomial part and, per monomial μ (exponents), the
    non-polynomial factors it multiplies."""
    polynomial: sp.Expr = sp.Integer(0)
    groups: dict[tuple[int, ...], sp.Expr] = {}
    for term in sp.Add.make_args(sp.expand(e)):
        plain: list[sp.Expr] = []
        other: list[sp.Expr] = []
        for factor in sp.Mul.make_args(term):
            (plain if factor.is_number or is_polynomial(factor, variables) else other
             ).append(factor)
        if not other:
            polynomial += term
            continue
        for monomial, c in sp.Poly(sp.Mul(*plain), *variables).terms():
            groups[monomial] = groups.get(monomial, sp.Integer(0)) + c * sp.Mul(*other)
    return polynomial, groups


def _exponents(n: int, order: int, exact_degree: bool = False) -> list[tuple[int, ...]]:
    """The exponents α of n variables with |α| ≤ order (or = order)."""
    return [a for a in itertools.product(range(order + 1), repeat=n)
            if (sum(a) == order if exact_degree else sum(a) <= order)]


def _derivative(G: sp.Expr, own: tuple[sp.Symbol, ...], alpha: tuple[int, ...]) -> sp.Expr:
    """D^α G / α!."""
    d = G
    for v, k in zip(own, alpha, strict=True):
        if k:
            d = sp.diff(d, v, k)
    return d / sp.Integer(math.prod(math.factorial(k) for k in alpha))


def _taylor_term(G: sp.Expr, own: tuple[sp.Symbol, ...], alpha: tuple[int, ...]) -> sp.Expr:
    at = _derivative(G, own, alpha).xreplace({v: sp.S.Zero for v in own})
    return at * sp.Mul(
        *[v ** k for v, k in zip(own, alpha, strict=True)])


def _remainder(G: sp.Expr, own: tuple[sp.Symbol, ...], alpha: tuple[int, ...],
               box: Mapping[sp.Symbol, tuple[Fraction, Fraction]]) -> tuple[Fraction, Fraction]:
    """[lo, hi] ⊇ {D^α G(z)/α! : z ∈ box}, the hull of arb enclosures over sub-boxes."""
    d = _derivative(G, own, alpha)
    try:
        evaluate = compile_enclosure(d, own)
    except NoInterval as exc:
        raise NoModel(f"the remainder of {G} has no enclosure: {exc}") from exc
    splits = max(1, int(round(_SUB_BOXES ** (1 / max(1, len(own))))))
    axes = [[(lo + (hi - lo) * Fraction(k, splits), lo + (hi - lo) * Fraction(k + 1, splits))
             for k in range(splits)] for lo, hi in (box[v] for v in own)]
    lo_all: Fraction | None = None
    hi_all: Fraction | None = None
    for cell in itertools.product(*axes):
        try:
            value = evaluate([Interval.of(a, b) for a, b in cell])
        except NoInterval as exc:
            raise NoModel(f"the remainder of {G} has no enclosure on the region: {exc}"
                          ) from exc
        lo, hi = value.fractions
        lo_all = lo if lo_all is None else min(lo_all, lo)
        hi_all = hi if hi_all is None else max(hi_all, hi)
    assert lo_all is not None and hi_all is not None
    return lo_all, hi_all


def _rational(q: Fraction) -> sp.Rational:
    return sp.Rational(q.numerator, q.denominator)


def _rational_polynomial(e: sp.Expr, variables: tuple[sp.Symbol, ...], name: str) -> sp.Expr:
    """e itself when it is a polynomial with rational coefficients, else NoModel."""
    for c in sp.Poly(e, *variables).coeffs():  # sympy numbers (Poly converts from its domain)
        if not c.is_Rational:
            raise NoModel(f"{name}': the Taylor coefficient {c} at x* is irrational; the "
                          "exact re-check needs rational ones (an equilibrium where the "
                          "functions' derivatives are rational, such as 0)")
    return e
