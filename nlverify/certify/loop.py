"""The closed loop as the certificates see it: autonomous, centred, piecewise polynomial.

From the built System: the free disturbances that the spec admits (bound > 0) become
variables of a box, absent ones are zero, generated ones (d' = −d) are states. The loop
is centred at its nominal equilibrium x* (w = 0), found by scipy's root finder from the
spec's initial state (not needed, nor imported, when the loop is at rest there) and kept
when the rational x* is an equilibrium exactly.
``sign(g)`` and ``|g|`` of polynomial g split the loop into polynomial pieces on which
σ g ≥ 0 (σ = ±1). The loop *switches* when anything in it is declared non-smooth
(:func:`nlverify.expr.functions.kinks`: max, min, sat, abs, sign, ...): its Jacobian is
then not one matrix, and :mod:`nlverify.certify.pieces` finds the pieces active at x*.
"""

from __future__ import annotations

import dataclasses
import itertools
import warnings
from collections.abc import Sequence
from fractions import Fraction

import numpy as np
import sympy as sp

from nlverify.certify import exact
from nlverify.certify.polynomial import exact_expr, is_polynomial
from nlverify.expr.compile import as_expr
from nlverify.expr.functions import kinks
from nlverify.expr.selection import switching_arguments
from nlverify.memo import ByIdentity
from nlverify.model.system import System, T

_MAX_SWITCHES = 4  # 2^4 polynomial pieces at most
_ROUNDINGS = (12, 9, 6)  # decimals of the root tried as exact equilibria


@dataclasses.dataclass(frozen=True)
class Piece:
    """One polynomial piece: the right-hand side where every σ_k g_k ≥ 0."""

    rhs: tuple[sp.Expr, ...]
    conditions: tuple[sp.Expr, ...]  # each ≥ 0 on the piece
    label: str  # the conditions in the loop's own coordinates


@dataclasses.dataclass(frozen=True)
class PlantMap:
    """An 𝓛(M, P, F) plant's change of coordinates: its outputs x = ψ(xp) (ψ = M⁻¹ in the
    plant's states xp) and xp = M(x); the absolute-stability certificates may work in x."""

    states: tuple[sp.Symbol, ...]  # xp
    outputs: tuple[sp.Expr, ...]  # ψ(xp)
    inputs: tuple[sp.Symbol, ...]  # x
    M: tuple[sp.Expr, ...]  # M(x)


@dataclasses.dataclass(frozen=True)
class CertLoop:
    """x' = f(x, w), |w_i| ≤ bound_i, in coordinates ξ = x − x* (named as the states)."""

    states: tuple[sp.Symbol, ...]
    w: tuple[sp.Symbol, ...]
    w_bound: tuple[Fraction, ...]
    rhs: tuple[sp.Expr, ...]  # of (ξ, w), exact rationals
    center: tuple[Fraction, ...]  # x*
    equilibrium: bool  # f(x*, 0) = 0 exactly
    found: bool  # x* is an equilibrium, exactly or to the root finder's tolerance
    pieces: tuple[Piece, ...] | None  # None: not piecewise polynomial
    why_not_polynomial: str
    x0: tuple[Fraction, ...]
    generated: tuple[int, ...]
    generated_bound: tuple[float, ...]
    switching: bool  # a kink (max, min, sat, abs, sign, ...) in the loop
    plant_map: PlantMap | None = None  # an 𝓛 plant whose outputs are a change of coordinates
    sampling: tuple[float, str] | None = None  # the controller's (rate_hz, method)

    @property
    def variables(self) -> tuple[sp.Symbol, ...]:
        return (*self.states, *self.w)

    @property
    def names(self) -> list[str]:
        return [s.name for s in self.states]


def autonomy_reason(system: System) -> str | None:
    """Why no certificate applies to this loop at all, or None (a sampled controller is
    no reason: :func:`sampled_reason` says which certificates it rules out)."""
    if any(expr.has(T) for expr in system.loop.rhs):
        return ("the loop is time-varying (the reference or a signal depends on t): the "
                "certificates need an autonomous loop")
    return None


