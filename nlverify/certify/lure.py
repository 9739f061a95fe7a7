"""Lur'e form of the certification loop: x' = A x + B φ(C x + D w) + E w.

Each φᵢ is one application of a registered scalar function with a declared sector or
slope (:func:`nlverify.expr.functions.sector_applications`: tanh, atan, sat, sin, cos,
abs, and so the spec's own functions built of them, which the parser inlines), of an
argument σᵢ affine in the states and disturbances with rational coefficients; the rest
of the loop must be affine with rational coefficients. Around the exact equilibrium x*
the channel is φ̃ᵢ(σ) = φᵢ(σ + σᵢ*) − φᵢ(σᵢ*): its sector is the function's declared
sector when σᵢ* = 0, else its global slope bounds (the sector of every such shift).
Since f(x*, 0) = 0 exactly, the constant terms cancel: ξ' = A ξ + B φ̃(C ξ + D w) + E w.

The form is sought in the loop's states, then, for an 𝓛(M, P, F) plant with as many
outputs as states, in its outputs x = ψ(xp) (= M⁻¹(xp)): Example 15 is x1' = x2 + tanh(x1),
x2' = x3, x3' = u there, while its plant states carry f'' terms. That change of
coordinates is used only when sympy shows ψ(M(x)) = x and M(ψ(xp)) = xp identically, M
is smooth and total (registry) and ψ is total and smooth (every denominator positive for
real arguments): M is then a homeomorphism of Rⁿ (a continuous bijection), so global
asymptotic stability, ultimate bounds and gains of one loop are those of the other.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence
from fractions import Fraction

import sympy as sp

from nlverify.certify import exact
from nlverify.certify.loop import CertLoop, PlantMap
from nlverify.certify.polynomial import is_polynomial
from nlverify.expr.functions import KNOWN_FUNCTIONS, is_smooth, sector_applications


@dataclasses.dataclass(frozen=True)
class Channel:
    """One nonlinearity p = φ̃(σ), σ = cᵀξ + dᵀw, with α ≤ φ̃(σ)/σ ≤ β."""

    function: str
    text: str  # the application in the form's coordinates (not centred), e.g. tanh(x1)
    c: tuple[Fraction, ...]
    d: tuple[Fraction, ...]
    sector: tuple[Fraction, Fraction]
    offset: Fraction  # σ* = σ(x*, 0)
    shifted: bool  # φ̃ = φ(σ + σ*) − φ(σ*) ≠ φ: the sector is the function's slope bounds


@dataclasses.dataclass(frozen=True)
class LureForm:
    """ξ' = A ξ + B p + E w, p = φ̃(C ξ + D w), in the coordinates named ``names``."""

    names: tuple[str, ...]
    coordinates: str  # in words: the loop's states, or the plant's outputs x = M⁻¹(xp)
    center: tuple[Fraction, ...]
    A: exact.RationalMatrix
    B: exact.RationalMatrix
    E: exact.RationalMatrix
    channels: tuple[Channel, ...]
    w_names: tuple[str, ...]
    w_bound: tuple[Fraction, ...]
    plant_states: tuple[tuple[str, sp.Expr], ...] = ()  # xp_k = M_k(x) in the outputs' form

    @property
    def C(self) -> exact.RationalMatrix:
        return [list(ch.c) for ch in self.channels]

    @property
    def D(self) -> exact.RationalMatrix:
        return [list(ch.d) for ch in self.channels]


@functools.lru_cache(maxsize=16)
def lure_form(cert_loop: CertLoop) -> LureForm | str:
    """The loop's Lur'e form, or why it has none (in words)."""
    if not cert_loop.equilibrium:
        return ("no exact equilibrium x* of the nominal loop (f(x*, 0) = 0 in rationals) "
                "to centre the nonlinearities at")
    names = tuple(cert_loop.names)
    form = _recognize(cert_loop.rhs, cert_loop.states, cert_loop.w, names, cert_loop.center,
                      "the loop's states", cert_loop.w_bound)
    if isinstance(form, LureForm) or cert_loop.plant_map is None:
        return form
    changed = _in_outputs(cert_loop, cert_loop.plant_map)
    if isinstance(changed, str):
        return f"{form}; in the plant's outputs: {changed}"
    rhs, states, center = changed
    other = _recognize(rhs, states, cert_loop.w, tuple(s.name for s in states), center,
                       "the plant's outputs x = M^-1(xp)", cert_loop.w_bound)
    if isinstance(other, str):
        return f"{form}; in x = M^-1(xp): {other}"
    plant = cert_loop.plant_map
    return dataclasses.replace(other, plant_states=tuple(
        (s.name, m) for s, m in zip(plant.states, plant.M, strict=True)))


