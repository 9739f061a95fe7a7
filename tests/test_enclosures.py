"""The arb enclosures (nlverify/expr/enclosure.py) against mpmath at 50 digits: every
true value of random expressions at points of random boxes lies inside the enclosure;
the non-smooth functions' rules (a kink's derivative is its whole range, a jump's is
refused where it may fire); and refusals where no bound exists."""

from __future__ import annotations

import math
import sys
from fractions import Fraction

import mpmath
import pytest
import sympy as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from nlverify.expr.enclosure import Interval, NoInterval, bound, enclose

X, Y = sp.symbols("x y", real=True)

_LEAVES = st.one_of(
    st.just(X), st.just(Y),
    st.builds(lambda p, q: sp.Rational(p, q), st.integers(-7, 7), st.integers(1, 5)))


def _extend(children: st.SearchStrategy[sp.Expr]) -> st.SearchStrategy[sp.Expr]:
    unary = st.sampled_from([
        sp.sin, sp.cos, sp.tanh, sp.atan, sp.exp, sp.Abs, sp.sinh, sp.cosh,
        lambda e: sp.sqrt(1 + e ** 2), lambda e: sp.log(2 + sp.sin(e)),
        lambda e: e ** 2, lambda e: e ** 3, lambda e: e ** 4, lambda e: -e])
    binary = st.sampled_from([
        lambda a, b: a + b, lambda a, b: a - b, lambda a, b: a * b,
        lambda a, b: a / (1 + b ** 2), lambda a, b: sp.Max(a, b), lambda a, b: sp.Min(a, b)])
    return st.one_of(st.builds(lambda f, e: f(e), unary, children),
                     st.builds(lambda f, a, b: f(a, b), binary, children, children))


EXPRESSIONS = st.recursive(_LEAVES, _extend, max_leaves=7)


@st.composite
def boxes(draw: st.DrawFn) -> dict[sp.Symbol, tuple[float, float]]:
    out = {}
    for s in (X, Y):
        a = draw(st.floats(-4, 4, allow_nan=False))
        w = draw(st.floats(0, 3, allow_nan=False))
        out[s] = (a, a + w)
    return out


def _true_value(expr: sp.Expr, point: dict[sp.Symbol, float]) -> mpmath.mpf:
    f = sp.lambdify((X, Y), expr, modules="mpmath")
    with mpmath.workdps(50):
        return mpmath.mpf(f(mpmath.mpf(point[X]), mpmath.mpf(point[Y])))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(expr=EXPRESSIONS, box=boxes(), fractions=st.lists(
    st.tuples(st.floats(0, 1), st.floats(0, 1)), min_size=1, max_size=6))
def test_every_true_value_lies_in_the_enclosure(expr, box, fractions) -> None:
    try:
        lo, hi = bound(expr, box)
    except NoInterval:
        return  # no bound claimed (e.g. a range too large for a double)
    (ax, bx), (ay, by) = box[X], box[Y]
    points = [(ax, ay), (bx, by), (ax, by), (bx, ay),
              *((ax + s * (bx - ax), ay + t * (by - ay)) for s, t in fractions)]
    for px, py in points:
        value = _true_value(expr, {X: px, Y: py})
        assert lo <= value <= hi, (expr, box, (px, py), value, (lo, hi))


def test_the_square_of_a_range_through_zero_starts_at_zero() -> None:
    # the damping design's β = (c + d)² with |d| ≤ 2, c = 1.99: it vanishes at d = −1.99
    d = sp.Symbol("d", real=True)
    lo, hi = bound((sp.Rational(199, 100) + d) ** 2, {d: (-2, 2)})
    assert lo == 0 and hi >= sp.Rational(399, 100) ** 2
    assert bound(d ** 3, {d: (-2, 1)}) == (-8, 1)
    assert bound(sp.Abs(d) - d ** 2, {d: (-1, 1)})[1] >= 0.25  # true max 1/4 at |d| = 1/2


