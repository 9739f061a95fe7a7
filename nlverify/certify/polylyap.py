"""Ultimate bounds with a polynomial V of a chosen degree, searched by SOS.

V is unknown: a polynomial of degree d in ξ = x − x*, its coefficients decision variables
of one SDP together with the Gram matrices of

* V − s (h² + η|ξ|²) = σ_V                     (σ_V SOS over the states)
* −V' − ε(V − 1) = σ₀ + Σ σ_k g_k              (on every polynomial piece, for every
                                                admissible w: g_k the box and the piece's
                                                conditions, with their pairwise products)

where h = y − y* (the output, or |ξ| when y is not polynomial in the states) and
η = 10⁻⁶. The second identity gives V' ≤ −ε(V − 1) everywhere, so V(t) − 1 ≤
(V(0) − 1)e^{−εt}: {V ≤ 1} is invariant and attracts every trajectory; the first gives
h² ≤ V/s there, so |y − y*| ≤ 1/√s ultimately, and V ≥ ηs|ξ|² keeps the solutions from
escaping. Both are linear in (V, s, σ) for fixed ε, which is searched on a logarithmic grid.

Rounding and projection (Peyrl and Parrilo): s is fixed a little below its optimum and the
program solved again for the largest common eigenvalue margin of the Gram matrices; V is
rounded to rationals, the identities' exact residuals are removed by the orthogonal
projection of the rounded Gram matrices onto their affine spaces (sos.verify), and the
projected matrices are checked positive semidefinite by exact elimination.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from collections.abc import Sequence
from fractions import Fraction
from typing import Any

import numpy as np

from nlverify.certify import exact
from nlverify.certify.bounded import derivative_along, pieces_of, search_level
from nlverify.certify.loop import CertLoop
from nlverify.certify.polynomial import (
    Monomial,
    Poly,
    combine,
    constant,
    degree,
    monomials,
    multiply,
    variable,
)
from nlverify.certify.solver import solve
from nlverify.certify.sos import (
    OPTIMAL,
    SosFamily,
    SosProblem,
    SosResult,
    SosSolver,
    TooLarge,
    bases_of,
    gram_map,
    multiplied,
    reduce_faces,
    sparse_map,
    total_degree,
    verify,
)

_ETA = Fraction(1, 10 ** 6)  # V ≥ ηs|ξ|²: radially unbounded, so no finite escape
_S_MAX = 1e8  # s is capped: without disturbances the attracting set shrinks to x*
# ε on a logarithmic grid (half decades), then refined around the best by quarter and
# eighth decades
_GRID = [Fraction(10) ** k for k in range(-2, 2)] + [
    exact.rational(10 ** (k + 0.5)) for k in range(-2, 1)]
_BACKOFF = (1, 10, 100)  # s below its optimum by 2·tolerance times these, in turn


@dataclasses.dataclass(frozen=True)
class PolynomialCertificate:
    """V (exact, over ξ; None: none certified) with V ≥ s·size, V' ≤ −ε(V − 1)."""

    V: Poly | None
    s: Fraction | None
    epsilon: Fraction | None
    status: str
    reason: str
    steps: int
    solve_time_s: float
    margin: float
    programs: list[dict[str, object]]
    multipliers: list[dict[str, dict[str, float]]]


@dataclasses.dataclass(frozen=True)
class _Identity:
    """target(v, s, ε) = c0 + ε c1 + Σ_j v_j (L0_j + ε L1_j) + s S over n variables, to be
    written as σ₀ + Σ σ_k g_k."""

    n: int
    c0: Poly
    c1: Poly
    L0: list[Poly]
    L1: list[Poly]
    S: Poly
    constraints: tuple[tuple[str, Poly], ...]
    degree: int
    label: str
    variables: tuple[str, ...]

    def exact(self, v: Sequence[Fraction], s: Fraction, eps: Fraction) -> SosProblem:
        target = combine((Fraction(1), self.c0), (eps, self.c1), (s, self.S),
                         *((vj, combine((Fraction(1), a), (eps, b)))
                           for vj, a, b in zip(v, self.L0, self.L1, strict=True)))
        return SosProblem(self.n, target, self.constraints, self.degree)


