"""Rigorous enclosures of expressions over boxes, on python-flint's arb balls.

An :class:`Interval` is a pair of exact endpoints [lo, hi] (exact arb numbers). Every
operation computes its result's endpoints with arb, whose balls hold the true value of
each arithmetic operation and elementary function (tanh, sin, cos, exp, log, sqrt, atan,
powers) with rigorous error bounds, and keeps the ball's lower end as the new lower
endpoint and its upper end as the new upper one: the interval so computed contains every
value the expression takes on the box. The rules are the textbook ones of interval
arithmetic, each of which holds for real numbers:

- sums and products from the endpoints (all four products), even powers and |·| from
  the interval of |x| (so that [−1, 2]² is [0, 4], never [1, 4]), odd powers and the
  monotone functions (exp, log, sqrt, tanh, atan, sinh, asinh, fractional powers) at
  the endpoints, sin and cos at the endpoints and ±1 where an extremum may lie inside,
  tan by arb on the hull ball;
- a division by an interval that contains 0, a log or a fractional power of an interval
  that reaches below 0, a tan across a pole: no enclosure (:class:`NoInterval`, naming
  the sub-expression), never an interval that is not a bound;
- the non-smooth functions and their derivatives, as sympy writes them (see
  :mod:`nlverify.expr.functions`): sign and Heaviside are their values where the
  argument's sign is certain, and their whole ranges ([−1, 1], [0, 1]) where it is not,
  so that a derivative through a kink is the hull of the pieces' derivatives (Clarke's
  generalized Jacobian), not sympy's H(0) = 1/2; DiracDelta (the derivative of a jump)
  is 0 where its argument is certainly nonzero, and has no enclosure where it may vanish;
  a Piecewise is the hull of the branches its conditions may select.

The enclosures bound the real-valued functions; :func:`bound` rounds them outward to
doubles.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from fractions import Fraction
from typing import Any, TypeAlias

import flint
import sympy as sp

from nlverify.expr.compile import as_expr

PREC = 128
"""Bits of the arb numbers: the endpoints are rounded outward at this precision."""

Number: TypeAlias = "int | float | Fraction | sp.Rational"
Range: TypeAlias = "tuple[Number, Number]"


class NoInterval(Exception):  # noqa: N818 - an outcome of the enclosure, named as before
    """No enclosure for this sub-expression on the box; the message names it."""


@contextmanager
def _precision() -> Iterator[None]:
    with flint.ctx.workprec(PREC):
        yield


def _point(value: Number) -> flint.arb:
    """An arb ball holding the number exactly or, for a rational that is no binary number,
    to PREC bits."""
    if isinstance(value, bool):
        raise TypeError("a truth value is not a number")
    if isinstance(value, int | float):
        if isinstance(value, float) and not math.isfinite(value):
            raise NoInterval(f"{value} is not a finite number")
        return flint.arb(value)  # exact: a double and an integer are binary numbers
    q = Fraction(int(value.p), int(value.q)) if isinstance(value, sp.Rational) else value
    return flint.arb(flint.fmpq(q.numerator, q.denominator))


@dataclasses.dataclass(frozen=True, slots=True)
class Interval:
    """[lo, hi], both exact arb numbers, lo ≤ hi, finite."""

    lo: flint.arb
    hi: flint.arb

    @classmethod
    def of_ball(cls, ball: flint.arb, what: object = "") -> Interval:
        """The interval of an arb ball (NoInterval when it is not finite)."""
        if not ball.is_finite():
            raise NoInterval(f"{what} is unbounded or undefined on the region" if what
                             else "unbounded or undefined on the region")
        return cls(ball.lower(), ball.upper())

    @classmethod
    def of(cls, lo: Number, hi: Number | None = None) -> Interval:
        """The interval [lo, hi] (a point when hi is None) of exact or float numbers."""
        a = _point(lo)
        b = a if hi is None else _point(hi)
        out = cls(a.lower(), b.upper())
        if out.hi < out.lo:
            raise ValueError(f"empty interval [{lo}, {hi}]")
        return out

    def ball(self) -> flint.arb:
        """The smallest arb ball (at PREC) holding the interval."""
        return self.lo.union(self.hi)

    @property
    def fractions(self) -> tuple[Fraction, Fraction]:
        return _fraction(self.lo), _fraction(self.hi)

    def floats(self) -> tuple[float, float]:
        """[lo, hi] rounded outward to doubles (±inf, or ±the largest double, beyond the
        doubles' range: an endpoint such as cosh(exp(22)) is never written out exactly)."""
        return _float_down(self.lo), _float_up(self.hi)

    def positive(self) -> bool:
        return bool(self.lo > 0)

    def negative(self) -> bool:
        return bool(self.hi < 0)

    def __add__(self, other: Interval) -> Interval:
        return Interval((self.lo + other.lo).lower(), (self.hi + other.hi).upper())

    def __neg__(self) -> Interval:
        return Interval(-self.hi, -self.lo)

    def __mul__(self, other: Interval) -> Interval:
        products = [a * b for a in (self.lo, self.hi) for b in (other.lo, other.hi)]
        return Interval(min(p.lower() for p in products), max(p.upper() for p in products))

    def magnitude(self) -> Interval:
        """{|x| : x in self}."""
        if self.lo >= 0:
            return self
        if self.hi <= 0:
            return -self
        return Interval(flint.arb(0), max(-self.lo, self.hi))

    def reciprocal(self, what: object) -> Interval:
        if not (self.positive() or self.negative()):
            raise NoInterval(f"{what}: a division by a range that contains 0")
        a, b = flint.arb(1) / self.hi, flint.arb(1) / self.lo
        return Interval(a.lower(), b.upper())

    def power(self, n: int, what: object) -> Interval:
        """{x**n : x in self} for an integer n."""
        if n == 0:
            return Interval.of(1)
        if n < 0:
            return self.power(-n, what).reciprocal(what)
        base = self.magnitude() if n % 2 == 0 else self  # x**n increases on it
        return Interval((base.lo ** n).lower(), (base.hi ** n).upper())

    def monotone(self, f: Callable[[flint.arb], flint.arb], what: object,
                 increasing: bool = True) -> Interval:
        """{f(x) : x in self} for a monotone f defined on the whole interval."""
        a, b = f(self.lo), f(self.hi)
        if not (a.is_finite() and b.is_finite()):
            raise NoInterval(f"{what} is unbounded or undefined on the region")
        return Interval(a.lower(), b.upper()) if increasing else Interval(b.lower(), a.upper())

    def hull(self, other: Interval) -> Interval:
        return Interval(min(self.lo, other.lo), max(self.hi, other.hi))

    def clip(self, lo: int, hi: int) -> Interval:
        """The interval intersected with [lo, hi] (a range the function cannot leave)."""
        return Interval(max(self.lo, flint.arb(lo)), min(self.hi, flint.arb(hi)))


def _fraction(x: flint.arb) -> Fraction:
    man, exp = x.mid().man_exp()
    m, e = int(man), int(exp)
    return Fraction(m * 2 ** e) if e >= 0 else Fraction(m, 2 ** -e)


_DOUBLE_LIMIT = flint.arb(2) ** 1024  # every finite double is below it in magnitude


def _float_down(x: flint.arb) -> float:
    """The largest double ≤ the exact number x."""
    if x >= _DOUBLE_LIMIT:
        return sys.float_info.max
    if x <= -_DOUBLE_LIMIT:
        return -math.inf
    q = _fraction(x)
    f = float(q)
    return math.nextafter(f, -math.inf) if Fraction(f) > q else f


def _float_up(x: flint.arb) -> float:
    """The smallest double ≥ the exact number x."""
    if x <= -_DOUBLE_LIMIT:
        return -sys.float_info.max
    if x >= _DOUBLE_LIMIT:
        return math.inf
    q = _fraction(x)
    f = float(q)
    return math.nextafter(f, math.inf) if Fraction(f) < q else f


Node = Callable[[Sequence[Interval]], Interval]


def _constant(value: Interval) -> Node:
    return lambda v: value


def _sum(parts: list[Node]) -> Node:
    def evaluate(v: Sequence[Interval]) -> Interval:
        out = parts[0](v)
        for p in parts[1:]:
            out = out + p(v)
        return out
    return evaluate


def _product(parts: list[Node]) -> Node:
    def evaluate(v: Sequence[Interval]) -> Interval:
        out = parts[0](v)
        for p in parts[1:]:
            out = out * p(v)
        return out
    return evaluate


def _ball_function(f: Callable[[flint.arb], flint.arb], what: object
                   ) -> Callable[[Interval], Interval]:
    """f on the hull ball (arb's rigorous enclosure; not finite across a pole)."""
    return lambda x: Interval.of_ball(f(x.ball()), what)


def _periodic(f: Callable[[flint.arb], flint.arb], peak: flint.arb, what: object
              ) -> Callable[[Interval], Interval]:
    """sin or cos (``peak``: the offset of its maxima in [0, 2π); minima π later): the
    values at the endpoints, and ±1 where the interval may contain an extremum."""
    def reaches(x: Interval, offset: flint.arb) -> bool:
        # is there an integer k with lo ≤ offset + 2kπ ≤ hi? (yes when it cannot be ruled out)
        period = 2 * flint.arb.pi()
        first = ((x.lo - offset) / period).lower().ceil().upper()
        return bool(first <= ((x.hi - offset) / period).upper())

    def apply(x: Interval) -> Interval:
        a, b = f(x.lo), f(x.hi)
        lo, hi = min(a.lower(), b.lower()), max(a.upper(), b.upper())
        if reaches(x, peak):
            hi = flint.arb(1)
        if reaches(x, peak + flint.arb.pi()):
            lo = flint.arb(-1)
        return Interval(lo, hi).clip(-1, 1)
    return apply


def _log(what: object) -> Callable[[Interval], Interval]:
    def apply(x: Interval) -> Interval:
        if not x.positive():
            raise NoInterval(f"{what}: the logarithm of a range that reaches 0 or below")
        return x.monotone(lambda a: a.log(), what)
    return apply


def _cosh(what: object) -> Callable[[Interval], Interval]:
    return lambda x: x.magnitude().monotone(lambda a: a.cosh(), what)


def _real_power(exponent: Fraction, what: object) -> Callable[[Interval], Interval]:
    """x**q for a non-integer rational q, defined for x ≥ 0 (x > 0 when q < 0)."""
    q = _point(exponent)

    def power(a: flint.arb) -> flint.arb:
        if a == 0:
            return flint.arb(0)
        return a.sqrt() if exponent == Fraction(1, 2) else a ** q

    def apply(x: Interval) -> Interval:
        if x.lo < 0 or (exponent < 0 and not x.positive()):
            raise NoInterval(f"{what}: a fractional power of a range that reaches below 0"
                             if x.lo < 0 else f"{what}: a negative power of a range that "
                             "reaches 0")
        return x.monotone(power, what, increasing=exponent > 0)
    return apply


def _switch(below: int, above: int) -> Callable[[Interval], Interval]:
    """sign (−1, 1) or Heaviside (0, 1): the value where the argument's sign is certain,
    else the hull of both sides, which holds the value at 0 too (sign(0) = 0, sympy's
    H(0) = 1/2) and is Clarke's generalized derivative of a kink: the pieces' hull."""
    def apply(x: Interval) -> Interval:
        if x.positive():
            return Interval.of(above)
        if x.negative():
            return Interval.of(below)
        return Interval.of(min(below, above), max(below, above))
    return apply


def _delta(what: object) -> Callable[[Interval], Interval]:
    def apply(x: Interval) -> Interval:
        if x.positive() or x.negative():
            return Interval.of(0)
        raise NoInterval(f"{what}: a jump of the loop (sign) on the region, so no Jacobian "
                         "bounds its increments there")
    return apply


_UNARY: dict[type, Callable[[object], Callable[[Interval], Interval]]] = {
    sp.exp: lambda w: lambda x: x.monotone(lambda a: a.exp(), w),
    sp.tanh: lambda w: lambda x: x.monotone(lambda a: a.tanh(), w),
    sp.atan: lambda w: lambda x: x.monotone(lambda a: a.atan(), w),
    sp.sinh: lambda w: lambda x: x.monotone(lambda a: a.sinh(), w),
    sp.asinh: lambda w: lambda x: x.monotone(lambda a: a.asinh(), w),
    sp.cosh: _cosh,
    sp.log: _log,
    sp.sin: lambda w: _periodic(lambda a: a.sin(), flint.arb.pi() / 2, w),
    sp.cos: lambda w: _periodic(lambda a: a.cos(), flint.arb(0), w),
    sp.tan: lambda w: _ball_function(lambda a: a.tan(), w),
    sp.Abs: lambda w: Interval.magnitude,
    sp.sign: lambda w: _switch(-1, 1),
    sp.Heaviside: lambda w: _switch(0, 1),
    sp.DiracDelta: _delta,
}


def compile_enclosure(expr: sp.Expr, variables: Sequence[sp.Symbol]
                      ) -> Callable[[Sequence[Interval]], Interval]:
    """A function of the variables' intervals (in the order given) that returns an
    interval containing every value of ``expr`` there.

    Raises
    ------
    NoInterval
        For a sub-expression with no rule or a symbol not among the variables (at compile
        time), or when no enclosure exists on the intervals given (at evaluation).
    """
    index = {s: i for i, s in enumerate(variables)}
    with _precision():
        node = _compile(as_expr(expr), index)

    def evaluate(values: Sequence[Interval]) -> Interval:
        with _precision():
            return node(values)
    return evaluate


def enclose(expr: sp.Expr, box: Mapping[sp.Symbol, Range | Interval]) -> Interval:
    """An interval containing every value of ``expr`` over the box (a range per symbol).

    Raises
    ------
    NoInterval
        As :func:`compile_enclosure`.
    """
    variables = list(box)
    return compile_enclosure(expr, variables)([as_interval(box[s]) for s in variables])


def as_interval(value: Range | Interval) -> Interval:
    return value if isinstance(value, Interval) else Interval.of(value[0], value[1])


def bound(expr: sp.Expr, box: Mapping[sp.Symbol, Range | Interval]) -> tuple[float, float]:
    """[lo, hi] containing expr over the box, rounded outward to doubles.

    Raises
    ------
    NoInterval
        For a sub-expression with no rule, or where the expression is unbounded or
        undefined on the box (the message names it).
    """
    return enclose(expr, box).floats()


def _compile(e: Any, index: Mapping[sp.Symbol, int]) -> Node:
    if isinstance(e, sp.Symbol):
        if e not in index:
            raise NoInterval(f"{e} has no range on the region")
        i = index[e]
        return lambda v: v[i]
    if e.is_Rational:
        return _constant(Interval.of(sp.Rational(e)))
    if e.is_Float:
        return _constant(Interval.of(sp.Rational(e)))  # the binary number it holds
    if e is sp.pi:
        return _constant(Interval.of_ball(flint.arb.pi()))
    if e is sp.E:
        return _constant(Interval.of_ball(flint.arb.const_e()))
    if isinstance(e, sp.Add):
        return _sum([_compile(a, index) for a in e.args])
    if isinstance(e, sp.Mul):
        return _product([_compile(a, index) for a in e.args])
    if isinstance(e, sp.Pow):
        return _power(e, index)
    if isinstance(e, sp.Min | sp.Max):
        return _extremum(e, index)
    if isinstance(e, sp.Piecewise):
        return _piecewise(e, index)
    rule = _UNARY.get(type(e))
    if rule is None or len(e.args) < 1:
        raise NoInterval(f"no enclosure rule for {type(e).__name__} ({e})")
    if len(e.args) > 1 and not isinstance(e, sp.Heaviside):  # Heaviside(x, H0): H0 unused
        raise NoInterval(f"no enclosure rule for {type(e).__name__} of {len(e.args)} "
                         "arguments")
    inner, apply = _compile(e.args[0], index), rule(e)
    return lambda v: apply(inner(v))


def _power(e: sp.Pow, index: Mapping[sp.Symbol, int]) -> Node:
    base, exponent = e.args
    inner = _compile(base, index)
    if exponent.is_Integer:
        n = int(exponent)
        return lambda v: inner(v).power(n, e)
    if exponent.is_Rational:
        apply = _real_power(Fraction(int(exponent.p), int(exponent.q)), e)
        return lambda v: apply(inner(v))
    # b**x = exp(x log b), for b > 0
    return _compile(sp.exp(exponent * sp.log(base, evaluate=False), evaluate=False), index)


def _extremum(e: sp.Min | sp.Max, index: Mapping[sp.Symbol, int]) -> Node:
    parts = [_compile(a, index) for a in e.args]
    pick = min if isinstance(e, sp.Min) else max

    def evaluate(v: Sequence[Interval]) -> Interval:
        values = [p(v) for p in parts]
        return Interval(pick(x.lo for x in values), pick(x.hi for x in values))
    return evaluate


Truth = Callable[[Sequence[Interval]], bool | None]  # True, False, or None: undecided


def _condition(c: Any, index: Mapping[sp.Symbol, int]) -> Truth:
    if c is sp.true or c is sp.false:
        value = bool(c)
        return lambda v: value
    if isinstance(c, sp.And | sp.Or):
        parts = [_condition(a, index) for a in c.args]
        conjunction = isinstance(c, sp.And)

        def combined(v: Sequence[Interval]) -> bool | None:
            values = [p(v) for p in parts]
            if conjunction:
                return False if False in values else (True if all(values) else None)
            return True if True in values else (False if not any(
                x is None for x in values) else None)
        return combined
    if isinstance(c, sp.Not):
        inner = _condition(c.args[0], index)
        return lambda v: None if (t := inner(v)) is None else not t
    if isinstance(c, sp.core.relational.Relational) and not isinstance(c, sp.Eq | sp.Ne):
        difference = _compile(c.lhs - c.rhs, index)  # the condition: difference vs 0
        strict = isinstance(c, sp.StrictLessThan | sp.StrictGreaterThan)
        below = isinstance(c, sp.StrictLessThan | sp.LessThan)

        def decide(v: Sequence[Interval]) -> bool | None:
            d = difference(v)
            if below:
                d = -d  # the condition as d ≥ 0 (or > 0)
            if d.lo > 0 or (not strict and d.lo >= 0):
                return True
            if d.hi < 0 or (strict and d.hi <= 0):
                return False
            return None
        return decide
    raise NoInterval(f"no enclosure rule for the condition {c}")


def _piecewise(e: sp.Piecewise, index: Mapping[sp.Symbol, int]) -> Node:
    branches = [(_compile(value, index), _condition(cond, index)) for value, cond in e.args]

    def evaluate(v: Sequence[Interval]) -> Interval:
        out: Interval | None = None
        for value, cond in branches:
            truth = cond(v)
            if truth is False:
                continue
            here = value(v)
            out = here if out is None else out.hull(here)
            if truth:
                return out
        if out is None:
            raise NoInterval(f"{e} is undefined on the region (no branch applies)")
        raise NoInterval(f"{e} may be undefined on the region (no branch surely applies)")
    return evaluate
