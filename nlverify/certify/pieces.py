"""The smooth pieces of a loop with kinks that are active at a point, and their Jacobians.

A function declared non-smooth (:func:`nlverify.expr.functions.kinks`) has no derivative
at its kinks; sympy's there (Heaviside with H(0) = 1/2) is the average of the pieces'
Jacobians, which is the Jacobian of no piece and decides nothing. Near a point x*, every
kink is replaced by each of its pieces that is active in every neighbourhood of x*:

* ``|g|``: g when g(x*) > 0, −g when g(x*) < 0, and both (on g ≥ 0, g ≤ 0) when
  g(x*) = 0 exactly;
* ``max(a_1, …)``, ``min(a_1, …)`` (``sat`` is made of them): every a_i equal to the max
  (min) at x*, on the set where it is the max (min) of those;
* ``sign(g)``: the constant sign of g(x*); at g(x*) = 0 the loop jumps at x* and no
  Jacobian argument applies.

Kinks nested in kinks are replaced innermost first, so every combination of pieces is
visited, up to :data:`MAX_PIECES`. Which pieces are active is decided exactly: rational
values compared in rationals, other numbers (tanh(1/3)) by arb balls, and a value the
balls cannot separate from 0 leaves the pieces unknown.

Each piece comes with the conditions (each ≥ 0 on the piece, 0 at x*) that select it, so
that a direction can be tested to lie strictly inside it (:func:`invariant_instability`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from fractions import Fraction

import numpy as np
import sympy as sp

from nlverify.certify import exact
from nlverify.expr.compile import as_expr
from nlverify.expr.enclosure import Interval, NoInterval, enclose
from nlverify.expr.functions import kinks
from nlverify.model.stability import characteristic_polynomial, routh_unstable

MAX_PIECES = 64  # combinations of active pieces at one point beyond which none is judged
_ARB_BITS = 256  # precision of the balls that decide the sign of a non-rational value
_REFINEMENTS = 60  # bisections of an eigenvalue's isolating interval

Decide = Callable[[sp.Expr], int | None]
"""The sign (−1, 0, 1) of a kink's argument at the point, or None when it is undecided."""


@dataclasses.dataclass(frozen=True)
class LocalPiece:
    """One smooth piece near the point: the loop's right-hand side where every condition
    holds (each condition is ≥ 0 on the piece and vanishes at the point)."""

    rhs: tuple[sp.Expr, ...]
    conditions: tuple[sp.Expr, ...]
    label: str  # the conditions in words ("" when no kink is active at the point)


@dataclasses.dataclass(frozen=True)
class LocalPieces:
    """The pieces active in every neighbourhood of the point, or why they are unknown."""

    pieces: tuple[LocalPiece, ...]
    reason: str = ""  # non-empty: the pieces are not known (a jump, undecided, too many)
    jump: bool = False  # the point lies on a jump (sign(g) with g = 0 there)
    all_active: bool = True  # every piece of every kink met is active at the point

    @property
    def known(self) -> bool:
        return not self.reason


class _Unknown(Exception):
    """The pieces at the point cannot be enumerated; the message says why."""

    def __init__(self, reason: str, *, jump: bool = False) -> None:
        super().__init__(reason)
        self.jump = jump


def active_pieces(rhs: Sequence[sp.Expr], decide: Decide, *,
                  words: Callable[[sp.Expr], str] = str,
                  limit: int = MAX_PIECES) -> LocalPieces:
    """Every combination of pieces of the kinks in ``rhs`` active at the point.

    Parameters
    ----------
    rhs
        The right-hand side.
    decide
        The sign of an expression at the point (None: undecided); see :func:`exact_sign`
        and :func:`near_sign`.
    words
        How a condition is written in the pieces' labels (e.g. in the loop's own
        coordinates when ``rhs`` is centred).
    limit
        At most this many pieces; beyond it the pieces are unknown.

    Example
    -------
    >>> x = sp.Symbol("x", real=True)
    >>> found = active_pieces([sp.Max(x, -3 * x)], exact_sign({x: 0}))
    >>> sorted(p.rhs[0] for p in found.pieces)  # both are active at x = 0
    [-3*x, x]
    """
    pending: list[tuple[tuple[sp.Expr, ...], tuple[sp.Expr, ...], tuple[str, ...]]] = [
        (tuple(as_expr(e) for e in rhs), (), ())]
    done: list[LocalPiece] = []
    all_active = True
    try:
        while pending:
            exprs, conditions, labels = pending.pop()
            node = _innermost(exprs)
            if node is None:
                done.append(LocalPiece(exprs, conditions, ", ".join(labels)))
                continue
            selections = _selections(node, decide)
            # every piece of this kink meets at the point (all of max's arguments tie)
            all_active = all_active and len(selections) == _piece_count(node)
            for replacement, more in selections:
                pending.append((tuple(e.xreplace({node: replacement}) for e in exprs),
                                conditions + more,
                                labels + tuple(f"{words(c)} >= 0" for c in more)))
            if len(pending) + len(done) > limit:
                raise _Unknown(f"more than {limit} combinations of active pieces")
    except _Unknown as unknown:
        return LocalPieces((), str(unknown), unknown.jump)
    return LocalPieces(tuple(reversed(done)), all_active=all_active)