def _identities(cert_loop: CertLoop, size: Poly, d: int) -> tuple[list[Monomial], list[_Identity]]:
    """V's monomials (over the states) and the identities of the program."""
    ns, n = len(cert_loop.states), len(cert_loop.variables)
    basis = monomials(ns, d)
    zero_w = (0,) * (n - ns)
    lifted = [{m + zero_w: Fraction(1)} for m in basis]
    norm = combine(*[(Fraction(1), multiply(variable(i, ns), variable(i, ns)))
                     for i in range(ns)])
    shape_s = combine((Fraction(-1), size), (-_ETA, norm))
    shape = _Identity(ns, {}, {}, [{m: Fraction(1)} for m in basis], [{} for _ in basis],
                      shape_s, (), max(d, total_degree(shape_s, [])), "V >= s h^2",
                      tuple(cert_loop.names))
    out = [shape]
    for piece in pieces_of(cert_loop, {}, with_box=True):
        L0 = [combine((Fraction(-1), derivative_along(m, piece.rhs))) for m in lifted]
        L1 = [combine((Fraction(-1), m)) for m in lifted]
        top = max(degree(p) for p in L0 + L1)
        constraints = tuple(piece.conditions)
        deg = total_degree({(top,) + (0,) * (n - 1): Fraction(1)}, list(constraints))
        out.append(_Identity(n, {}, constant(1, n), L0, L1, {}, constraints, deg,
                             piece.label, tuple(v.name for v in cert_loop.variables)))
    return basis, out


class _Program:
    """The joint SDP on given Gram bases, compiled once; ε and the fixed s Parameters.

    ``best_s``: maximize s (Gram matrices PSD); ``interior``: s fixed, maximize the common
    eigenvalue margin t ≤ 1 of every Gram matrix.
    """

    def __init__(self, identities: Sequence[_Identity], bases: Sequence[Sequence[list[Monomial]]],
                 n_v: int) -> None:
        import cvxpy as cp
        import scipy.sparse as sparse

        self.eps = cp.Parameter(nonneg=True)
        self.s_fixed = cp.Parameter(nonneg=True)
        self.v = cp.Variable(n_v)
        self.s = cp.Variable(nonneg=True)
        self.t = cp.Variable()
        self.grams: list[list[Any]] = []
        cons: list[Any] = []
        for identity, id_bases in zip(identities, bases, strict=True):
            rows: dict[Monomial, int] = {}
            maps = [gram_map(b, g, rows) if b else None
                    for b, g in zip(id_bases, multiplied(identity.exact([Fraction(0)] * n_v,
                                                                       Fraction(0), Fraction(0))),
                                    strict=True)]
            polys = [identity.c0, identity.c1, identity.S, *identity.L0, *identity.L1]
            for p in polys:
                for m in p:
                    rows.setdefault(m, len(rows))
            n_rows = len(rows)

            def vector(p: Poly, rows: dict[Monomial, int] = rows, n_rows: int = n_rows) -> Any:
                out = np.zeros(n_rows)
                for m, c in p.items():
                    out[rows[m]] = float(c)
                return out

            def matrix(ps: Sequence[Poly], rows: dict[Monomial, int] = rows,
                       n_rows: int = n_rows) -> Any:
                r = [rows[m] for j, p in enumerate(ps) for m in p]
                c = [j for j, p in enumerate(ps) for _ in p]
                vals = [float(x) for p in ps for x in p.values()]
                return sparse.csr_matrix((vals, (r, c)), shape=(n_rows, n_v))

            lhs: Any = 0
            grams: list[Any] = []
            for b, triples in zip(id_bases, maps, strict=True):
                if not b:
                    grams.append(None)
                    continue
                q = cp.Variable((len(b), len(b)), symmetric=True)
                grams.append(q)
                lhs = lhs + sparse_map(triples, n_rows, len(b)) @ cp.vec(q, order="F")
                cons.append(q - self.t * np.eye(len(b)) >> 0)
            self.grams.append(grams)
            rhs = (vector(identity.c0) + self.eps * vector(identity.c1)
                   + self.s * vector(identity.S) + matrix(identity.L0) @ self.v
                   + self.eps * (matrix(identity.L1) @ self.v))
            cons.append(lhs == rhs)
        self.best_s = cp.Problem(cp.Maximize(self.s), [*cons, self.t == 0, self.s <= _S_MAX])
        self.interior = cp.Problem(cp.Maximize(self.t),
                                   [*cons, self.t <= 1, self.s == self.s_fixed])

    def maximize_s(self, eps: Fraction) -> tuple[str, float]:
        self.eps.value = float(eps)
        status = solve(self.best_s)
        return status, float(self.s.value) if status == OPTIMAL else float("nan")  # type: ignore[arg-type]

    def margin(self, eps: Fraction, s: Fraction
               ) -> tuple[str, float, list[list[np.ndarray | None]], np.ndarray | None]:
        self.eps.value, self.s_fixed.value = float(eps), float(s)
        status = solve(self.interior)
        if status != OPTIMAL:
            return status, float("nan"), [], None
        values = [[None if q is None else np.asarray(q.value) for q in grams]
                  for grams in self.grams]
        return status, float(self.t.value), values, np.asarray(self.v.value)  # type: ignore[arg-type]


