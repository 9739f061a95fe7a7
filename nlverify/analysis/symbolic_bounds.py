"""Symbolic global bounds on the increments of an algebraic map (what sympy can prove).

For an expression h of the inputs, :func:`increment_bound` derives, by structural rules,
a global Lipschitz constant L (sup norm on the inputs) and a global spread W with

    |h(u + v) − h(u)| <= min(L ‖v‖∞, W)   for every u and v,

from the properties the function registry declares (globally Lipschitz with a constant,
bounded) and from interval bounds on sub-expressions. Polynomial entries of degree d >= 2
are not incrementally stable, with ω(δ, R) growing exactly like R^(d − 1).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence

import sympy as sp

from nlverify.evidence import json_number
from nlverify.expr.functions import KNOWN_FUNCTIONS, KnownFunction

INF = math.inf
_DOMAIN_LIMIT = 120  # count_ops above which sympy's continuous_domain is too slow to ask
_EXP_LIMIT = 700.0  # exp(700) is near the largest double: no bound rule above it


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
    growth_order: int | None  # exact, from polynomial entries of degree >= 2
    polynomial_degrees: tuple[int | None, ...]
    reason: str  # why no certificate, or "" when there is one
    singularities: tuple[str, ...]

    def to_json(self) -> dict[str, object]:
        cert = self.certificate
        return {
            "certificate": None if cert is None else {
                "lipschitz": json_number(cert.lipschitz), "spread": json_number(cert.spread),
                "phi": "min(L*delta, W)"},
            "growth_order": self.growth_order,
            "polynomial_degrees": list(self.polynomial_degrees),
            "reason": self.reason,
            "singularities": list(self.singularities),
        }


@functools.cache
def _function_table() -> dict[type, KnownFunction]:
    # The registry's functions keyed by the sympy class they build (sat is Min/Max and is
    # handled structurally).
    x = sp.Symbol("x", real=True)
    table: dict[type, KnownFunction] = {}
    for known in KNOWN_FUNCTIONS.values():
        if known.max_args == 1:
            built = known.build(x)
            if isinstance(built, sp.Function) and built.args == (x,):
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
    if isinstance(expr, sp.Min | sp.Max):
        parts = [_bound(a, inputs) for a in expr.args]
        pick = min if isinstance(expr, sp.Min) else max
        # min/max are 1-Lipschitz in the sup norm of their arguments.
        lo, hi = pick(p.lo for p in parts), pick(p.hi for p in parts)
        return Bound(lo, hi, max(p.lipschitz for p in parts),
                     min(max(p.spread for p in parts), hi - lo))
    if isinstance(expr, sp.Abs):
        inner = _bound(expr.args[0], inputs)
        lo = 0.0 if inner.lo <= 0 <= inner.hi else min(abs(inner.lo), abs(inner.hi))
        return Bound(lo, inner.magnitude, inner.lipschitz,
                     min(inner.spread, inner.magnitude - lo))
    known = _function_table().get(type(expr))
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
        if known.lipschitz is not None:
            lip = known.lipschitz * inner.lipschitz
            spread = min(known.lipschitz * inner.spread, hi - lo)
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
    return int(sp.Poly(sp.expand(expr), *inputs).total_degree())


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


def analyse_symbolic(inputs: Sequence[sp.Symbol], outputs: Sequence[sp.Expr]
                     ) -> SymbolicAnalysis:
    """Certificate, exact polynomial growth order and singularities of a vector map."""
    degrees = tuple(polynomial_degree(e, inputs) for e in outputs)
    growth = max((d - 1 for d in degrees if d is not None and d >= 2), default=None)
    sing = tuple(s for e in outputs for s in singularities(e, inputs))
    bounds: list[Bound] = []
    reason = ""
    if growth is not None:
        reason = f"a polynomial entry of degree {growth + 1}: ω(δ, R) grows like R^{growth}"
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
    return SymbolicAnalysis(certificate, growth, degrees, reason, sing)