def _innermost(exprs: Sequence[sp.Expr]) -> sp.Basic | None:
    """A kink of ``exprs`` with no kink in its arguments (the first in sympy's order)."""
    found = sorted(set().union(*(kinks(e) for e in exprs)), key=sp.default_sort_key)
    for node in found:
        if not any(kinks(a) for a in node.args):
            return node
    return None


def _piece_count(node: sp.Basic) -> int:
    """How many pieces the kink has anywhere (0 for sign or Heaviside: a jump, whose
    constant values are never all active)."""
    if isinstance(node, sp.Max | sp.Min):
        return len(node.args)
    return 2 if isinstance(node, sp.Abs) else 0


def _selections(node: sp.Basic, decide: Decide
                ) -> list[tuple[sp.Expr, tuple[sp.Expr, ...]]]:
    """The pieces of one kink (whose arguments are smooth) active at the point, each with
    the conditions that select it."""
    args = node.args
    if isinstance(node, sp.Abs):
        s = _decided(decide, args[0], node)
        if s:
            return [(s * args[0], ())]
        return [(args[0], (args[0],)), (-args[0], (-args[0],))]
    if isinstance(node, sp.sign | sp.Heaviside):
        s = _decided(decide, args[0], node)
        if s == 0:
            raise _Unknown(f"x* lies on the jump of {node} (its argument vanishes there)",
                           jump=True)
        value = sp.Integer(s) if isinstance(node, sp.sign) else sp.Integer(int(s > 0))
        return [(value, ())]
    if isinstance(node, sp.Max | sp.Min):
        flip = 1 if isinstance(node, sp.Max) else -1
        order = {(i, j): _decided(decide, flip * (a - b), node)
                 for i, a in enumerate(args) for j, b in enumerate(args) if i != j}
        out = []
        for i, a in enumerate(args):
            if all(order[i, j] >= 0 for j in range(len(args)) if j != i):
                ties = tuple(sp.expand(flip * (a - b)) for j, b in enumerate(args)
                             if j != i and order[i, j] == 0)
                out.append((a, ties))
        return out
    raise _Unknown(f"no rule splits {type(node).__name__} ({node}) into smooth pieces")


def _decided(decide: Decide, value: sp.Expr, node: sp.Basic) -> int:
    s = decide(value)
    if s is None:
        raise _Unknown(f"cannot decide which piece of {node} is active at x*: "
                       f"{value} cannot be told from 0 there")
    return s


def exact_sign(point: Mapping[sp.Symbol, sp.Expr]) -> Decide:
    """Signs at an exact point: a rational value exactly, any other number by an arb ball
    (undecided when the ball contains 0 and the value is not exactly 0)."""
    def decide(expr: sp.Expr) -> int | None:
        value = as_expr(as_expr(expr).xreplace(dict(point)))
        if value.is_Rational:
            return int(sp.sign(value))
        ball = _ball(value)
        if ball is None or not (ball.positive() or ball.negative()):
            return None
        return 1 if ball.positive() else -1

    return decide


def near_sign(point: Mapping[sp.Symbol, sp.Expr], margin: float) -> Decide:
    """Signs at a point known only approximately: a value within ``margin`` of 0 counts as
    0 (the kink is taken as active); exact arithmetic decides the others."""
    sign = exact_sign(point)

    def decide(expr: sp.Expr) -> int | None:
        value = as_expr(as_expr(expr).xreplace(dict(point)))
        ball = _ball(value)
        if ball is not None and -margin < ball.lo and ball.hi < margin:  # certainly inside
            return 0
        return sign(expr)

    return decide


def _ball(value: sp.Expr) -> Interval | None:
    """An interval (arb endpoints) containing the real number ``value``, or None when it
    has no enclosure (then nothing is claimed about it)."""
    try:
        return enclose(value, {})
    except NoInterval:
        return None