def polynomial_bound(cert_loop: CertLoop, size: Poly, d: int, tolerance: float
                     ) -> PolynomialCertificate:
    """The largest certified s (see the module docstring) for V of degree d."""
    started = time.perf_counter()
    basis, identities = _identities(cert_loop, size, d)
    try:
        bases = [bases_of(SosProblem(i.n, {}, i.constraints, i.degree)) for i in identities]
    except TooLarge as exc:
        return _none(f"too large: {exc}", "not_solved", 0, 0.0)
    program = _Program(identities, bases, len(basis))
    tried: dict[Fraction, tuple[str, float]] = {}

    def at(eps: Fraction) -> float:
        if eps not in tried:
            tried[eps] = program.maximize_s(eps)
        status, s = tried[eps]
        return s if status == OPTIMAL and s > 1e-12 else -math.inf  # s > 0 once rounded

    best = max(_GRID, key=at)
    for step in (Fraction(10) ** Fraction(1, 4), Fraction(10) ** Fraction(1, 8)):
        ratio = exact.rational(float(step))
        best = max((best / ratio, best, best * ratio), key=at)
    steps = len(tried)
    if at(best) == -math.inf:
        statuses = sorted({status for status, _ in tried.values()})
        return _none(f"no V of degree {d} found at any epsilon tried (Clarabel: "
                     f"{', '.join(statuses)})", statuses[-1], steps,
                     time.perf_counter() - started)
    reason = ""
    for backoff in _BACKOFF:
        s = exact.rational(at(best) * (1 - 2 * tolerance * backoff))
        status, margin, values, v = program.margin(best, s)
        steps += 1
        if status != OPTIMAL or v is None:
            reason = f"the margin program at fixed s is {status}"
            continue
        faced, margin, values, v = _reduce(identities, bases, values, v, margin, best, s)
        v_exact = [exact.rational(x) for x in v]
        multipliers, reason = _verify(identities, faced, values, v_exact, s, best)
        if not reason:
            V = {m: c for m, c in zip(basis, v_exact, strict=True) if c}
            return PolynomialCertificate(
                V, s, best, OPTIMAL, "", steps, time.perf_counter() - started, margin,
                [{"piece": i.label, "variables": list(i.variables)} for i in identities],
                multipliers)
    return _none(f"the exact re-verification failed: {reason}", OPTIMAL, steps,
                 time.perf_counter() - started)