def sampled_reason(cert_loop: CertLoop) -> str | None:
    """Why a certificate of continuous loops does not apply to this one (its controller
    is sampled), or None."""
    if cert_loop.sampling is None:
        return None
    rate, method = cert_loop.sampling
    return (f"the controller is sampled ({rate:g} Hz, {method}): this certificate is for "
            "continuous loops (the sampled loop has the linearization of its one-step "
            "map); remove controller.sampling to certify the continuous design")


@ByIdentity  # once per System: the lyapunov check asks when it is planned, vetted and run
def certification_loop(system: System) -> CertLoop:
    """Centre, substitute and split the system's closed loop (see the module docstring)."""
    loop = system.loop
    keep = [i for i, b in enumerate(loop.w_bound) if b > 0]
    zero = {s: sp.S.Zero for i, s in enumerate(loop.w) if i not in keep}
    w = tuple(loop.w[i] for i in keep)
    rhs = tuple(exact_expr(as_expr(e).xreplace(zero)) for e in loop.rhs)
    center, is_equilibrium, found = _equilibrium(system, rhs, w)
    shift = {s: s + sp.Rational(c.numerator, c.denominator)
             for s, c in zip(loop.states, center, strict=True) if c != 0}
    centred = tuple(sp.expand(e.xreplace(shift)) if shift else e for e in rhs)
    # the pieces' labels in the loop's own coordinates (the conditions are centred)
    back = {s: s - sp.Rational(c.numerator, c.denominator)
            for s, c in zip(loop.states, center, strict=True) if c != 0}
    pieces, reason = _pieces(centred, (*loop.states, *w), back)
    if pieces is None:  # say why in the loop's own coordinates, not the centred ones
        reason = _pieces(rhs, (*loop.states, *w))[1] or reason
    switching = any(kinks(e) for e in centred)
    return CertLoop(
        states=tuple(loop.states), w=w,
        w_bound=tuple(exact.exact(loop.w_bound[i]) for i in keep), rhs=centred,
        center=center, equilibrium=is_equilibrium, found=found, pieces=pieces,
        why_not_polynomial=reason,
        x0=tuple(exact.exact(v) for v in loop.x0), generated=tuple(loop.generated_states),
        generated_bound=tuple(float(b) for b in loop.generated_initial_bound),
        switching=switching, plant_map=_plant_map(system),
        sampling=None if system.sampling is None else (float(system.sampling.rate_hz),
                                                       str(system.sampling.method)))


def _plant_map(system: System) -> PlantMap | None:
    """The 𝓛 plant's M and its outputs ψ(xp), when there are as many outputs as states
    (whether ψ = M⁻¹ globally is for the certificate that uses it to show)."""
    structure, plant = system.structure, system.plant
    if structure is None or structure.M_is_identity:
        return None
    if not (len(plant.outputs) == len(plant.states) == len(structure.M.inputs)
            == len(structure.M.outputs)):
        return None
    return PlantMap(tuple(plant.states), tuple(as_expr(e) for e in plant.outputs),
                    tuple(structure.M.inputs), tuple(as_expr(e) for e in structure.M.outputs))


def _equilibrium(system: System, rhs: tuple[sp.Expr, ...], w: tuple[sp.Symbol, ...]
                 ) -> tuple[tuple[Fraction, ...], bool, bool]:
    """x* (rational), whether it is an equilibrium exactly, and whether it is one at all
    (the root finder converged); without one, the spec's x(0) is the centre."""
    nominal = {s: sp.S.Zero for s in w}
    nominal_rhs = [as_expr(e).xreplace(nominal) for e in rhs]
    center = _at_rest(system, nominal_rhs)
    if center is not None:
        return center, True, True
    return _root_found(system, nominal_rhs)