def test_kinks_are_enclosed_by_the_whole_range_of_their_derivative() -> None:
    # sympy's derivative at a kink is H(0) = 1/2; the enclosure is the pieces' hull
    assert sp.diff(sp.Max(X, 0), X).subs(X, 0) == sp.Rational(1, 2)
    assert bound(sp.diff(sp.Max(X, 0), X), {X: (0, 0)}) == (0, 1)
    assert bound(sp.diff(sp.Abs(X), X), {X: (0, 0)}) == (-1, 1)
    assert bound(sp.Heaviside(X), {X: (-1, 1)}) == (0, 1)
    assert bound(sp.Heaviside(X), {X: (0.5, 1)}) == (1, 1)
    assert bound(sp.sign(X), {X: (-2, -1)}) == (-1, -1)
    sat = sp.diff(sp.Min(sp.Max(X, -1), 1), X)  # the saturation's slope
    assert bound(sat, {X: (0.5, 2)}) == (0, 1)
    assert bound(sat, {X: (-0.5, 0.5)}) == (1, 1)
    # both branches may apply: their hull (a branch is not narrowed to its condition)
    assert bound(sp.Piecewise((X, X < 1), (2, True)), {X: (0, 3)}) == (0, 3)
    assert bound(sp.Piecewise((X, X < 1), (2, True)), {X: (2, 3)}) == (2, 2)


def test_a_jump_has_no_derivative_where_it_may_fire() -> None:
    jump = sp.diff(sp.sign(X), X)  # 2 DiracDelta(x)
    assert bound(jump, {X: (1, 2)}) == (0, 0)
    with pytest.raises(NoInterval, match="jump"):
        bound(jump, {X: (-1, 1)})


@pytest.mark.parametrize("expr, box, why", [
    (1 / X, (-1, 1), "contains 0"),
    (sp.log(X), (0, 1), "logarithm"),
    (sp.sqrt(X - 1), (0, 2), "fractional power"),
    (sp.tan(X), (1, 2), "unbounded"),
    (sp.gamma(X), (1, 2), "no enclosure rule"),
])
def test_no_enclosure_where_no_bound_exists(expr, box, why) -> None:
    with pytest.raises(NoInterval, match=why):
        bound(expr, {X: box})


def test_the_endpoints_are_exact_and_rounded_outward() -> None:
    tenth = Interval.of(Fraction(1, 10))
    lo, hi = tenth.floats()
    assert lo < 0.1 <= hi or lo <= 0.1 < hi  # 1/10 is no double: it lies strictly inside
    assert Fraction(lo) < Fraction(1, 10) < Fraction(hi)
    assert enclose(X * X - X ** 2, {X: (-1, 1)}).fractions == (0, 0)  # sympy folds x*x
    with pytest.raises(NoInterval):
        bound(Y, {X: (0, 1)})  # a symbol without a range


def test_an_enclosure_beyond_the_doubles_rounds_to_infinity_at_once() -> None:
    # cosh(exp(cosh(-3.82))) ~ cosh(e^22.8) has some 10^10 binary digits: never written out
    x = sp.Symbol("x", real=True)
    lo, hi = bound(sp.cosh(sp.exp(sp.cosh(x))), {x: (-3.8247926555142975, -0.875)})
    with mpmath.workdps(50):
        least = mpmath.cosh(mpmath.exp(mpmath.cosh(mpmath.mpf(-0.875))))  # the minimum
    assert least >= lo > 0 and hi == math.inf
    lo, hi = bound(-sp.exp(x), {x: (800, 900)})  # below -2^1024 everywhere
    assert lo == -math.inf and hi == -sys.float_info.max
    lo, hi = bound(sp.Rational(1, 3) + x, {x: (0, 0)})
    assert Fraction(lo) < Fraction(1, 3) < Fraction(hi)