def jacobian_at(piece: LocalPiece, states: Sequence[sp.Symbol],
                point: Mapping[sp.Symbol, sp.Expr]) -> sp.Matrix:
    """∂f/∂x of one piece at the point, exactly (the point's own numbers)."""
    return sp.Matrix(piece.rhs).jacobian(sp.Matrix(list(states))).xreplace(dict(point))


def rational_matrix(a: sp.Matrix) -> exact.RationalMatrix | None:
    """The matrix as Fractions when every entry is rational, else None."""
    if not all(v.is_Rational for v in a):
        return None
    return [[Fraction(int(v.p), int(v.q)) for v in row] for row in a.tolist()]


def holds_for(matrices: Sequence[exact.RationalMatrix], P: np.ndarray, rate: float
              ) -> bool:
    """Whether V = xᵀPx (P rounded to rationals as the LMI's re-check rounds it) decays at
    ``rate`` for the exact rational matrices: P ≻ 0 and −(AᵀP + PA) − 2·rate·P ⪰ 0.

    :func:`nlverify.certify.linear.decay_rate` re-checks the binary values of its float
    matrices; a piece Jacobian such as 1/3 is not one, so the claim is checked once more
    for the matrices themselves.
    """
    p = exact.rational_matrix(P, symmetric=True)
    if not exact.is_psd(p, strict=True):
        return False
    alpha = Fraction(rate)
    for a in matrices:
        pa = exact.matmul(p, a)
        lhs = exact.add((Fraction(-1), exact.transpose(pa)), (Fraction(-1), pa),
                        (-2 * alpha, p))
        if not exact.is_psd(lhs):
            return False
    return True


def piece_jacobians_near(rhs: Sequence[sp.Expr], states: Sequence[sp.Symbol],
                         point: Mapping[sp.Symbol, float], margin: float
                         ) -> list[np.ndarray] | None:
    """The Jacobians (floats) of every piece active at a point known to floating-point
    accuracy (a kink within ``margin`` of it counts as active); None when the pieces are
    unknown there (a jump, an undecided sign, too many)."""
    exact_point = {s: sp.Rational(exact.exact(v)) for s, v in point.items()}
    local = active_pieces(rhs, near_sign(exact_point, margin))
    if not local.known:
        return None
    return [np.array(jacobian_at(p, states, exact_point).evalf(), dtype=float)
            for p in local.pieces]


# --- instability, exactly ---------------------------------------------------------------

_S = sp.Symbol("s")


def _charpoly(a: sp.Matrix) -> sp.Poly:
    coefficients = characteristic_polynomial(a)
    return sp.Poly([sp.Rational(c.numerator, c.denominator) for c in coefficients], _S,
                   domain=sp.QQ)


def _roots_right_of(p: sp.Poly, a: sp.Rational) -> int | None:
    """The number of roots of p with Re s > a (exact Routh array of p(s + a)); None when
    the array degenerates (a root on Re s = a, or a zero entry)."""
    shifted = p.shift(a) if a else p
    return routh_unstable([Fraction(int(c.p), int(c.q)) for c in shifted.all_coeffs()])


def unstable_eigenvalues(a: sp.Matrix) -> int:
    """How many eigenvalues of the rational matrix are proved to lie in Re s > 0 (0 when
    none is, or the exact test cannot tell): exact Routh arrays of det(sI − A) and, when
    that degenerates, of its shift to the right by half the numerical abscissa."""
    p = _charpoly(a)
    count = _roots_right_of(p, sp.Integer(0))
    if count is None:
        abscissa = float(np.max(np.linalg.eigvals(np.array(a.evalf(), dtype=float)).real))
        if abscissa > 0:
            count = _roots_right_of(p, sp.Rational(exact.rational(abscissa / 2)))
    return count or 0


@dataclasses.dataclass(frozen=True)
class Instability:
    """A piece whose dominant eigenvalue λ > 0 has an eigenvector inside the piece."""

    piece: LocalPiece
    eigenvalue: tuple[Fraction, Fraction]  # an isolating interval [lo, hi] of λ
    direction: tuple[float, ...]  # the eigenvector (inside the piece), to show

    @property
    def value(self) -> float:
        return float((self.eigenvalue[0] + self.eigenvalue[1]) / 2)