def _at_rest(system: System, rhs: Sequence[sp.Expr]) -> tuple[Fraction, ...] | None:
    """What :func:`_root_found` returns as the exact x*, known without the root finder
    (scipy.optimize takes a second to import), or None when it is not.

    hybr ends where it starts when f(x(0), 0) is 0 in floating point (MINPACK's hybrd
    stops at ||f|| = 0 before any step): its candidates are then x(0) rounded (when it
    converged) or none, and when both candidate lists give the same exact equilibrium,
    that is the answer whichever way the convergence test went."""
    loop = system.loop
    start = np.asarray(loop.x0, dtype=float)
    with np.errstate(all="ignore"):
        rests = bool(np.isfinite(start).all()
                     and (loop.f(0.0, start, np.zeros(len(loop.w))) == 0).all())
    if not rests:
        return None
    switched = _on_switches(loop.states, rhs, start)
    rounded = [np.round(start, d) for d in _ROUNDINGS]
    center = _first_exact([*rounded, *switched, start], loop.states, rhs)
    if center is None or center != _first_exact([*switched, start], loop.states, rhs):
        return None
    return center


def _root_found(system: System, rhs: Sequence[sp.Expr]
                ) -> tuple[tuple[Fraction, ...], bool, bool]:
    """x* from scipy's root finder (hybr) started at x(0), with w = 0 in ``rhs``."""
    from scipy.optimize import root

    loop = system.loop
    start = np.asarray(loop.x0, dtype=float)
    zero = np.zeros(len(loop.w))
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "not making good progress": judged below
        solution = root(lambda x: loop.f(0.0, x, zero), start, method="hybr")
        found = np.asarray(solution.x, dtype=float)
        residual = loop.f(0.0, found, zero)
        # hybr's final Broyden Jacobian, J = Qᵀ R (Q and the packed R it returns)
        jacobian = np.asarray(solution.fjac).T @ _triangular(solution.r, len(found))
    size = 1 + float(np.abs(found).max(initial=0.0))
    converged = bool(np.isfinite(found).all() and np.isfinite(residual).all()
                     and np.abs(residual).max(initial=0.0) <= 1e-10 * size)
    if converged:
        # a flat f (x^63 near 0.5) is tiny away from its root: require a small Newton step
        try:
            step = np.linalg.solve(jacobian, residual)
            converged = bool(np.abs(step).max(initial=0.0) <= 1e-8 * size)
        except np.linalg.LinAlgError:
            converged = False
    # the rounded root, the points on switching surfaces and the spec's x(0) are tried as
    # exact equilibria first
    candidates = [np.round(found, d) for d in _ROUNDINGS] if converged else []
    center = _first_exact([*candidates, *_on_switches(loop.states, rhs, start), start],
                          loop.states, rhs)
    if center is not None:
        return center, True, True
    if converged:
        return tuple(exact.rational(v) for v in found), False, True
    return tuple(exact.exact(v) for v in start), False, False


def _first_exact(candidates: Sequence[np.ndarray], states: Sequence[sp.Symbol],
                 rhs: Sequence[sp.Expr]) -> tuple[Fraction, ...] | None:
    """The first candidate whose rational point (:func:`exact.rational`) is an exact
    equilibrium of the nominal right-hand side, or None."""
    for x in candidates:
        center = tuple(exact.rational(v) for v in x)
        point = {s: sp.Rational(c.numerator, c.denominator)
                 for s, c in zip(states, center, strict=True)}
        if all(e.xreplace(point) == 0 for e in rhs):
            return center
    return None


def _on_switches(states: Sequence[sp.Symbol], rhs: Sequence[sp.Expr], start: np.ndarray
                 ) -> list[np.ndarray]:
    """Points of x(0) moved along one state onto a rational root of a switching argument
    (sign(g), |g|, the difference of two arguments of max or min): a discontinuous loop's
    equilibrium often lies on its switching surface (sign(0) = 0), where the root finder
    cannot converge, and a kinked one there is where its linearization must look at
    every piece."""
    out = []
    point = dict(zip(states, (sp.Rational(exact.exact(v)) for v in start), strict=True))
    for g in sorted(set(switching_arguments(rhs)), key=sp.default_sort_key):
        for k, s in enumerate(states):
            restricted = g.xreplace({x: v for x, v in point.items() if x != s})
            if s in restricted.free_symbols and is_polynomial(restricted, [s]):
                for root in sp.Poly(restricted, s).ground_roots():
                    if root.is_Rational:
                        x = np.array(start, dtype=float)
                        x[k] = float(root)
                        out.append(x)
    return out