def output_range(V: Poly, h: Poly, n: int, tolerance: float
                 ) -> tuple[Fraction | None, Fraction | None, float, int]:
    """Certified β₊, β₋ with −β₋ ≤ h ≤ β₊ on {V ≤ 1} (None: none found): the smallest β
    with β ∓ h = σ₀ + σ₁(1 − V), by bisection on β, each re-verified exactly; the seconds
    and programs spent."""
    one = constant(1, n)
    slack = combine((Fraction(1), one), (Fraction(-1), V))
    out: list[Fraction | None] = []
    seconds, steps = 0.0, 0
    for sign in (Fraction(-1), Fraction(1)):
        target = combine((sign, h))
        nothing: Poly = {}
        try:
            solver = SosSolver(SosFamily(n, target, one, (("1 - V", slack, nothing),),
                                         total_degree(target, [("1 - V", slack)])))
        except TooLarge:
            out.append(None)
            continue

        def feasible(c: Fraction, check: bool, solver: SosSolver = solver
                     ) -> tuple[bool, list[SosResult]]:
            result = solver.solve(c, check=check)
            return (result.verified if check else result.solved), [result]

        level, _, search = search_level(feasible, Fraction(10) ** 6, Fraction(1, 10 ** 9),
                                        tolerance, smallest=True)
        out.append(level)
        seconds += search.seconds
        steps += len(search.tried)
    return out[0], out[1], seconds, steps


def _reduce(identities: Sequence[_Identity], bases: list[list[list[Monomial]]],
            values: list[list[np.ndarray | None]], v: np.ndarray, margin: float,
            eps: Fraction, s: Fraction) -> tuple[list[list[list[Monomial]]], float,
                                                 list[list[np.ndarray | None]], np.ndarray]:
    """Face reduction of the joint program (sos.reduce_faces on the flattened bases), with
    the V of the solve whose Gram matrices are kept."""
    sizes = [len(b) for b in bases]
    flat_values: list[np.ndarray | None] = list(itertools.chain(*values))
    solved: dict[int, np.ndarray] = {id(flat_values): v}

    def split(flat: Sequence[Any], sizes: Sequence[int]) -> list[list[Any]]:
        out, k = [], 0
        for size in sizes:
            out.append(list(flat[k:k + size]))
            k += size
        return out

    def run(flat: list[list[Monomial]]) -> tuple[str, float, list[np.ndarray | None], float]:
        begun = time.perf_counter()
        program = _Program(identities, split(flat, sizes), len(v))
        status, t, vals, v_new = program.margin(eps, s)
        chained: list[np.ndarray | None] = list(itertools.chain(*vals))
        if v_new is not None:
            solved[id(chained)] = v_new
        return status, t, chained, time.perf_counter() - begun

    flat_bases, margin, kept, _ = reduce_faces(
        run, list(itertools.chain(*bases)), margin, flat_values, 0.0)
    return split(flat_bases, sizes), margin, split(kept, sizes), solved[id(kept)]


def _verify(identities: Sequence[_Identity], bases: Sequence[Sequence[list[Monomial]]],
            values: Sequence[Sequence[np.ndarray | None]], v: Sequence[Fraction],
            s: Fraction, eps: Fraction) -> tuple[list[dict[str, dict[str, float]]], str]:
    """Every identity in rationals for the rounded V; the reason of the first that fails."""
    out = []
    for identity, b, vals in zip(identities, bases, values, strict=True):
        ok, reason, multipliers = verify(identity.exact(v, s, eps), b, vals)
        if not ok:
            return [], f"{identity.label or 'the loop'}: {reason}"
        out.append({name: {",".join(map(str, m)): float(q) for m, q in poly.items()}
                    for name, poly in multipliers.items()})
    return out, ""


def _none(reason: str, status: str, steps: int, seconds: float) -> PolynomialCertificate:
    return PolynomialCertificate(None, None, None, status, reason, steps, seconds,
                                 float("nan"), [], [])
