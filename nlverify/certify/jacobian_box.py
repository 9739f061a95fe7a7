"""A Jacobian over a box as J₀ + Σₖ θₖ Mₖ: exact rational constants, and a few scalar
functions θₖ of the box's variables, each enclosed rigorously.

Simplification, before anything is enclosed: every entry is rewritten by sympy into
expressions equal to it (expanded, with trigonometric functions of sums expanded too;
over a common denominator and cancelled; ``trigsimp`` and ``factor`` on smooth entries of
modest size), identities that hold wherever the entry is defined. A term that cancels
(f'(x) − f'(x) written in two ways, such as a feedback-linearizing controller's) is then
0 exactly, and an entry any form of which is a rational number is that number exactly,
not an interval about it.

Parameters: each other entry is a + b·g with a, b rational and g normalized (no
constant term, content 1, no leading minus sign); entries with the same g read one
θ = g(v). So J(v) = J₀ + Σₖ θₖ(v) Mₖ exactly, and for θ in a box Θ that holds every θ(v),
every J(v) lies in the polytope spanned by the matrices at Θ's vertices: entries that move
together ([[−1, g], [−g, −1]]) stay together, where an interval matrix would let them move
apart. With no two entries alike this is the interval matrix.

Enclosure of θₖ over a box: the intersection of the arb ball enclosures
(:mod:`nlverify.expr.enclosure`) of its forms, each of which contains its range, and,
where g is smooth (:func:`nlverify.expr.functions.is_smooth`), of its mean-value form
g(c) + Σᵢ ∂g/∂vᵢ(B)·(Bᵢ − cᵢ), c the box's centre, whose overestimate shrinks with the
square of the box's width where the natural one shrinks with the width.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable, Sequence
from fractions import Fraction

import sympy as sp
from sympy.functions.elementary.hyperbolic import HyperbolicFunction
from sympy.functions.elementary.trigonometric import TrigonometricFunction

from nlverify.certify import exact
from nlverify.expr.enclosure import Interval, NoInterval, compile_enclosure
from nlverify.expr.functions import is_smooth

Box = tuple[Interval, ...]
Enclosure = Callable[[Sequence[Interval]], Interval]
Range = tuple[Fraction, Fraction]

MAX_OPS = 300
"""``trigsimp``, ``factor`` and ``cancel`` are tried on entries up to this size."""
_TRIG = (TrigonometricFunction, HyperbolicFunction)


def forms(expr: sp.Expr) -> list[sp.Expr]:
    """``expr`` and expressions equal to it wherever it is defined, without repeats."""
    out = [expr]

    def add(candidate: sp.Expr) -> None:
        if candidate not in out and not candidate.has(sp.nan, sp.zoo, sp.oo, -sp.oo):
            out.append(candidate)

    expanded = sp.expand(expr)
    add(expanded)
    trig = expanded.has(*_TRIG)
    if trig:
        add(sp.expand(expanded, trig=True))  # sin(2x) − 2 sin(x) cos(x) is 0
    if not is_smooth(expanded) or sp.count_ops(expanded) > MAX_OPS:
        return out
    if trig:
        add(sp.trigsimp(expanded))  # sin(x)² + cos(x)² is 1
    together = sp.together(expanded)
    if sp.denom(together).free_symbols:
        add(sp.cancel(together))
    if expanded.is_polynomial():
        add(sp.factor(expanded))  # x² + 2x + 1 as (x + 1)², whose enclosure is exact
    return out


def exact_value(expr: sp.Expr) -> Fraction | None:
    """The rational number ``expr`` equals, when one of its forms is one."""
    for form in forms(expr):
        if form.is_Rational:
            return Fraction(int(form.p), int(form.q))
    return None


def _split(expr: sp.Expr) -> tuple[Fraction, Fraction, sp.Expr]:
    """(a, b, g) with expr = a + b·g, g normalized as the module docstring says."""
    a, rest = expr.as_coeff_Add()
    if not a.is_Rational:
        a, rest = sp.Integer(0), expr
    b, g = rest.primitive() if rest.is_Add else rest.as_coeff_Mul()
    if not b.is_Rational:
        b, g = sp.Integer(1), rest
    if g.could_extract_minus_sign():
        b, g = -b, -g
    return Fraction(int(a.p), int(a.q)), Fraction(int(b.p), int(b.q)), g


def _meet(a: Interval | None, b: Interval) -> Interval:
    """a ∩ b; both contain the true range, so they meet (the hull if rounding says not)."""
    if a is None:
        return b
    lo, hi = max(a.lo, b.lo), min(a.hi, b.hi)
    return Interval(lo, hi) if lo <= hi else a.hull(b)


@dataclasses.dataclass(frozen=True)
class Parameter:
    """θ = g(v), with its forms' enclosures and, g smooth, those of its gradient."""

    expr: sp.Expr
    reads: tuple[int, ...]  # the variables g reads, by index
    forms: tuple[Enclosure, ...]
    gradient: tuple[tuple[int, Enclosure], ...] | None  # None: g is not smooth

    def _natural(self, box: Sequence[Interval]) -> Interval:
        found: Interval | None = None
        failure: NoInterval | None = None
        for form in self.forms:
            try:
                found = _meet(found, form(box))
            except NoInterval as exc:
                failure = failure or exc
        if found is None:
            assert failure is not None
            raise failure
        return found

    def enclose(self, box: Sequence[Interval]) -> Interval:
        """An interval holding g(v) for every v in the box."""
        natural = self._natural(box)
        if not self.gradient:
            return natural
        centre = _centre(box, self.reads)
        try:
            value = self._natural(centre)
            for i, slope in self.gradient:
                value = value + slope(box) * (box[i] + -centre[i])
        except NoInterval:  # a slope unbounded on the box: the natural form alone
            return natural
        return _meet(natural, value)

    def taylor(self, box: Sequence[Interval], theta: Range
               ) -> tuple[Fraction, dict[int, Fraction], Range] | None:
        """g(v) = g₀ + Σᵢ dᵢ(vᵢ − cᵢ) + r(v) on the box (c its centre), with r(v) in the
        range returned: g₀ and dᵢ are g and ∂g/∂vᵢ at c rounded to doubles (any numbers
        would do: r takes up the difference), r enclosed by the mean value theorem,
        r(v) ∈ g(c) − g₀ + Σᵢ (∂g/∂vᵢ(B) − dᵢ)(Bᵢ − cᵢ), and by θ's range ``theta``
        less the affine part (only the variables of nonzero width have a dᵢ). None where
        g is not smooth or a slope has no enclosure."""
        if not self.gradient:
            return None
        centre = _centre(box, self.reads)
        moving = [(i, slope) for i, slope in self.gradient if box[i].lo < box[i].hi]
        try:
            at_centre = self._natural(centre)
            g0 = _mid(at_centre)
            d = {i: _mid(slope(centre)) for i, slope in moving}
            spread = {i: box[i] + -centre[i] for i in d}
            rest = at_centre + -Interval.of(g0)
            for i, slope in moving:
                rest = rest + (slope(box) + -Interval.of(d[i])) * spread[i]
        except NoInterval:
            return None
        other = Interval.of(*theta) + -Interval.of(g0)
        for i, di in d.items():
            other = other + -(Interval.of(di) * spread[i])
        lo, hi = _meet(rest, other).floats()
        return g0, d, (Fraction(lo), Fraction(hi))