def _triangular(packed: np.ndarray, n: int) -> np.ndarray:
    """The upper-triangular n × n matrix of its packed rows."""
    r = np.zeros((n, n))
    r[np.triu_indices(n)] = np.asarray(packed)
    return r


def _pieces(rhs: tuple[sp.Expr, ...], variables: tuple[sp.Symbol, ...],
            back: dict[sp.Symbol, sp.Expr] | None = None
            ) -> tuple[tuple[Piece, ...] | None, str]:
    switches = sorted({a.args[0] for e in rhs for a in e.atoms(sp.sign, sp.Abs)},
                      key=sp.default_sort_key)
    for g in switches:
        if not is_polynomial(g, variables):
            return None, f"sign/abs of a non-polynomial argument {g}"
    if len(switches) > _MAX_SWITCHES:
        return None, (f"{len(switches)} switching surfaces (sign, abs); at most "
                      f"{_MAX_SWITCHES} are split into polynomial pieces")
    markers = [sp.Dummy(f"s{k}") for k in range(len(switches))]
    marked = tuple(e.replace(sp.sign, lambda a: markers[switches.index(a)])
                   .replace(sp.Abs, lambda a: markers[switches.index(a)] * a) for e in rhs)
    # At g = 0, sign(g) = 0 is the midpoint of ±1: V' there lies between the pieces'
    # values only if f is affine in each sign (checked on the sign-only marking).
    signs_only = tuple(e.replace(sp.sign, lambda a: markers[switches.index(a)]) for e in rhs)
    for e in signs_only:
        if any(sp.degree(sp.expand(e), m) > 1 for m in markers if e.has(m)):
            return None, "a sign() enters the loop non-affinely (e.g. squared)"
    for e in marked:
        if not is_polynomial(e, (*variables, *markers)):
            return None, f"not polynomial: {_offending(e, (*variables, *markers))}"
    pieces = []
    for signs in itertools.product((1, -1), repeat=len(switches)):
        values = dict(zip(markers, signs, strict=True))
        pieces.append(Piece(tuple(sp.expand(e.xreplace(values)) for e in marked),
                            tuple(sp.expand(s * g) for s, g in zip(signs, switches, strict=True)),
                            ", ".join(f"{sp.expand(g.xreplace(back or {}))} "
                                      f"{'>=' if s > 0 else '<='} 0"
                                      for s, g in zip(signs, switches, strict=True))))
    return tuple(pieces), ""


def _offending(e: sp.Expr, variables: tuple[sp.Symbol, ...]) -> str:
    """The first sub-expression that makes e non-polynomial, in words."""
    for a in sp.preorder_traversal(e):
        if isinstance(a, sp.Function) and not is_polynomial(a, variables):
            return f"{type(a).__name__.lower()}(...)"
        if isinstance(a, sp.Pow) and not is_polynomial(a, variables):
            return f"the power {a}"
    return str(e)


def jacobian_at_center(cert_loop: CertLoop) -> np.ndarray | None:
    """∂f/∂x at x* with w = 0 (None without an equilibrium, or where the loop has a kink:
    then :mod:`nlverify.certify.pieces` gives the Jacobians of the pieces active at x*)."""
    if cert_loop.switching or not cert_loop.found:
        return None
    J = sp.Matrix(cert_loop.rhs).jacobian(sp.Matrix(cert_loop.states))
    point = {s: sp.S.Zero for s in cert_loop.variables}
    return np.array(J.xreplace(point).evalf(), dtype=float)
