"""Symbolic global bounds on the increments of an algebraic map (what sympy can prove).

For an expression h of the inputs, :func:`increment_bound` derives, by structural rules,
a global Lipschitz constant L (sup norm on the inputs) and a global spread W with

    |h(u + v) − h(u)| <= min(L ‖v‖∞, W)   for every u and v,

from the properties the function registry declares (globally Lipschitz with a constant,
bounded, smooth) and from interval bounds on sub-expressions; a rational function of one
input without real poles gets its exact sup |h'| and range (real critical points isolated
exactly, values enclosed in arb balls, rounded outward). Polynomial entries of degree
d >= 2, and rational ones whose numerator degree exceeds the denominator's by e >= 2, are
not incrementally stable, with ω(δ, R) growing exactly like R^(d − 1) (R^(e − 1)).
:func:`prove_unbounded` proves the same of other maps from a sympy limit along a ray.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping, Sequence

import flint
import sympy as sp

from nlverify.evidence import json_number
from nlverify.expr.functions import KNOWN_FUNCTIONS, KnownFunction, is_smooth
from nlverify.expr.parse import exact

INF = math.inf
_DOMAIN_LIMIT = 120  # count_ops above which sympy's continuous_domain is too slow to ask
_EXP_LIMIT = 700.0  # exp(700) is near the largest double: no bound rule above it
_RATIONAL_DEGREE = 24  # degrees above which exact root isolation is not attempted
_ROOT_WIDTH = sp.Rational(1, 10**15)  # width of the isolating intervals of critical points
_ARB_PREC = 128  # bits of the arb balls the rational rule encloses values in
_LIMIT_OPS = 400  # count_ops of an increment above which sympy's limit is not asked


@dataclasses.dataclass(frozen=True)
class Bound:
    """Range [lo, hi] of an expression, global Lipschitz constant and global spread."""

    lo: float
    hi: float
    lipschitz: float
    spread: float

    @property
    def magnitude(self) -> float:
        return max(abs(self.lo), abs(self.hi))

    @property
    def certified(self) -> bool:
        """True when the increment is bounded independently of u (incrementally stable)."""
        return math.isfinite(self.lipschitz) or math.isfinite(self.spread)

    def phi(self, delta: float) -> float:
        """The certified φ̄(δ) = min(L δ, W) (with 0 · ∞ read as 0)."""
        linear = 0.0 if self.lipschitz == 0 else self.lipschitz * delta
        return min(linear, self.spread)


class NoRule(Exception):
    """No structural rule bounds this sub-expression; the message says which one."""


@dataclasses.dataclass(frozen=True)
class SymbolicAnalysis:
    """What sympy established about a vector map (sup norm over outputs)."""

    certificate: Bound | None  # set when every entry is certified
    growth_order: int | None  # exact: polynomial or univariate rational entries
    polynomial_degrees: tuple[int | None, ...]
    reason: str  # why no certificate, or "" when there is one
    singularities: tuple[str, ...]
    growth_form: str = ""  # the algebraic form the growth order is read from

    def to_json(self) -> dict[str, object]:
        cert = self.certificate
        return {
            "certificate": None if cert is None else {
                "lipschitz": json_number(cert.lipschitz), "spread": json_number(cert.spread),
                "phi": "min(L*delta, W)"},
            "growth_order": self.growth_order,
            "growth_form": self.growth_form or None,
            "polynomial_degrees": list(self.polynomial_degrees),
            "reason": self.reason,
            "singularities": list(self.singularities),
        }


@functools.cache
def _function_table() -> dict[type, KnownFunction]:
    """The registry's functions keyed by the sympy class they build: min and max (Min,
    Max) and abs (Abs) too, so that their kinks are crossed with the declared Lipschitz
    constants, never differentiated. sat builds Min(Max(u, −1), 1) and is bounded through
    those two."""
    table: dict[type, KnownFunction] = {}
    for known in KNOWN_FUNCTIONS.values():
        args = sp.symbols(f"x1:{known.min_args + 1}", real=True)
        built = known.build(*args)
        if set(built.args) == set(args):
            table[built.func] = known
    return table


@functools.cache
def _total_classes() -> tuple[type, ...]:
    """The sympy classes that the registry's total functions build (sat: Min and Max),
    with sums and products: the operations defined at every real argument."""
    found: set[type] = {sp.Add, sp.Mul}
    for known in KNOWN_FUNCTIONS.values():
        if known.total:
            args = sp.symbols(f"x1:{known.min_args + 1}", real=True)
            found.update(type(node) for node in sp.preorder_traversal(known.build(*args))
                         if not node.is_Atom)
    return tuple(found)


@functools.cache
def _function_range(func: type) -> tuple[float, float]:
    """Range of a registry function over the reals, from sympy (±∞ where unknown)."""
    x = sp.Symbol("x", real=True)
    expr = func(x)
    try:
        interval = sp.calculus.util.function_range(expr, x, sp.S.Reals)
        return float(interval.inf), float(interval.sup)
    except (NotImplementedError, TypeError, ValueError, AttributeError):
        pass
    piecewise = expr.rewrite(sp.Piecewise)
    if isinstance(piecewise, sp.Piecewise) and all(e.is_number for e, _ in piecewise.args):
        values = [float(e) for e, _ in piecewise.args]
        return min(values), max(values)
    return -INF, INF


def _scale(b: Bound, c: float) -> Bound:
    lo, hi = sorted((c * b.lo if b.lo != 0 else 0.0, c * b.hi if b.hi != 0 else 0.0))
    return Bound(lo, hi, abs(c) * b.lipschitz, abs(c) * b.spread)


def _product(bounds: list[Bound], text: str) -> Bound:
    if any(not math.isfinite(b.magnitude) for b in bounds):
        raise NoRule(f"the product {text} has an unbounded factor")
    lo, hi = bounds[0].lo, bounds[0].hi
    for b in bounds[1:]:
        corners = [lo * b.lo, lo * b.hi, hi * b.lo, hi * b.hi]
        lo, hi = min(corners), max(corners)
    mags = [b.magnitude for b in bounds]
    # f g(a) − f g(b) = f(a)(g(a) − g(b)) + g(b)(f(a) − f(b)), factor by factor.
    lip = sum(b.lipschitz * math.prod(mags[:i] + mags[i + 1:]) if b.lipschitz else 0.0
              for i, b in enumerate(bounds))
    spread = sum(b.spread * math.prod(mags[:i] + mags[i + 1:]) if b.spread else 0.0
                 for i, b in enumerate(bounds))
    return Bound(lo, hi, lip, min(spread, hi - lo))


def _declared_lipschitz(known: KnownFunction) -> float:
    """The registry's global Lipschitz constant, ∞ where it declares none; a function that
    jumps (sign) has none whatever its entry says, since no constant bounds a jump."""
    if known.lipschitz is None or not known.continuous:
        return INF
    return known.lipschitz


def _times(c: float, x: float) -> float:
    """c · x with 0 · ∞ read as 0 (a constant argument does not move, whatever c)."""
    return 0.0 if x == 0 else c * x


def _bound(expr: sp.Expr, inputs: frozenset[sp.Symbol]) -> Bound:
    if expr.is_number:
        value = complex(expr)
        if value.imag != 0 or not math.isfinite(value.real):
            raise NoRule(f"the constant {expr} is not a finite real number")
        return Bound(value.real, value.real, 0.0, 0.0)
    if isinstance(expr, sp.Symbol):
        if expr in inputs:
            return Bound(-INF, INF, 1.0, INF)
        raise NoRule(f"it depends on {expr}, which is not an input of the map")
    rational = univariate_rational(expr, inputs)
    if rational is not None:
        return rational.bound()
    if isinstance(expr, sp.Add):
        parts = [_bound(a, inputs) for a in expr.args]
        return Bound(sum(p.lo for p in parts), sum(p.hi for p in parts),
                     sum(p.lipschitz for p in parts), sum(p.spread for p in parts))
    if isinstance(expr, sp.Mul):
        numbers = [a for a in expr.args if a.is_number]
        rest = [a for a in expr.args if not a.is_number]
        factor = float(_bound(sp.Mul(*numbers), inputs).lo) if numbers else 1.0
        if len(rest) == 1:
            return _scale(_bound(rest[0], inputs), factor)
        return _scale(_product([_bound(a, inputs) for a in rest], str(sp.Mul(*rest))), factor)
    if isinstance(expr, sp.Pow):
        base, exponent = expr.args
        if exponent.is_Integer and int(exponent) >= 1:
            return _product([_bound(base, inputs)] * int(exponent), str(expr))
        raise NoRule(f"no global bound rule for the power {expr}")
    known = _function_table().get(type(expr))
    if isinstance(expr, sp.Min | sp.Max) and known is not None:
        parts = [_bound(a, inputs) for a in expr.args]
        pick = min if isinstance(expr, sp.Min) else max
        # Lipschitz in the sup norm of the arguments with the declared constant, kinks
        # included: nothing here differentiates (sympy's derivative at a kink is an average)
        c = _declared_lipschitz(known)
        lo, hi = pick(p.lo for p in parts), pick(p.hi for p in parts)
        return Bound(lo, hi, _times(c, max(p.lipschitz for p in parts)),
                     min(_times(c, max(p.spread for p in parts)), hi - lo))
    if isinstance(expr, sp.Abs) and known is not None:
        inner = _bound(expr.args[0], inputs)
        c = _declared_lipschitz(known)
        lo = 0.0 if inner.lo <= 0 <= inner.hi else min(abs(inner.lo), abs(inner.hi))
        return Bound(lo, inner.magnitude, _times(c, inner.lipschitz),
                     min(_times(c, inner.spread), inner.magnitude - lo))
    if known is not None and len(expr.args) == 1:
        lo, hi = _function_range(expr.func) if known.bounded else (-INF, INF)
        try:
            inner = _bound(expr.args[0], inputs)
        except NoRule:
            # a bounded function of anything defined on all of R^n moves by at most its
            # range (sin(y**2): spread 2), whatever the argument does
            if math.isfinite(hi - lo) and _defined_everywhere(expr.args[0]):
                return Bound(lo, hi, INF, hi - lo)
            raise
        if math.isfinite(c := _declared_lipschitz(known)):
            lip = _times(c, inner.lipschitz)
            spread = min(_times(c, inner.spread), hi - lo)
        elif math.isfinite(hi - lo):
            lip, spread = INF, hi - lo
        elif expr.func is sp.exp and math.isfinite(inner.lo) and inner.hi < _EXP_LIMIT:
            # exp on the bounded range [lo, hi] of its argument is Lipschitz with e^hi
            top, bottom = math.exp(inner.hi), math.exp(inner.lo)
            lip = top * inner.lipschitz if inner.lipschitz else 0.0
            spread = min(top * inner.spread if inner.spread else 0.0, top - bottom)
            return Bound(bottom, top, lip, spread)
        else:
            raise NoRule(f"{known.name} is declared neither globally Lipschitz nor bounded")
        return Bound(lo, hi, lip, spread)
    raise NoRule(f"no bound rule for {type(expr).__name__} in {expr}")


def _defined_everywhere(expr: sp.Expr) -> bool:
    """True when ``expr`` is built only from operations defined on all of R^n: sums,
    products, nonnegative integer powers and the functions the registry declares total."""
    total = _total_classes()
    for node in sp.preorder_traversal(expr):
        if node.is_number:
            if not (node.is_extended_real and node.is_finite):
                return False  # log(-2) = log 2 + iπ: cos of it is not bounded by 1
            continue
        if node.is_Symbol:
            continue
        if isinstance(node, sp.Pow):
            if not (node.exp.is_Integer and int(node.exp) >= 0) and not (
                    node.base.is_number and node.base.is_positive):
                return False
        elif not isinstance(node, total):
            return False
    return True


@dataclasses.dataclass(frozen=True)
class UnivariateRational:
    """h = P(y) / Q(y) in one input y, with exact rational coefficients, in lowest terms
    (Q may be constant when h was not written as a polynomial: (y + y³)/(1 + y²) = y)."""

    y: sp.Symbol
    P: sp.Poly
    Q: sp.Poly

    @property
    def excess(self) -> int:
        """deg P − deg Q: without a real pole, h' is bounded on ℝ exactly when it is <= 1
        (h' tends to lc(P)/lc(Q) at ±∞ when it is 1, to 0 below, and grows like
        |y|^(excess − 1) above)."""
        return int(self.P.degree() - self.Q.degree())

    def has_real_pole(self) -> bool:
        """Whether Q vanishes somewhere on ℝ (Sturm's exact count of its real roots)."""
        return bool(self.Q.count_roots() > 0)

    def bound(self) -> Bound:
        """The exact global bound: L = sup |h'| and the range [inf h, sup h], rounded
        outward to doubles.

        sup |h'| is attained at a real zero of h'' = (N'Q − 2NQ')/Q³, h' = N/Q², or
        approached at ±∞; the range likewise at the real zeros of N or at ±∞. The zeros
        are isolated exactly (sympy, rational intervals) and h', h enclosed over each
        interval in arb balls, so no critical point is missed and no value rounded in.

        Raises
        ------
        NoRule
            For a real pole, or an excess >= 2 (h' unbounded: not Lipschitz).
        """
        if self.has_real_pole():
            raise NoRule(f"its denominator {self.Q.as_expr()} vanishes on the real line")
        if self.excess >= 2:
            raise NoRule(f"the rational function's numerator degree exceeds its "
                         f"denominator's by {self.excess}: its derivative is unbounded")
        P, Q = self.P, self.Q
        N = P.diff(self.y) * Q - P * Q.diff(self.y)
        ratio = sp.Rational(P.LC()) / sp.Rational(Q.LC())
        slope_lo, slope_hi = _extremes(N, Q**2, N.diff(self.y) * Q - 2 * N * Q.diff(self.y),
                                       ratio if self.excess == 1 else sp.Integer(0))
        lipschitz = max(-slope_lo, slope_hi)
        if self.excess == 1:  # h ~ ratio · y at ±∞: its range is all of ℝ
            return Bound(-INF, INF, lipschitz, INF)
        lo, hi = _extremes(P, Q, N, ratio if self.excess == 0 else sp.Integer(0))
        return Bound(lo, hi, lipschitz, _up(flint.arb(hi) - flint.arb(lo)))


def univariate_rational(expr: sp.Expr, inputs: Sequence[sp.Symbol] | frozenset[sp.Symbol]
                        ) -> UnivariateRational | None:
    """``expr`` as P(y)/Q(y) when it is a rational function of exactly one input y, with
    rational coefficients (a float read as the exact rational of its shortest repr, as the
    spec loader reads numbers), not written as a polynomial; None otherwise (polynomials
    are left to the structural rules)."""
    free = expr.free_symbols
    if len(free) != 1 or not free <= set(inputs):
        return None
    (y,) = free
    # the rule differentiates h: only where nothing in it is declared non-smooth
    if not is_smooth(expr) or not expr.is_rational_function(y) or expr.is_polynomial(y):
        return None
    exact_expr = expr.xreplace({f: exact(f) for f in expr.atoms(sp.Float)})
    num, den = sp.fraction(sp.cancel(sp.together(exact_expr)))
    P, Q = sp.Poly(num, y), sp.Poly(den, y)
    if (max(P.degree(), Q.degree()) > _RATIONAL_DEGREE
            or not all(d.is_ZZ or d.is_QQ for d in (P.domain, Q.domain))):
        return None
    return UnivariateRational(y, P, Q)


def _extremes(num: sp.Poly, den: sp.Poly, critical: sp.Poly, at_infinity: sp.Rational
              ) -> tuple[float, float]:
    """inf and sup over ℝ of num/den (den without real zeros), rounded outward: the
    extremes lie among its limit at ±∞ and its values at the real zeros of ``critical``,
    each enclosed over an exactly isolated interval of that zero."""
    with flint.ctx.workprec(_ARB_PREC):
        values = [_arb(at_infinity)]
        if not critical.is_zero:
            top, bottom = _arb_poly(num), _arb_poly(den)
            for (a, b), _ in critical.intervals(eps=_ROOT_WIDTH):
                x = _arb(a).union(_arb(b))
                value = top(x) / bottom(x)
                if not value.is_finite():
                    raise NoRule(f"no finite enclosure of {num.as_expr()}/{den.as_expr()} "
                                 f"near its critical point in [{a}, {b}]")
                values.append(value)
        return min(0.0 - _up(-v) for v in values), max(_up(v) for v in values)


def _arb(q: sp.Rational | int) -> flint.arb:
    q = sp.Rational(q)
    return flint.arb(flint.fmpq(int(q.p), int(q.q)))


def _arb_poly(poly: sp.Poly) -> flint.arb_poly:
    return flint.arb_poly([_arb(c) for c in reversed(poly.all_coeffs())])


def _up(value: flint.arb) -> float:
    """The least double not below any point of the ball (∞ past the largest double, or
    for a ball that is not finite)."""
    if not value.is_finite():
        return INF
    f = float(value.upper())  # within an ulp of the ball's upper end: a step or two
    while math.isfinite(f) and not flint.arb(f) >= value:
        f = math.nextafter(f, INF)
    return f


def increment_bound(expr: sp.Expr, inputs: Sequence[sp.Symbol]) -> Bound:
    """A global bound on the increments of ``expr`` in ``inputs``.

    Raises
    ------
    NoRule
        When no structural rule applies (the message names the sub-expression).

    Example
    -------
    >>> y = sp.Symbol("y", real=True)
    >>> increment_bound(sp.Min(sp.Max(y, -1), 1), [y]).phi(5.0)
    2.0
    """
    return _bound(expr, frozenset(inputs))


def polynomial_degree(expr: sp.Expr, inputs: Sequence[sp.Symbol]) -> int | None:
    """Total degree in ``inputs`` when ``expr`` is a polynomial in them, else None."""
    if not expr.is_polynomial(*inputs):
        return None
    poly = sp.Poly(sp.expand(expr), *inputs)
    return 0 if poly.is_zero else int(poly.total_degree())  # sympy: deg 0 = −∞


def singularities(expr: sp.Expr, inputs: Sequence[sp.Symbol]) -> list[str]:
    """Where ``expr`` is not defined or not continuous on the reals, in words."""
    found: list[str] = []
    if len(inputs) == 1 and sp.count_ops(expr) <= _DOMAIN_LIMIT:
        (y,) = inputs
        try:
            domain = sp.calculus.util.continuous_domain(expr, y, sp.S.Reals)
        except Exception:  # noqa: BLE001 - sympy's set solvers raise many kinds; fall back
            domain = None
        if domain is not None:
            if domain != sp.S.Reals:
                found.append(_describe_gap(expr, y, sp.S.Reals - domain))
            return found
    for node in sp.preorder_traversal(expr):
        if isinstance(node, sp.Pow) and node.exp.is_negative and node.base.has(*inputs):
            if node.base.is_positive or node.base.is_negative:
                continue  # a denominator of constant sign never vanishes
            found.append(f"it divides by {node.base}, which may vanish")
        elif (isinstance(node, sp.Pow) and not node.exp.is_integer
              and node.base.has(*inputs) and not node.base.is_nonnegative):
            found.append(f"{node} is not real where {node.base} < 0")
        elif (isinstance(node, sp.log) and node.args[0].has(*inputs)
              and not node.args[0].is_positive):
            found.append(f"{node} is not defined where {node.args[0]} <= 0")
    return found


def _describe_gap(expr: sp.Expr, y: sp.Symbol, gap: sp.Set) -> str:
    if isinstance(gap, sp.FiniteSet) and len(gap) <= 4:
        notes = []
        for p in sorted(gap, key=float):
            note = f"{y} = {p}"
            try:
                left, right = sp.limit(expr, y, p, "-"), sp.limit(expr, y, p, "+")
                if left == right and left.is_finite:
                    note += f" (a removable singularity: the limit there is {left})"
            except Exception:  # noqa: BLE001, S110 - no limit: the point is just singular
                pass
            notes.append(note)
        return f"not defined at {', '.join(notes)}"
    try:
        where = str(gap.as_relational(y))
    except (NotImplementedError, TypeError, AttributeError):
        where = f"{y} in {gap}"
    if len(where) > 60:  # e.g. the poles of tan: an infinite set sympy prints at length
        return (f"not defined or not continuous on part of the real line (sympy: "
                f"{where[:60]}…)")
    return f"not defined or not continuous where {where}"


def growth_order(expr: sp.Expr, inputs: Sequence[sp.Symbol]) -> tuple[int, str] | None:
    """(k, why) when ω(δ, R) of ``expr`` grows exactly like R^k with k >= 1, from its
    algebraic form: a polynomial of degree k + 1 (along a direction where its top-degree
    part does not vanish it is a polynomial of that degree), or a rational function of one
    input without real poles whose numerator degree exceeds the denominator's by k + 1
    (h ~ c·y^(k+1) at ±∞); None otherwise."""
    degree = polynomial_degree(expr, inputs)
    if degree is not None:
        return (degree - 1, f"a polynomial of degree {degree}") if degree >= 2 else None
    rational = univariate_rational(expr, inputs)
    if rational is None or rational.excess < 2 or rational.has_real_pole():
        return None
    return (rational.excess - 1,
            f"a rational function without real poles whose numerator degree exceeds its "
            f"denominator's by {rational.excess}")


def analyse_symbolic(inputs: Sequence[sp.Symbol], outputs: Sequence[sp.Expr]
                     ) -> SymbolicAnalysis:
    """Certificate, exact growth order and singularities of a vector map."""
    degrees = tuple(polynomial_degree(e, inputs) for e in outputs)
    orders = [order for e in outputs if (order := growth_order(e, inputs)) is not None]
    growth = max(orders, key=lambda o: o[0], default=None)
    sing = tuple(s for e in outputs for s in singularities(e, inputs))
    bounds: list[Bound] = []
    reason = ""
    if growth is not None:
        reason = f"{growth[1]}: ω(δ, R) grows like R^{growth[0]}"
    elif sing:
        reason = sing[0]
    else:
        for i, e in enumerate(outputs):
            try:
                b = increment_bound(e, inputs)
            except NoRule as exc:
                reason = f"entry {i + 1} ({e}): {exc}"
                break
            if not b.certified:
                reason = f"entry {i + 1} ({e}): no finite Lipschitz constant or spread"
                break
            bounds.append(b)
    certificate = None
    if not reason and bounds:
        certificate = Bound(min(b.lo for b in bounds), max(b.hi for b in bounds),
                            max(b.lipschitz for b in bounds), max(b.spread for b in bounds))
    return SymbolicAnalysis(certificate, None if growth is None else growth[0], degrees,
                            reason, sing, "" if growth is None else growth[1])


@dataclasses.dataclass(frozen=True)
class Unbounded:
    """A proof that ω(δ, R) is unbounded in R.

    Along a path u(s) with ‖u(s)‖∞ → ∞ (a ray, s > 0 real, or, for a map with sines
    and cosines, a lattice u₀ + T·n of their common period T, n = 1, 2, ...), output
    ``entry`` moves by H(u(s) + v) − H(u(s)) → ±∞ as s → ∞ (sympy's limit), and arb balls
    show its magnitude growing strictly over three probes too (a cross-check of the
    limit; a ray's at its start, the witness's radius R, and at 4R, 16R). Then
    ω(‖v‖∞, R) >= |ΔH(s)| for ‖u(s)‖∞ <= R is unbounded, and by ω(δ₁ + δ₂, R) <=
    ω(δ₁, R + δ₂) + ω(δ₂, R) so is ω(δ, ·) for every δ > 0.
    """

    entry: int  # 0-based
    path: tuple[str, ...]  # u(s) per input, in words
    parameter: str  # "s" (a ray) or "n" (a lattice)
    step: tuple[sp.Rational, ...]  # v
    limit: sp.Expr  # oo or -oo
    probes: tuple[tuple[float, str], ...]  # (s, |ΔH| at s to 4 digits)
    multiple: bool = False  # whether the map has several outputs (named by index)

    def to_json(self) -> dict[str, object]:
        return {"entry": self.entry + 1, "u": list(self.path), "parameter": self.parameter,
                "v": [f"{float(x):.4g}" for x in self.step], "limit": str(self.limit),
                "probes": [{self.parameter: at, "increment": value}
                           for at, value in self.probes]}

    def sentence(self, names: str, target: str) -> str:
        """The proof in words: the path, the limit, the probes."""
        step = _vector([f"{float(x):.4g}" for x in self.step])
        entry = f"{target}[{self.entry + 1}]" if self.multiple else target
        shown = ", ".join(value for _, value in self.probes)
        where = ", ".join(f"{at:g}" for at, _ in self.probes)
        sign = "−∞" if self.limit == -sp.oo else "∞"
        n = self.parameter
        return (f"along {names} = {_vector(list(self.path))} with v = {step}, Δ{entry} → "
                f"{sign} as {n} → ∞ (sympy limit; |Δ{entry}| = {shown} at {n} = {where})")


@dataclasses.dataclass(frozen=True)
class Witness:
    """A sampled pair: u in the box of radius R, the deviation v, and values of the map's
    other symbols (the time t of a time-varying map) at which it was found."""

    u: tuple[float, ...]
    v: tuple[float, ...]
    radius: float
    fixed: Mapping[sp.Symbol, float] = dataclasses.field(default_factory=dict)


@dataclasses.dataclass(frozen=True)
class _Path:
    point: tuple[sp.Expr, ...]  # u as expressions of the parameter
    parameter: sp.Symbol
    probes: tuple[sp.Rational, ...]
    text: tuple[str, ...]


def prove_unbounded(inputs: Sequence[sp.Symbol], outputs: Sequence[sp.Expr],
                    witnesses: Sequence[Witness]) -> Unbounded | None:
    """Try to prove ω(δ, R) unbounded along paths through sampled witnesses.

    Each witness gives up to three paths, its coordinates near the box's edge
    (|u_i| >= R/2) going out: those coordinates as ±(R + s) with the others held at
    (rounded) values; the diagonal of its orthant; and, for a map with sines and cosines
    of common period T along it, the lattice u₀ ± T·n through the witness, on which the
    periodic factors stay put while the others grow (y·sin y). v is the witness's,
    rounded; the map's other symbols (the time t) keep the witness's values exactly: ω is
    a sup over them, so any one value proves. Increments are values, never derivatives,
    so a kink is crossed as it is (those near the origin resolve on a ray that starts at
    R). None when no increment provably diverges (it oscillates or stays bounded, it is
    too large for sympy, or sympy cannot take the limit): no proof, and no disproof.

    Example
    -------
    >>> y = sp.Symbol("y", real=True)
    >>> proof = prove_unbounded([y], [y * sp.Abs(y)], [Witness((100.0,), (1.0,), 100.0)])
    >>> proof.path, str(proof.limit), proof.probes[0]
    (('100 + s',), 'oo', (0.0, '201.0'))
    """
    tried: set[tuple[tuple[sp.Expr, ...], tuple[sp.Rational, ...], frozenset[object]]] = set()
    for witness in witnesses:
        # exact, not rounded: a rounded time could leave the range it was sampled in
        values = {k: exact(x) for k, x in witness.fixed.items()}
        entries = [e.xreplace(values) for e in outputs]
        step = tuple(_rounded(x) for x in witness.v)
        if not any(step):
            continue
        for path in _paths(inputs, entries, witness):
            key = (path.point, step, frozenset(values.items()))
            if key in tried:
                continue
            tried.add(key)
            proof = _diverges(inputs, entries, path, step)
            if proof is not None:
                return dataclasses.replace(proof, multiple=len(outputs) > 1)
    return None


def _paths(inputs: Sequence[sp.Symbol], entries: Sequence[sp.Expr], witness: Witness
           ) -> list[_Path]:
    s = sp.Dummy("s", positive=True)
    u, radius = witness.u, witness.radius
    signs = [-1 if x < 0 else 1 for x in u]
    edge = [abs(x) >= radius / 2 for x in u]
    # rays start at the witness's radius: with s > 0 sympy then knows the sign of every
    # kink's argument near the origin (Max(s + 1000, 0) is s + 1000), which its limits need
    scale = _rounded(max(radius, 1.0))
    ray = s + scale
    ray_probes = tuple(c * scale for c in (0, 3, 15))
    paths = []
    if any(edge):
        point = tuple(sg * ray if out else _rounded(x)
                      for sg, out, x in zip(signs, edge, u, strict=True))
        paths.append(_Path(point, s, ray_probes, tuple(_text(x) for x in point)))
    diagonal = tuple(sg * ray for sg in signs)
    paths.append(_Path(diagonal, s, ray_probes, tuple(_text(x) for x in diagonal)))
    trig = [a for e in entries for a in e.atoms(sp.sin, sp.cos)]
    if trig and any(edge):
        # the common period along the witness's outgoing direction
        along = {y: _rounded(x) + sg * s if out else _rounded(x)
                 for y, sg, out, x in zip(inputs, signs, edge, u, strict=True)}
        try:
            period = sp.periodicity(sp.Add(*trig).xreplace(along), s)
        except (NotImplementedError, TypeError, ValueError):
            period = None
        if period is not None and period.is_positive:
            n = sp.Dummy("n", integer=True, positive=True)
            point = tuple(x.xreplace({s: period * n}) for x in along.values())
            first = int(sp.ceiling(radius / period))
            named = str(period).replace("*pi", "π").replace("pi", "π")
            text = tuple(f"{float(x.xreplace({s: 0})):.4g} {'-' if sg < 0 else '+'} {named}·n"
                         if out else _text(x)
                         for x, sg, out in zip(along.values(), signs, edge, strict=True))
            paths.append(_Path(point, n, tuple(sp.Integer(c * first) for c in (1, 4, 16)),
                               text))
    return paths


def _diverges(inputs: Sequence[sp.Symbol], entries: Sequence[sp.Expr], path: _Path,
              step: tuple[sp.Rational, ...]) -> Unbounded | None:
    base = dict(zip(inputs, path.point, strict=True))
    moved = {y: x + d for (y, x), d in zip(base.items(), step, strict=True)}
    for k, e in enumerate(entries):
        increment = e.xreplace(moved) - e.xreplace(base)
        if sp.count_ops(increment) > _LIMIT_OPS:
            continue
        try:
            limit = sp.limit(increment, path.parameter, sp.oo)
        except Exception:  # noqa: BLE001 - sympy's series code raises many kinds: no proof
            continue
        # only ±∞ itself: oo·sign(AccumBounds(−4, 4)) (y·sin(y/√2)) proves nothing
        if limit not in (sp.oo, -sp.oo):
            continue
        with flint.ctx.workprec(_ARB_PREC):
            balls = [_enclose(increment, {path.parameter: _arb(p)}) for p in path.probes]
            known = [b for b in balls if b is not None and b.is_finite()]
            if len(known) == len(balls) and all(
                    b.abs_lower() > a.abs_upper() for a, b in zip(known, known[1:],
                                                                  strict=False)):
                shown = tuple((float(p), b.abs_upper().str(4, radius=False))
                              for p, b in zip(path.probes, known, strict=True))
                return Unbounded(k, path.text, path.parameter.name, step, limit, shown)
    return None


# sympy functions and the arb methods that enclose them (the registry's, and the forms
# sympy rewrites them into)
_ARB_FUNCTIONS: dict[type, str] = {
    sp.sin: "sin", sp.cos: "cos", sp.tan: "tan", sp.exp: "exp", sp.log: "log",
    sp.tanh: "tanh", sp.atan: "atan", sp.cosh: "cosh", sp.sinh: "sinh",
    sp.Abs: "__abs__", sp.sign: "sgn",
}


def _enclose(expr: sp.Expr, at: Mapping[sp.Symbol, flint.arb]) -> flint.arb | None:
    """An arb ball that contains the value of ``expr`` at the symbols' values ``at``; None
    for a symbol without a value or an operation it has no enclosure for. A ball may be
    infinite or NaN (outside a domain), never wrong."""
    if expr in at:
        return at[expr]
    if expr.is_Rational:
        return _arb(expr)
    if expr.is_Float:
        return _arb(sp.Rational(expr))  # the float's exact binary value
    if expr is sp.pi:
        return flint.arb.pi()
    if expr is sp.E:
        return flint.arb(1).exp()
    if expr.is_Atom:
        return None
    args = [_enclose(a, at) for a in expr.args]
    known = [a for a in args if a is not None]
    if len(known) < len(args):
        return None
    if isinstance(expr, sp.Add):
        return functools.reduce(lambda a, b: a + b, known)
    if isinstance(expr, sp.Mul):
        return functools.reduce(lambda a, b: a * b, known)
    if isinstance(expr, sp.Pow):
        base, exponent = known
        return base ** int(expr.exp) if expr.exp.is_Integer else base ** exponent
    if isinstance(expr, sp.Min | sp.Max):
        pick = "min" if isinstance(expr, sp.Min) else "max"
        return functools.reduce(lambda a, b: getattr(a, pick)(b), known)
    method = _ARB_FUNCTIONS.get(type(expr))
    if method is None or len(known) != 1:
        return None
    result: flint.arb = getattr(known[0], method)()
    return result


def _rounded(x: float) -> sp.Rational:
    """A nearby short rational (4 significant digits): any point proves, a short one keeps
    sympy's limits fast."""
    return exact(float(f"{x:.4g}"))


def _text(x: sp.Expr) -> str:
    """A coordinate of a ray, ±(R + s), or its rational constant, as short decimals."""
    if x.is_number:
        return f"{float(x):.4g}"
    start = float(x.as_independent(*x.free_symbols)[0])
    return f"{start:.4g} {'-' if start < 0 else '+'} s"


def _vector(items: Sequence[str]) -> str:
    return items[0] if len(items) == 1 else "(" + ", ".join(items) + ")"
