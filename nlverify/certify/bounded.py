"""Ultimate bounds and regions of attraction of piecewise-polynomial loops, by SOS.

With V = ξᵀPξ (ξ = x − x*) and the box |w_i| ≤ b_i:

* ultimate bound: on every piece, −V' − ε(V − c) = σ₀ + λ(V − c) + Σ σ_k g_k with g_k the
  box (b_i² − w_i²), the piece's conditions and their pairwise products (S-procedure),
  so V' ≤ −ε(V − c) wherever V ≥ c for every admissible w: {V ≤ c} is invariant and
  attracts every trajectory. The smallest such c is found by bisection on the level.
  Where the target is concave in w on a piece whose conditions do not involve w, the
  piece's program is replaced by one over x per vertex of the box (see ``programs_of``).
* region of attraction (w = 0, x* an exact equilibrium): −V' − ε|ξ|² = σ₀ + λ(c − V) + ...,
  so V' < 0 on {V ≤ c} minus x*: the sublevel set lies in the region of attraction. The
  largest such c is found by bisection.

Each bisection step is an SOS feasibility problem re-verified exactly (sos.py): the level
reported is one whose identity holds in rationals.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable, Sequence
from fractions import Fraction

import numpy as np
import sympy as sp

from nlverify.certify import exact
from nlverify.certify.loop import CertLoop
from nlverify.certify.polynomial import (
    Poly,
    combine,
    constant,
    degree_in,
    derivative,
    multiply,
    substitute,
    to_poly,
    variable,
)
from nlverify.certify.sos import (
    SosFamily,
    SosProblem,
    SosResult,
    SosSolver,
    TooLarge,
    solve_sos,
    total_degree,
)
from nlverify.expr.compile import as_expr

_MAX_VERTEX_DIMENSION = 4  # at most 2^4 vertex programs replace one box program


@dataclasses.dataclass(frozen=True)
class LevelCertificate:
    """The certified level c of V = ξᵀPξ (None: none found), with the solver's story."""

    P: exact.RationalMatrix
    level: Fraction | None
    status: str  # the status at the decisive level
    reason: str
    steps: int
    solve_time_s: float
    margins: dict[str, float]
    programs_count: int  # SOS programs per level (pieces, or vertices of each piece)
    # per piece, the exactly verified SOS multipliers: name -> {exponents: coefficient}
    multipliers: list[dict[str, dict[str, float]]] = dataclasses.field(default_factory=list)
    # per program: its piece (and vertex of the box of w) and its variables
    programs: list[dict[str, object]] = dataclasses.field(default_factory=list)


def quadratic(P: exact.RationalMatrix, n_vars: int, n_states: int) -> Poly:
    """V = ξᵀPξ over the first n_states of n_vars variables."""
    return combine(*[(P[i][j], multiply(variable(i, n_vars), variable(j, n_vars)))
                     for i, j in itertools.product(range(n_states), repeat=2) if P[i][j]])


def derivative_along(V: Poly, rhs: list[Poly]) -> Poly:
    """∇V · f for polynomial V and f."""
    return combine(*[(Fraction(1), multiply(derivative(V, i), f)) for i, f in enumerate(rhs)])


@dataclasses.dataclass(frozen=True)
class _Piece:
    """V' on one polynomial piece with the S-procedure's constraints: the box of w, the
    piece's conditions and their pairwise products (``conditions``); ``own``: those free
    of the box (the conditions and their products)."""

    vdot: Poly
    conditions: list[tuple[str, Poly]]
    own: list[tuple[str, Poly]]
    label: str
    rhs: list[Poly]