def invariant_instability(piece: LocalPiece, a: sp.Matrix, states: Sequence[sp.Symbol]
                          ) -> Instability | None:
    """An instability proof for the switched loop from one piece, or None.

    When A (the piece's Jacobian, rational) has a real, simple eigenvalue λ > 0 with a
    real part strictly larger than every other eigenvalue's, the piece's right-hand side
    f_i has a strong unstable manifold tangent to λ's eigenvector v. When every active
    condition c of the piece has ∇c(x*)·v > 0 (or every one < 0, for −v), one branch of
    that manifold lies, near x*, where every condition holds strictly, so there f = f_i:
    it is an orbit of the loop itself that leaves x* from arbitrarily close by, and x*
    is unstable. Everything is decided exactly: λ is isolated in rationals (sympy), the
    dominance by the exact Routh array of det((s + lo)I − A) (one root right of lo < λ),
    v as a column of adj(A − λI) and the signs of ∇c·v at λ by exact root counting.
    """
    if rational_matrix(a) is None:
        return None
    p = _charpoly(a)
    q = p.sqf_part()
    isolated = [interval for interval, _ in q.intervals()]
    if not isolated:
        return None
    lo, hi = (sp.Rational(v) for v in max(isolated, key=lambda iv: iv[1]))
    if q.eval(lo) == 0 or q.eval(hi) == 0:  # λ rational and found exactly
        lo = hi = lo if q.eval(lo) == 0 else hi
    lo, hi = _refine_until(q, lo, hi, lambda lo, hi: lo > 0 or hi <= 0)
    if hi <= 0:
        return None
    # λ dominant and simple: p has exactly one root (with multiplicity) right of some
    # rational below λ
    for k in range(_REFINEMENTS):
        left = lo if lo < hi else lo - (1 + abs(lo)) / 2 ** (k + 4)
        if _roots_right_of(p, left) == 1:
            break
        lo, hi = _bisect(q, lo, hi)
    else:
        return None
    n = len(states)
    adjugate = (a - _S * sp.eye(n)).adjugate()
    column = next((j for j in range(n) for i in range(n)
                   if _sign_at(sp.Poly(adjugate[i, j], _S, domain=sp.QQ), q, lo, hi)),
                  None)
    if column is None:
        return None
    v = [sp.Poly(adjugate[i, column], _S, domain=sp.QQ) for i in range(n)]
    origin = {s: sp.S.Zero for s in states}
    signs = set()
    for c in piece.conditions:
        gradient = [sp.diff(c, s).xreplace(origin) for s in states]
        if not all(g.is_Rational for g in gradient):
            return None
        along = sum((g * vi for g, vi in zip(gradient, v, strict=True)),
                    sp.Poly(0, _S, domain=sp.QQ))
        signs.add(_sign_at(along, q, lo, hi))
    if 0 in signs or len(signs) > 1:
        return None  # v is on the boundary of the piece, or outside it on both sides
    sigma = signs.pop() if signs else 1
    for _ in range(_REFINEMENTS):  # λ to double precision, for the direction shown
        lo, hi = _bisect(q, lo, hi)
    mid = (lo + hi) / 2
    norm = max(abs(float(vi.eval(mid))) for vi in v)
    direction = tuple(float(sigma * vi.eval(mid)) / norm for vi in v)
    return Instability(piece, (Fraction(int(lo.p), int(lo.q)), Fraction(int(hi.p), int(hi.q))),
                       direction)


def _root_in(poly: sp.Poly, lo: sp.Rational, hi: sp.Rational) -> bool:
    return poly.degree() > 0 and poly.count_roots(lo, hi) > 0


def _bisect(q: sp.Poly, lo: sp.Rational, hi: sp.Rational) -> tuple[sp.Rational, sp.Rational]:
    """Half of [lo, hi] that still holds q's only root there (q square-free)."""
    if lo == hi:
        return lo, hi
    mid = (lo + hi) / 2
    if q.eval(mid) == 0:
        return mid, mid
    if q.count_roots(lo, mid) > 0:
        return lo, mid
    return mid, hi


def _refine_until(q: sp.Poly, lo: sp.Rational, hi: sp.Rational,
                  done: Callable[[sp.Rational, sp.Rational], bool]
                  ) -> tuple[sp.Rational, sp.Rational]:
    for _ in range(_REFINEMENTS):
        if done(lo, hi) or lo == hi:
            break
        lo, hi = _bisect(q, lo, hi)
    return lo, hi


def _sign_at(r: sp.Poly, q: sp.Poly, lo: sp.Rational, hi: sp.Rational) -> int:
    """The sign of r at q's only root λ in [lo, hi], exactly (0 when r(λ) = 0)."""
    if r.is_zero:
        return 0
    if lo == hi:
        return int(sp.sign(r.eval(lo)))
    if _root_in(sp.gcd(r, q), lo, hi):
        return 0
    lo, hi = _refine_until(q, lo, hi, lambda lo, hi: not _root_in(r, lo, hi))
    return int(sp.sign(r.eval(lo)))
