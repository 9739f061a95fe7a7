"""Outward interval bounds of expressions over a box (mpmath's interval arithmetic).

Used for the slopes of the contraction certificate: each Jacobian entry over a region.
Monotone functions that mpmath's interval context lacks (tanh, atan, sinh) are evaluated
at the endpoints at 50 digits and widened outward.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import mpmath
import sympy as sp
from mpmath import iv

from nlverify.expr.compile import as_expr

Interval = Any  # an mpmath interval (iv.mpf); mpmath has no type hints


class NoInterval(Exception):
    """No interval rule for this sub-expression; the message names it."""


def _widened(lo: object, hi: object) -> Interval:
    pad_lo = abs(mpmath.mpf(lo)) * mpmath.mpf("1e-40") + mpmath.mpf("1e-300")
    pad_hi = abs(mpmath.mpf(hi)) * mpmath.mpf("1e-40") + mpmath.mpf("1e-300")
    return iv.mpf([mpmath.mpf(lo) - pad_lo, mpmath.mpf(hi) + pad_hi])


def _monotone(f: Callable[[object], object]) -> Callable[[Interval], Interval]:
    def apply(x: Interval) -> Interval:
        with mpmath.workdps(50):
            return _widened(f(mpmath.mpf(x.a)), f(mpmath.mpf(x.b)))
    return apply


def _cosh(x: Interval) -> Interval:
    a, b = mpmath.mpf(x.a), mpmath.mpf(x.b)
    with mpmath.workdps(50):
        low = mpmath.mpf(1) if a <= 0 <= b else mpmath.cosh(min(abs(a), abs(b)))
        return _widened(low, mpmath.cosh(max(abs(a), abs(b))))


def _sign(x: Interval) -> Interval:
    a, b = x.a, x.b
    return iv.mpf([-1 if a < 0 else (0 if a == 0 else 1), 1 if b > 0 else (0 if b == 0 else -1)])


_FUNCTIONS: dict[Any, Callable[[Interval], Interval]] = {
    sp.tanh: _monotone(mpmath.tanh), sp.atan: _monotone(mpmath.atan),
    sp.sinh: _monotone(mpmath.sinh), sp.exp: iv.exp, sp.log: iv.log, sp.cosh: _cosh,
    sp.sin: iv.sin, sp.cos: iv.cos, sp.Abs: lambda x: abs(x), sp.sign: _sign,
}


def bound(expr: sp.Expr, box: Mapping[sp.Symbol, tuple[float, float]]) -> tuple[float, float]:
    """[lo, hi] containing expr over the box, rounded outward to floats.

    Raises
    ------
    NoInterval
        For a sub-expression with no rule (the message names it).
    """
    value = _eval(as_expr(expr), box)
    lo, hi = mpmath.mpf(value.a), mpmath.mpf(value.b)
    if not (mpmath.isfinite(lo) and mpmath.isfinite(hi)):
        raise NoInterval(f"{expr} is unbounded on the region")
    return (float(mpmath.fsub(lo, 0, rounding="d", prec=53)),
            float(mpmath.fadd(hi, 0, rounding="u", prec=53)))


def _eval(e: sp.Expr, box: Mapping[sp.Symbol, tuple[float, float]]) -> Interval:
    if isinstance(e, sp.Symbol):
        if e not in box:
            raise NoInterval(f"{e} has no range on the region")
        return iv.mpf(list(box[e]))
    if e.is_Rational:
        return iv.mpf(int(e.p)) / int(e.q)
    if e.is_Float:
        return iv.mpf(mpmath.mpf(e))
    if e is sp.pi:
        return iv.pi
    if isinstance(e, sp.Add):
        out = iv.mpf(0)
        for a in e.args:
            out = out + _eval(a, box)
        return out
    if isinstance(e, sp.Mul):
        out = iv.mpf(1)
        for a in e.args:
            out = out * _eval(a, box)
        return out
    if isinstance(e, sp.Pow):
        base, exponent = _eval(e.args[0], box), e.args[1]
        if exponent.is_Integer:
            return base ** int(exponent)
        return base ** _eval(exponent, box)
    if isinstance(e, sp.Min | sp.Max):
        parts = [_eval(a, box) for a in e.args]
        pick = min if isinstance(e, sp.Min) else max
        return iv.mpf([pick(p.a for p in parts), pick(p.b for p in parts)])
    rule = _FUNCTIONS.get(type(e))
    if rule is None or len(e.args) != 1:
        raise NoInterval(f"no interval rule for {type(e).__name__}")
    return rule(_eval(e.args[0], box))