def pieces_of(cert_loop: CertLoop, V: Poly, with_box: bool) -> list[_Piece]:
    """V' on every polynomial piece, with the S-procedure's constraints: the box of w
    (when ``with_box``; else w = 0), the piece's conditions and their pairwise products."""
    assert cert_loop.pieces is not None
    variables = cert_loop.variables if with_box else cert_loop.states
    n = len(variables)
    nominal = {} if with_box else {s: sp.S.Zero for s in cert_loop.w}
    box = [(f"|{s.name}| <= {float(b):g}",
            combine((b * b, constant(1, n)), (Fraction(-1), to_poly(s ** 2, variables))))
           for s, b in zip(cert_loop.w, cert_loop.w_bound, strict=True)] if with_box else []
    out = []
    for piece in cert_loop.pieces:
        rhs = [to_poly(as_expr(e).xreplace(nominal), variables) for e in piece.rhs]
        conditions = [(f"{g} >= 0", to_poly(as_expr(g).xreplace(nominal), variables))
                      for g in piece.conditions]
        base = box + conditions
        pairs = list(itertools.combinations(range(len(base)), 2))
        products = [(f"({base[i][0]}) ({base[j][0]})", multiply(base[i][1], base[j][1]))
                    for i, j in pairs]
        own = conditions + [p for (i, j), p in zip(pairs, products, strict=True)
                            if i >= len(box)]
        out.append(_Piece(derivative_along(V, rhs), base + products, own, piece.label, rhs))
    return out


@dataclasses.dataclass(frozen=True)
class Program:
    """One SOS program of the bisection: p(c) = target + c·level on a piece (or on one
    vertex of the box of w), with the constraints (name, g, level) and the variables."""

    n: int
    target: Poly
    level: Poly
    constraints: tuple[tuple[str, Poly, Poly], ...]
    label: str
    variables: tuple[str, ...]


def _concave_in_w(cert_loop: CertLoop, target: Poly, conditions: list[tuple[str, Poly]]) -> bool:
    """Is the target concave in w on the piece? Affine in w, or quadratic with
    −vᵀ(∂²p/∂w²)v ≥ 0 there (an SOS program in (x, v), re-verified exactly)."""
    ns, n = len(cert_loop.states), len(cert_loop.variables)
    w = range(ns, n)
    order = degree_in(target, w)
    if order <= 1:
        return True
    if order > 2:
        return False
    # ∂²p/∂w_a∂w_b depends on x only; the w slots carry the direction v
    terms = []
    for a, b in itertools.product(w, repeat=2):
        hessian = derivative(derivative(target, a), b)
        terms.append((Fraction(-1), multiply(hessian, multiply(variable(a, n), variable(b, n)))))
    q = combine(*terms)
    if not q:
        return True
    try:
        return solve_sos(SosProblem(n, q, tuple(conditions),
                                    total_degree(q, conditions))).verified
    except TooLarge:
        return False


def programs_of(cert_loop: CertLoop, piece: _Piece, target: Poly, level: Poly,
                extra: tuple[tuple[str, Poly, Poly], ...]) -> list[Program]:
    """The piece's program over (x, w) with the box, or, when the target is concave in w
    and no condition involves w, one program over x per vertex of the box: a concave
    function's minimum over the box is at a vertex. The vertex programs are smaller and,
    where the certificate is tight at a vertex (a damping term that exactly matches the
    disturbance's worst case), they keep an interior solution the box program lacks."""
    ns, n = len(cert_loop.states), len(cert_loop.variables)
    w = list(range(ns, n))
    constraints = (*extra, *((name, g, {}) for name, g in piece.conditions))
    whole = [Program(n, target, level, constraints, piece.label,
                      tuple(v.name for v in cert_loop.variables))]
    own = [*((name, g) for name, g, _ in extra), *piece.own]
    if not w or len(w) > _MAX_VERTEX_DIMENSION or any(degree_in(g, w) for _, g in own) or any(
            degree_in(g, w) for _, _, g in extra):
        return whole
    if not _concave_in_w(cert_loop, target, piece.own):
        return whole
    out = []
    for signs in itertools.product((1, -1), repeat=len(w)):
        values = {i: s * b for i, s, b in zip(w, signs, cert_loop.w_bound, strict=True)}
        at = ", ".join(f"{cert_loop.w[i - ns].name} = {float(v):g}" for i, v in values.items())
        out.append(Program(
            ns, substitute(target, values), substitute(level, values),
            tuple((name, substitute(g, values), substitute(lv, values))
                  for name, g, lv in (*extra, *((nm, g, {}) for nm, g in piece.own))),
            f"{piece.label}; {at}" if piece.label else at,
            tuple(v.name for v in cert_loop.states)))
    return out


