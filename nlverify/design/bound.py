"""Bounds over a box of disturbances, built symbolically: sup and inf of |e(x, d)|.

:func:`magnitude_bound` returns an expression B(x) with |e(x, d)| ≤ B(x) for every x and
every d in the box |d_k| ≤ γ_k; :func:`lower_bound` one with |e(x, d)| ≥ L(x) > 0. Each rule
is an inequality that holds for real numbers, so the result is a bound by construction:

- a term free of d bounds itself: |e| ≤ |e|;
- a globally Lipschitz function (constant L, from the function registry) of an argument
  a(x, d) is f(a(x, 0)) + ε with |ε| ≤ L |a(x, d) − a(x, 0)|, so that the nominal part
  cancels (tanh(x + d) − tanh(x) is bounded by |d|);
- a polynomial in d with coefficients c_m(x): |Σ c_m d^m| ≤ Σ |c_m| γ^m (the expansion
  cancels what does not depend on d, e.g. (x + d)² − x² = 2xd + d²);
- |a + b| ≤ |a| + |b|, |ab| = |a||b|, |aⁿ| = |a|ⁿ, |1/a| ≤ 1/L(a);
- |sin|, |cos|, |tanh|, |sign|, |sat| ≤ 1, |atan| ≤ π/2, |min(a, b)|, |max(a, b)| ≤
  max(|a|, |b|);
- below: a function of the disturbances alone is enclosed over the box with arb ball
  arithmetic (:mod:`nlverify.expr.enclosure`): |e| ≥ the least |value| of the
  enclosure, nothing where the enclosure contains 0; |ab| ≥ L(a)L(b) and |aⁿ| ≥ L(a)ⁿ
  only for lower bounds shown ≥ 0 (a lower bound below 0 says nothing of |a|, and its
  square would be a false positive one); for a + Σ b_i with a free of d, |a + Σ b_i| ≥
  σa + Σ L(b_i) − Σ' |b_i| (σ = ±1, the first sum over the b_i that σb_i ≥ 0 is shown
  for, e.g. a square), accepted only where the result is shown positive.

"Shown" is sympy's assumptions (1 + x² > 0 for real x), or an arb enclosure: of a
number, or of an expression whose states enter only through bounded functions (sin,
tanh, ...), each replaced by its range. Anything else (exp or log of a disturbance, a power
with a non-integer exponent) is refused with the subexpression that stops the
construction.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from fractions import Fraction

import sympy as sp

from nlverify.expr.enclosure import Interval, NoInterval, enclose
from nlverify.expr.functions import KNOWN_FUNCTIONS

_LIPSCHITZ = {f.sympy_name: sp.Rational(repr(f.lipschitz)) for f in KNOWN_FUNCTIONS.values()
              if f.lipschitz is not None and f.max_args == 1 and f.sympy_name != "sat"}
_BOUNDED = {sp.sin: sp.Integer(1), sp.cos: sp.Integer(1), sp.tanh: sp.Integer(1),
            sp.sign: sp.Integer(1), sp.atan: sp.pi / 2}


class NoBound(Exception):  # noqa: N818 - a result of the construction, not a failure of it
    """No bound could be built; ``term`` is the subexpression the rules cannot bound."""

    def __init__(self, term: sp.Expr, why: str) -> None:
        self.term = term
        self.why = why
        super().__init__(f"{why}: {term}")


def magnitude_bound(expr: sp.Expr, box: Mapping[sp.Symbol, sp.Expr]) -> sp.Expr:
    """B(x) ≥ sup over the box of |expr(x, d)|.

    Raises
    ------
    NoBound
        When a subexpression is outside the rules above.
    """
    if not expr.has(*box):
        return sp.Abs(expr)
    if any(isinstance(p, sp.Pow) and p.exp.is_negative and p.base.has(*box)
           for p in sp.preorder_traversal(expr)):
        # one fraction, so that the expansion below never expands a disturbed denominator
        # (its written form, 3 + (x + d)**2, is what the lower bound reads)
        numerator, denominator = sp.fraction(sp.together(expr))
        if denominator.has(*box):
            return magnitude_bound(numerator, box) / lower_bound(denominator, box)
    expr, box = _split_lipschitz(expr, box)
    ws = tuple(box)
    expanded = sp.expand(expr, power_exp=False, log=False)
    try:
        poly = sp.Poly(expanded, *ws)
    except sp.PolynomialError:
        return _tree_bound(expanded, box)
    total: sp.Expr = sp.Integer(0)
    for exps, coeff in poly.terms():
        if coeff.has(*ws):  # a generator hid inside a coefficient (Poly's EX domain)
            return _tree_bound(expanded, box)
        total += sp.Abs(coeff) * sp.Mul(*(box[w] ** e for w, e in zip(ws, exps, strict=True)))
    return total


def _split_lipschitz(expr: sp.Expr, box: Mapping[sp.Symbol, sp.Expr]
                     ) -> tuple[sp.Expr, dict[sp.Symbol, sp.Expr]]:
    """Each f(a(x, d)) of a globally Lipschitz f (constant L) as f(a(x, 0)) + ε with
    |ε| ≤ L·|a(x, d) − a(x, 0)|: the nominal f(a(x, 0)) then cancels against α(x)."""
    ws = tuple(box)
    out = dict(box)
    replace: dict[sp.Expr, sp.Expr] = {}
    for node in sp.preorder_traversal(expr):
        if not isinstance(node, sp.Function) or len(node.args) != 1 or \
                not node.args[0].has(*ws) or any(node.has(t) for t in replace):
            continue
        lipschitz = _LIPSCHITZ.get(type(node).__name__)
        if lipschitz is None:
            continue
        arg = node.args[0]
        nominal = arg.xreplace(dict.fromkeys(ws, sp.Integer(0)))
        eps = sp.Dummy("eps", real=True)
        out[eps] = lipschitz * magnitude_bound(arg - nominal, box)
        replace[node] = node.func(nominal) + eps
    return (expr.xreplace(replace), out) if replace else (expr, out)


def _tree_bound(expr: sp.Expr, box: Mapping[sp.Symbol, sp.Expr]) -> sp.Expr:
    ws = tuple(box)
    if not expr.has(*ws):
        return sp.Abs(expr)
    if expr in box:
        return box[expr]
    if isinstance(expr, sp.Add | sp.Mul):
        free = expr.func(*[a for a in expr.args if not a.has(*ws)])
        parts = [_tree_bound(a, box) for a in expr.args if a.has(*ws)]
        return expr.func(sp.Abs(free), *parts)
    if isinstance(expr, sp.Pow):
        base, exponent = expr.args
        if exponent.has(*ws) or not exponent.is_integer:
            raise NoBound(expr, "a power of a disturbance with a non-integer or disturbed "
                                "exponent")
        if exponent > 0:
            return _tree_bound(base, box) ** exponent
        return 1 / lower_bound(base, box) ** (-exponent)
    if isinstance(expr, sp.Abs):
        return magnitude_bound(expr.args[0], box)
    if isinstance(expr, sp.Min | sp.Max):
        return sp.Max(*[magnitude_bound(a, box) for a in expr.args])
    if expr.func in _BOUNDED:
        return _BOUNDED[expr.func]
    raise NoBound(expr, "no rule bounds this function of a disturbance")


def lower_bound(expr: sp.Expr, box: Mapping[sp.Symbol, sp.Expr]) -> sp.Expr:
    """L(x) with 0 < L(x) ≤ inf over the box of |expr(x, d)|, shown positive (sympy for
    an expression of the states, an arb enclosure for a number).

    Raises
    ------
    NoBound
        When no positive lower bound follows from the rules.
    """
    bound = _lower(expr, box)
    if not _shown(bound, strict=True):
        raise NoBound(expr, "cannot show that it stays away from zero over the disturbance "
                            f"box (the best lower bound found, {bound}, is not provably "
                            "positive)")
    return bound


def _lower(expr: sp.Expr, box: Mapping[sp.Symbol, sp.Expr]) -> sp.Expr:
    """A lower bound of |expr| over the box; it may be ≤ 0 (then it says nothing)."""
    ws = tuple(box)
    if not expr.has(*ws):
        return sp.Abs(expr)
    if expr.free_symbols <= set(ws):
        return _enclosed_lower(expr, box)
    if isinstance(expr, sp.Mul):
        return sp.Mul(*[_nonnegative(_lower(a, box)) for a in expr.args])
    if isinstance(expr, sp.Pow) and expr.args[1].is_integer and expr.args[1] > 0 and \
            not expr.args[1].has(*ws):
        return _nonnegative(_lower(expr.args[0], box)) ** expr.args[1]
    if isinstance(expr, sp.Add):
        nominal = expr.xreplace(dict.fromkeys(ws, sp.Integer(0)))
        sign = _sign_somewhere(nominal)
        free = sp.Add(*[sign * a for a in expr.args if not a.has(*ws)])
        disturbed = [a for a in expr.args if a.has(*ws)]
        # σb ≥ 0 (a square): |σb| = σb, so its own lower bound adds; any other b costs |b|
        kept = [a for a in disturbed if (sign * a).is_nonnegative is True]
        lost = [magnitude_bound(a, box) for a in disturbed if a not in kept]
        return free + sp.Add(*[_nonnegative(_lower_or_zero(a, box)) for a in kept]) \
            - sp.Add(*lost)
    raise NoBound(expr, "no rule bounds this expression away from zero")


def _lower_or_zero(expr: sp.Expr, box: Mapping[sp.Symbol, sp.Expr]) -> sp.Expr:
    try:
        return _lower(expr, box)
    except NoBound:
        return sp.Integer(0)  # |e| ≥ 0 always holds


def _nonnegative(bound: sp.Expr) -> sp.Expr:
    """The bound where it is shown ≥ 0, else 0: a lower bound below 0 holds for |a|
    trivially, and multiplied or raised to a power it would claim what does not hold
    ((c − 2)² > 0 from |c + d| ≥ c − 2 with |d| ≤ 2 and c < 2, where c + d vanishes)."""
    return bound if _shown(bound, strict=False) else sp.Integer(0)


def _shown(value: sp.Expr, *, strict: bool) -> bool:
    """value > 0 (strict) or ≥ 0, shown: by sympy's assumptions for an expression of the
    states (1 + x²), else by an arb enclosure, of a number or of the expression with each
    bounded function of the states (sin, tanh, ...) replaced by its range (9 − 6|tanh x|
    lies in [3, 9])."""
    if value.free_symbols and \
            (value.is_positive if strict else value.is_nonnegative) is True:
        return True
    ranges: dict[sp.Symbol, Interval] = {}
    replaced: dict[sp.Expr, sp.Symbol] = {}
    for node in sp.preorder_traversal(value):
        if node.func in _BOUNDED and node not in replaced:
            replaced[node] = sp.Dummy("h", real=True)
    try:
        for node, h in replaced.items():
            size = enclose(_BOUNDED[node.func], {}).hi
            ranges[h] = Interval(-size, size)
        enclosed = enclose(value.xreplace(replaced), ranges)
    except NoInterval:  # a state outside a bounded function: no range to enclose over
        return False
    return enclosed.positive() if strict else bool(enclosed.lo >= 0)


def _enclosed_lower(expr: sp.Expr, box: Mapping[sp.Symbol, sp.Expr]) -> sp.Expr:
    """inf |expr| over the box, from below, for a function of the disturbances alone: the
    least |value| of its arb enclosure, rounded down to 6 digits."""
    ranges = {w: (-sp.Rational(g), sp.Rational(g)) for w, g in box.items()
              if w in expr.free_symbols}
    try:
        enclosed = enclose(expr, ranges)
    except NoInterval as exc:
        raise NoBound(expr, f"no enclosure over the disturbance box ({exc})") from None
    if not (enclosed.positive() or enclosed.negative()):
        lo, hi = enclosed.floats()
        raise NoBound(expr, f"its enclosure over the disturbance box, [{lo:.6g}, {hi:.6g}] "
                            "(arb ball arithmetic), contains 0: it may vanish")
    return _rounded_down(enclosed.magnitude())


def _rounded_down(value: Interval) -> sp.Rational:
    """A decimal with 6 significant digits at most, ≤ the interval's lower end (> 0)."""
    low = value.fractions[0]
    # the decimal exponent of low, to within one (enough: the result stays ≤ low)
    digits = 6 - (len(str(low.numerator)) - len(str(low.denominator)))
    scale = Fraction(10) ** digits
    q = Fraction(math.floor(low * scale)) / scale
    return sp.Rational(q.numerator, q.denominator)


def _sign_somewhere(expr: sp.Expr) -> int:
    """The sign of ``expr`` at the origin of its symbols (or +1 where it vanishes there):
    a lower bound of |e| for a sign-definite e is one of ±e."""
    value = expr.xreplace(dict.fromkeys(expr.free_symbols, sp.Integer(0)))
    try:
        return -1 if bool(value < 0) else 1
    except TypeError:
        return 1