def _centre(box: Sequence[Interval], reads: Sequence[int]) -> list[Interval]:
    """The box with the variables read at its centre (a double where that lies in the
    box: short numbers for the exact vertex matrices)."""
    out = list(box)
    for i in reads:
        out[i] = Interval.of(centre_point(box[i]))
    return out


def centre_point(x: Interval) -> Fraction:
    lo, hi = x.fractions
    mid = Fraction(float((lo + hi) / 2))
    return mid if lo <= mid <= hi else (lo + hi) / 2


def _mid(x: Interval) -> Fraction:
    lo, hi = x.floats()
    return Fraction((lo + hi) / 2)


Generator = tuple[Range, dict[tuple[int, int], Fraction]]


@dataclasses.dataclass(frozen=True)
class BoxForm:
    """J(v) = C + Σ uₗ Nₗ for every v of one box, each uₗ in its range: the polytope of
    the Jacobian over the box, spanned by its vertices."""

    constant: exact.RationalMatrix
    generators: tuple[Generator, ...]

    @property
    def varying(self) -> int:
        return sum(lo < hi for (lo, hi), _ in self.generators)

    def vertices(self) -> list[exact.RationalMatrix]:
        ranges = [r if r[0] < r[1] else (r[0],) for r, _ in self.generators]
        out = []
        for ends in itertools.product(*ranges):
            m = [list(row) for row in self.constant]
            for u, (_, n) in zip(ends, self.generators, strict=True):
                for (i, j), c in n.items():
                    m[i][j] += c * u
            out.append(m)
        return out