def solve_level(solvers: list[SosSolver], c: Fraction, check: bool
                ) -> tuple[bool, list[SosResult]]:
    """Every piece's program at level c; stops at the first piece that fails."""
    results = []
    for solver in solvers:
        result = solver.solve(c, check=check)
        results.append(result)
        if not (result.verified if check else result.solved):
            return False, results
    return True, results


Feasible = Callable[[Fraction, bool], tuple[bool, list[SosResult]]]


def level_feasibility(programs: Sequence[Program], min_half_degree: int = 0) -> Feasible:
    """The test of one bisection step: every program's SOS family (compiled once) at c."""
    solvers = [SosSolver(SosFamily(
        p.n, p.target, p.level, p.constraints,
        total_degree(p.target, [(name, g) for name, g, _ in p.constraints]),
        min_half_degree)) for p in programs]

    def feasible(c: Fraction, check: bool) -> tuple[bool, list[SosResult]]:
        return solve_level(solvers, c, check)

    return feasible


@dataclasses.dataclass
class Search:
    """The levels tried, in order, with the solver's statuses."""

    tried: list[tuple[Fraction, bool, str]] = dataclasses.field(default_factory=list)
    seconds: float = 0.0

    def run(self, feasible: Feasible, c: Fraction, check: bool = False
            ) -> tuple[bool, list[SosResult]]:
        ok, results = feasible(c, check)
        self.seconds += sum(r.solve_time_s for r in results)
        self.tried.append((c, ok, results[-1].status if results else "not_solved"))
        return ok, results

    def statuses(self) -> str:
        """'infeasible at V-level 1 ... 4096; optimal_inaccurate at 16384'."""
        groups: list[tuple[str, list[Fraction]]] = []
        for c, ok, status in self.tried:
            if ok:
                continue
            if groups and groups[-1][0] == status:
                groups[-1][1].append(c)
            else:
                groups.append((status, [c]))
        return "; ".join(f"{status} at V-level {float(min(cs)):.4g}"
                         + (f" ... {float(max(cs)):.4g}" if len(cs) > 1 else "")
                         for status, cs in groups)


def search_level(feasible: Feasible, max_level: Fraction, floor: Fraction, tolerance: float,
                 smallest: bool) -> tuple[Fraction | None, list[SosResult], Search]:
    """The smallest (or largest) level the solver finds feasible, by bracketing (levels
    ×4 from 1 up to ``max_level``, or ÷4 down to ``floor``) and bisection to the relative
    ``tolerance``; then the exact check there, and at the next levels found feasible
    should it fail."""
    search = Search()
    good: list[Fraction] = []

    def attempt(c: Fraction) -> bool:
        ok, _ = search.run(feasible, c)
        if ok:
            good.append(c)
        return ok

    c = Fraction(1)
    ok = attempt(c)
    if ok == smallest:  # move towards the other end until the answer flips
        step = Fraction(1, 4)
        while c > floor and attempt(c * step) == smallest:
            c *= step
        far = c * step
    else:
        step = Fraction(4)
        while c < max_level and attempt(min(c * step, max_level)) != smallest:
            c = min(c * step, max_level)
        far = min(c * step, max_level)
    lo, hi = sorted((c, far))
    if good and (lo < floor or hi >= max_level or not any(lo <= g <= hi for g in good)):
        lo = hi = (min(good) if smallest else max(good))
    while hi - lo > tolerance * hi:
        mid = exact.rational(float((lo + hi) / 2))
        if attempt(mid) == smallest:
            hi = mid
        else:
            lo = mid
    for level in sorted(good, reverse=not smallest)[:4]:
        ok, results = search.run(feasible, level, check=True)
        if ok:
            return level, results, search
    return None, [], search