def _recognize(rhs: Sequence[sp.Expr], states: Sequence[sp.Symbol], w: Sequence[sp.Symbol],
               names: tuple[str, ...], center: tuple[Fraction, ...], coordinates: str,
               w_bound: tuple[Fraction, ...]) -> LureForm | str:
    variables = (*states, *w)
    applications = {a.node: a for e in rhs for a in sector_applications(e)}
    if not applications:
        return "no nonlinearity with a declared sector (tanh, atan, sat, sin, ...)"
    marks = {node: sp.Dummy(f"p{k}") for k, node in enumerate(applications)}
    replaced = [e.xreplace(marks) for e in rhs]  # top-down: outermost applications
    used = [node for node in applications if any(e.has(marks[node]) for e in replaced)]
    p = [marks[node] for node in used]
    zero = {v: sp.S.Zero for v in variables}
    channels = []
    for node in used:
        application = applications[node]
        known = application.function
        argument = application.argument
        if not known.continuous:
            return f"{node} is not continuous"
        c = _linear(argument, variables)
        if c is None:
            return f"the argument of {node} is not affine in the states and disturbances"
        offset = sp.Rational(argument.xreplace(zero))  # the argument is affine, rational
        shifted = not (offset == 0 and known.sector)
        declared = known.slope if shifted else known.sector
        if declared is None:
            return f"{known.name} has no declared slope bounds to shift to {offset}"
        # in the form's own coordinates x = ξ + x*: ξ ↦ x − x*
        own = argument.xreplace({s: s - sp.Rational(x.numerator, x.denominator)
                                 for s, x in zip(states, center, strict=True) if x})
        channels.append(Channel(
            known.name, f"{known.name}({own})", tuple(c[:len(states)]), tuple(c[len(states):]),
            (Fraction(declared[0]), Fraction(declared[1])),
            Fraction(int(offset.p), int(offset.q)), shifted))
    A, B, E = [], [], []
    for e in replaced:
        row = _linear(e, (*variables, *p))
        if row is None:
            return f"not of Lur'e form: {sp.expand(e.xreplace({v: k for k, v in marks.items()}))}"
        n, r = len(states), len(w)
        A.append(row[:n])
        E.append(row[n:n + r])
        B.append(row[n + r:])
    return LureForm(names, coordinates, center, A, B, E, tuple(channels),
                    tuple(s.name for s in w), w_bound)


def _linear(expr: sp.Expr, variables: Sequence[sp.Symbol]) -> list[Fraction] | None:
    """The rational coefficients of an expression affine in ``variables`` (its constant
    term dropped: at the exact equilibrium the constants cancel), or None."""
    expr = sp.expand(expr)
    if not is_polynomial(expr, variables):
        return None
    poly = sp.Poly(expr, *variables)
    if poly.total_degree() > 1:
        return None
    out = []
    for v in variables:
        coefficient = poly.coeff_monomial(v)
        if not coefficient.is_Rational:
            return None
        out.append(Fraction(int(coefficient.p), int(coefficient.q)))
    return out