@dataclasses.dataclass(frozen=True)
class AffineJacobian:
    """J(v) = J₀ + Σₖ θₖ(v) Mₖ, exactly (see the module docstring)."""

    constant: tuple[tuple[Fraction, ...], ...]
    parameters: tuple[Parameter, ...]
    entries: dict[tuple[int, int], tuple[Fraction, Fraction, int]]  # (a, b, k): a + b·θₖ

    @property
    def size(self) -> int:
        return len(self.constant)

    def matrix(self, theta: Sequence[Fraction]) -> exact.RationalMatrix:
        """J₀ + Σₖ θₖ Mₖ, exactly."""
        out = [list(row) for row in self.constant]
        for (i, j), (a, b, k) in self.entries.items():
            out[i][j] = a + b * theta[k]
        return out

    def form(self, box: Sequence[Interval], theta: Sequence[Range], most: int) -> BoxForm:
        """The polytope of J over the box, θₖ in its range ``theta[k]`` there: each θₖ a
        generator of its own, or, where its first-order Taylor model's remainder is less
        than half θₖ's width, that model, whose affine part in v is shared by every
        entry (entries that move with v together stay together, to first order). The
        θₖ alone where the models would need more than ``most`` generators."""
        plain = self._form(box, theta, taylor=False)
        if plain.varying >= most:
            return plain
        models = self._form(box, theta, taylor=True)
        return models if models.varying <= most else plain

    def _form(self, box: Sequence[Interval], theta: Sequence[Range], taylor: bool) -> BoxForm:
        constant = self.matrix([lo if lo == hi else Fraction(0) for lo, hi in theta])
        generators: list[Generator] = []
        shared: dict[int, dict[tuple[int, int], Fraction]] = {}
        for k, parameter in enumerate(self.parameters):
            lo, hi = theta[k]
            if lo == hi:
                continue
            keys = [(key, b) for key, (_, b, m) in self.entries.items() if m == k]
            model = parameter.taylor(box, theta[k]) if taylor else None
            if model is None or 2 * (model[2][1] - model[2][0]) > hi - lo:
                generators.append(((lo, hi), dict(keys)))
                continue
            g0, d, rest = model
            c = {i: centre_point(box[i]) for i in d}
            for key, b in keys:
                constant[key[0]][key[1]] += b * (g0 - sum(d[i] * c[i] for i in d))
                for i, di in d.items():
                    if di:
                        row = shared.setdefault(i, {})
                        row[key] = row.get(key, Fraction(0)) + b * di
            generators.append((rest, dict(keys)))
        for i, n in shared.items():
            lo_i, hi_i = box[i].floats()
            generators.append(((Fraction(lo_i), Fraction(hi_i)), n))
        return BoxForm(constant, tuple(generators))

    def entry_range(self, key: tuple[int, int], theta: Sequence[Range]) -> tuple[float, float]:
        """The range of one varying entry for θ in the box, rounded outward."""
        a, b, k = self.entries[key]
        ends = sorted((a + b * theta[k][0], a + b * theta[k][1]))
        return exact.down(ends[0]), exact.up(ends[1])


def affine_jacobian(J: sp.Matrix, variables: Sequence[sp.Symbol]) -> AffineJacobian:
    """J simplified and split into constants and parameters over ``variables``.

    Raises
    ------
    NoInterval
        For an entry with no enclosure rule (a function the enclosures do not know).
    """
    n = J.rows
    constant = [[Fraction(0)] * n for _ in range(n)]
    index = {s: i for i, s in enumerate(variables)}
    groups: dict[sp.Expr, int] = {}
    parameters: list[Parameter] = []
    entries: dict[tuple[int, int], tuple[Fraction, Fraction, int]] = {}
    for i, j in itertools.product(range(n), repeat=2):
        entry = J[i, j]
        value = exact_value(entry)
        if value is not None:
            constant[i][j] = value
            continue
        a, b, g = _split(sp.expand(entry))
        if g not in groups:
            groups[g] = len(parameters)
            parameters.append(_parameter(g, (entry - a) / b, variables, index))
        entries[(i, j)] = (a, b, groups[g])
    return AffineJacobian(tuple(tuple(row) for row in constant), tuple(parameters), entries)


def _parameter(g: sp.Expr, written: sp.Expr, variables: Sequence[sp.Symbol],
               index: dict[sp.Symbol, int]) -> Parameter:
    """θ = g, enclosed by its forms and by ``written`` (g as the entry wrote it)."""
    reads = tuple(sorted(index[s] for s in g.free_symbols if s in index))
    enclosures = [compile_enclosure(g, variables)]  # g itself: no rule is the caller's error
    for form in dict.fromkeys([*forms(g)[1:], written]):
        if form == g:
            continue
        try:  # a rewrite may use a function the enclosures have no rule for: skip it
            enclosures.append(compile_enclosure(form, variables))
        except NoInterval:
            continue
    gradient = None
    if reads and is_smooth(g):
        try:
            gradient = tuple((i, compile_enclosure(sp.expand(sp.diff(g, variables[i])),
                                                   variables)) for i in reads)
        except NoInterval:
            gradient = None
    return Parameter(g, reads, tuple(enclosures), gradient)