def ultimate_bound(cert_loop: CertLoop, P: exact.RationalMatrix, *, epsilon: float,
                   max_level: float, tolerance: float) -> LevelCertificate:
    """The smallest certified level c of the ultimate bound (see the module docstring)."""
    n, ns = len(cert_loop.variables), len(cert_loop.states)
    V = quadratic(P, n, ns)
    eps = exact.rational(epsilon)
    one = constant(1, n)
    try:
        programs = []
        for piece in pieces_of(cert_loop, V, with_box=True):
            target = combine((Fraction(-1), piece.vdot), (-eps, V))
            programs += programs_of(cert_loop, piece, target, combine((eps, one)),
                                    (("V - c", V, combine((Fraction(-1), one))),))
        feasible = level_feasibility(programs)
        if cert_loop.equilibrium:  # V' <= -eps V everywhere: x* attracts every trajectory
            search = Search()
            ok, results = search.run(feasible, Fraction(0), check=True)
            if ok:
                return level_certificate(P, Fraction(0), results, search, programs)
        level, results, search = search_level(feasible, exact.rational(max_level),
                                         exact.rational(1e-6), tolerance, smallest=True)
    except TooLarge as exc:
        return LevelCertificate(P, None, "not_solved", f"too large: {exc}", 0, 0.0, {}, 0)
    return level_certificate(P, level, results, search, programs)


def region_of_attraction(cert_loop: CertLoop, P: exact.RationalMatrix, *, epsilon: float,
                         max_level: float, tolerance: float) -> LevelCertificate:
    """The largest certified level c with {V ≤ c} inside the region of attraction of x*
    for the nominal loop (w = 0)."""
    ns = len(cert_loop.states)
    V = quadratic(P, ns, ns)
    eps = exact.rational(epsilon)
    norm = quadratic(exact.identity(ns), ns, ns)
    try:
        programs = []
        for piece in pieces_of(cert_loop, V, with_box=False):
            target = combine((Fraction(-1), piece.vdot), (-eps, norm))
            programs.append(Program(
                ns, target, {}, (("c - V", combine((Fraction(-1), V)), constant(1, ns)),
                                 *((name, g, {}) for name, g in piece.conditions)),
                piece.label, tuple(cert_loop.names)))
        feasible = level_feasibility(programs, min_half_degree=1)
        level, results, search = search_level(feasible, exact.rational(max_level),
                                         exact.rational(1e-9), tolerance, smallest=False)
    except TooLarge as exc:
        return LevelCertificate(P, None, "not_solved", f"too large: {exc}", 0, 0.0, {}, 0)
    return level_certificate(P, level, results, search, programs)


def level_certificate(P: exact.RationalMatrix, level: Fraction | None,
                      results: list[SosResult], search: Search, programs: list[Program]
                      ) -> LevelCertificate:
    if level is not None:
        status, reason = results[-1].status, ""
    else:
        status = search.tried[-1][2] if search.tried else "not_solved"
        reason = (f"Clarabel: {search.statuses()}" if search.statuses() else
                  "the solver's solutions did not pass the exact re-verification")
    margins = {f"sos_margin_{k}": r.margin for k, r in enumerate(results)}
    multipliers = [{name: {",".join(map(str, m)): float(q) for m, q in poly.items()}
                    for name, poly in r.multipliers.items()} for r in results]
    shown: list[dict[str, object]] = [{"piece": p.label, "variables": list(p.variables)}
             for p in programs[:len(results)]]
    return LevelCertificate(P, level, status, reason, len(search.tried), search.seconds,
                            margins, len(programs), multipliers, shown)


def normalized_lyapunov(a: np.ndarray | None, n: int) -> exact.RationalMatrix:
    """P from AᵀP + PA + I = 0 scaled to λ_max(P) = 1 (the identity when A is None or not
    Hurwitz), as rationals."""
    import scipy.linalg as sla

    if a is None or np.max(np.linalg.eigvals(a).real) >= 0:
        return exact.identity(n)
    P = sla.solve_continuous_lyapunov(a.T, -np.eye(n))
    P = (P + P.T) / 2
    return exact.rational_matrix(P / np.max(np.linalg.eigvalsh(P)), symmetric=True)