def _in_outputs(cert_loop: CertLoop, plant: PlantMap
                ) -> tuple[list[sp.Expr], tuple[sp.Symbol, ...], tuple[Fraction, ...]] | str:
    """The loop in x = ψ(xp) (the plant's states replaced, the rest kept), centred at
    ψ(xp*); or why that change of coordinates is not shown to be one."""
    states = list(cert_loop.states)
    index = [states.index(s) for s in plant.states]
    clash = {s.name for s in plant.inputs} & {s.name for s in (*states, *cert_loop.w)}
    if clash:
        return f"the names {sorted(clash)} of M's inputs are taken"
    if reason := _homeomorphism(plant):
        return reason
    center = {s: sp.Rational(c.numerator, c.denominator)
              for s, c in zip(states, cert_loop.center, strict=True)}
    uncentred = [e.xreplace({s: s - c for s, c in center.items()}) for e in cert_loop.rhs]
    jacobian = sp.Matrix(plant.outputs).jacobian(sp.Matrix(plant.states))
    plant_rhs = jacobian * sp.Matrix([uncentred[i] for i in index])
    to_x = dict(zip(plant.states, plant.M, strict=True))
    rhs = list(uncentred)
    for k, i in enumerate(index):
        rhs[i] = plant_rhs[k]
    rhs = [_tidy(e.xreplace(to_x)) for e in rhs]
    new_states = list(states)
    x_star = {}
    for k, i in enumerate(index):
        new_states[i] = plant.inputs[k]
        value = _tidy(plant.outputs[k].xreplace(center))
        if not value.is_Rational:
            return f"x* = M^-1(xp*) is not rational ({plant.inputs[k]} = {value})"
        x_star[plant.inputs[k]] = value
    for s in states:
        if s not in plant.states:
            x_star[s] = center[s]
    if any(e.has(*plant.states) for e in rhs):
        return "the plant's states remain after the change of coordinates"
    centred = [_tidy(e.xreplace({s: s + x_star[s] for s in new_states})) for e in rhs]
    return centred, tuple(new_states), tuple(Fraction(int(x_star[s].p), int(x_star[s].q))
                                             for s in new_states)


def _homeomorphism(plant: PlantMap) -> str | None:
    """None when ψ ∘ M = id and M ∘ ψ = id are identities, M is smooth and total and ψ is
    smooth and total; else which of these fails."""
    to_x = dict(zip(plant.states, plant.M, strict=True))
    to_xp = dict(zip(plant.inputs, plant.outputs, strict=True))
    if any(_tidy(e.xreplace(to_x) - x) != 0 for e, x in zip(plant.outputs, plant.inputs,
                                                            strict=True)):
        return "M^-1(M(x)) = x is not shown"
    if any(_tidy(e.xreplace(to_xp) - z) != 0 for e, z in zip(plant.M, plant.states,
                                                             strict=True)):
        return "M(M^-1(xp)) = xp is not shown"
    for name, exprs, variables in (("M", plant.M, plant.inputs),
                                   ("M^-1", plant.outputs, plant.states)):
        if not all(is_smooth(e) and _total(e, variables) for e in exprs):
            return f"{name} is not shown smooth and defined on all of R^n"
    return None


@functools.cache
def _total_classes() -> frozenset[type]:
    """sympy's functions defined and smooth on every real number: the registry's total
    smooth unary functions, and cosh and sinh, which their derivatives bring in."""
    x = sp.Dummy("x")
    return frozenset({type(known.build(x)) for known in KNOWN_FUNCTIONS.values()
                      if known.total and known.smooth and known.max_args == 1}
                     | {sp.cosh, sp.sinh})


def _total(expr: sp.Expr, variables: Sequence[sp.Symbol]) -> bool:
    """Defined at every real point: only total functions, and every negative or
    fractional power of an expression sympy shows positive for real arguments."""
    real = {v: sp.Dummy(v.name, real=True) for v in variables}
    e = expr.xreplace(real)
    for node in sp.preorder_traversal(e):
        if isinstance(node, sp.Function) and type(node) not in _total_classes():
            return False
        if node.is_Pow and not (node.exp.is_Integer and node.exp >= 0):
            if not node.base.is_positive:
                return False
    return True


def _tidy(expr: sp.Expr) -> sp.Expr:
    """Hyperbolic functions in terms of tanh where that is exact (sinh = tanh·cosh,
    cosh^-2k = (1 − tanh²)^k), then expanded and cancelled: what the chain rule through
    ψ makes of an 𝓛 plant's loop collapses to its output form."""
    expr = expr.replace(sp.sinh, lambda a: sp.tanh(a) * sp.cosh(a))
    expr = expr.replace(
        lambda n: n.is_Pow and isinstance(n.base, sp.cosh) and n.exp.is_even,
        lambda n: (1 - sp.tanh(n.base.args[0]) ** 2) ** (-n.exp / 2))
    return sp.cancel(sp.expand(expr))
