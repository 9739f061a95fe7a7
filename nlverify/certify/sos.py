"""Sum-of-squares feasibility by Gram matrices (cvxpy + Clarabel), re-verified exactly.

The program: find SOS polynomials σ₀, σ_k with

    p = σ₀ + Σ_k σ_k g_k            (an identity of polynomials),

which proves p ≥ 0 wherever every g_k ≥ 0. Each σ is zᵀQz with a PSD Gram matrix Q over
a monomial vector z. The re-check is rounding and projection (Peyrl and Parrilo, 2008):
the solver's interior Gram matrices are rounded to rationals, projected orthogonally onto
the affine space of the identity's coefficient equations in exact arithmetic (the
least-norm correction of all their entries together), and each projected matrix is
checked positive semidefinite by exact LDLᵀ elimination.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from fractions import Fraction
from typing import Any

import numpy as np

from nlverify.certify import exact
from nlverify.certify.polynomial import (
    Monomial,
    Poly,
    combine,
    degree,
    gram_poly,
    monomials,
    multiply,
)
from nlverify.certify.solver import OPTIMAL, solve

_FACE = 1e-9  # relative size of a diagonal entry taken as zero in the exact check
_DROP = 1e-5  # ... and dropped from σ₀'s basis before solving again on the face
_INTERIOR = 1e-7  # a margin above this leaves room for the exact projection
_MAX_BASIS = 80  # Gram matrices larger than this make the exact check (and Clarabel) slow


class TooLarge(Exception):
    """The SOS program would be too large to solve and verify; the message says how."""


@dataclasses.dataclass(frozen=True)
class SosProblem:
    """p = σ₀ + Σ σ_k g_k over ``n`` variables, every term of total degree ≤ ``degree``."""

    n: int
    target: Poly
    constraints: tuple[tuple[str, Poly], ...]
    degree: int
    min_half_degree: int = 0  # 1: no σ has a constant term (p vanishes to order 2 at 0)


@dataclasses.dataclass(frozen=True)
class SosResult:
    """The solver's status, its margin (smallest eigenvalue bound of σ₀'s Gram matrix),
    whether the identity was re-verified in exact arithmetic, and why not."""

    status: str
    margin: float
    verified: bool
    reason: str
    solve_time_s: float
    multipliers: dict[str, Poly] = dataclasses.field(default_factory=dict)

    @property
    def solved(self) -> bool:
        """The solver found an interior solution (the exact check may still fail)."""
        return self.status == OPTIMAL and self.margin > _INTERIOR


def total_degree(problem_target: Poly, constraints: Sequence[tuple[str, Poly]]) -> int:
    """The smallest even degree that holds p and every g_k."""
    d = max([degree(problem_target), *(degree(g) for _, g in constraints)])
    return d + d % 2


def bases_of(problem: SosProblem) -> list[list[Monomial]]:
    half, low = problem.degree // 2, problem.min_half_degree
    bases = [monomials(problem.n, half, low)]
    for _, g in problem.constraints:
        h = (problem.degree - degree(g)) // 2
        bases.append(monomials(problem.n, h, low) if h >= low else [])
    if max(len(b) for b in bases) > _MAX_BASIS:
        raise TooLarge(f"a Gram matrix of {max(len(b) for b in bases)} monomials "
                       f"({problem.n} variables, degree {problem.degree}); the limit is "
                       f"{_MAX_BASIS}")
    return bases


@dataclasses.dataclass(frozen=True)
class SosFamily:
    """The programs of one bisection on a level c: p(c) = target + c·target_level and
    g_k(c) = g_k + c·level_k. They are compiled once, with c a cvxpy Parameter."""

    n: int
    target: Poly
    target_level: Poly
    constraints: tuple[tuple[str, Poly, Poly], ...]
    degree: int
    min_half_degree: int = 0

    def at(self, c: Fraction) -> SosProblem:
        return SosProblem(self.n, combine((Fraction(1), self.target), (c, self.target_level)),
                          tuple((name, combine((Fraction(1), g), (c, level)))
                                for name, g, level in self.constraints),
                          self.degree, self.min_half_degree)


def solve_sos(problem: SosProblem, *, check: bool = True) -> SosResult:
    """Solve one SOS program (see :class:`SosSolver`)."""
    family = SosFamily(problem.n, problem.target, {},
                       tuple((name, g, {}) for name, g in problem.constraints),
                       problem.degree, problem.min_half_degree)
    return SosSolver(family).solve(Fraction(0), check=check)


class SosSolver:
    """Solves the Gram-matrix SDP of a family at a level c, maximizing a common eigenvalue
    margin t of every Gram matrix (capped at 1), and (with ``check``) re-verifies the
    identity exactly.

    When the margin comes out zero (some σ is forced to vanish along monomials, as where p
    vanishes on a whole face of the set), the monomials whose diagonal entries the solver
    left at zero are dropped and the program is solved again on that face, so that the
    solution verified is interior there.
    """

    def __init__(self, family: SosFamily) -> None:
        self.family = family
        self.bases = bases_of(family.at(Fraction(0)))
        self._compiled: dict[tuple[tuple[Monomial, ...], ...], _Compiled] = {}

    def _run(self, bases: Sequence[Sequence[Monomial]], c: Fraction
             ) -> tuple[str, float, list[np.ndarray | None], float]:
        key = tuple(tuple(b) for b in bases)
        if key not in self._compiled:
            self._compiled[key] = _Compiled(self.family, bases)
        return self._compiled[key].solve(c)

    def solve(self, c: Fraction, *, check: bool = True) -> SosResult:
        bases = self.bases
        status, margin, values, elapsed = self._run(bases, c)
        if status != OPTIMAL:
            return SosResult(status, float("nan"), False, f"solver status {status}", elapsed)
        bases, margin, values, elapsed = reduce_faces(
            lambda reduced: self._run(reduced, c), bases, margin, values, elapsed)
        if not check:
            return SosResult(status, margin, False, "not checked", elapsed)
        started = time.perf_counter()
        verified, reason, multipliers = verify(self.family.at(c), bases, values)
        return SosResult(status, margin, verified, reason,
                         elapsed + time.perf_counter() - started, multipliers)


def gram_map(basis: Sequence[Monomial], g: Poly, rows: dict[Monomial, int]) -> Any:
    """The sparse map vec(Q) (column-major) -> coefficients of (zᵀQz)·g, as (row, column,
    value) triples; new monomials get the next rows."""
    r, col, v = [], [], []
    nb = len(basis)
    for i in range(nb):
        for j in range(nb):
            for mg, coefficient in g.items():
                m = tuple(a + b + e for a, b, e in zip(basis[i], basis[j], mg, strict=True))
                r.append(rows.setdefault(m, len(rows)))
                col.append(i + j * nb)
                v.append(float(coefficient))
    return r, col, v


def sparse_map(triples: Any, n_rows: int, size: int) -> Any:
    import scipy.sparse as sparse

    r, col, v = triples
    return sparse.csr_matrix((v, (r, col)), shape=(n_rows, size * size))


Run = Callable[[list[list[Monomial]]], tuple[str, float, list[np.ndarray | None], float]]


def reduce_faces(run: Run, bases: list[list[Monomial]], margin: float,
                 values: list[np.ndarray | None], elapsed: float
                 ) -> tuple[list[list[Monomial]], float, list[np.ndarray | None], float]:
    """Where the margin is zero, drop the monomials whose diagonal entries the solver left
    at zero and solve again on that face (at most three times): the bases, margin and
    Gram matrices of the last optimal solve, and the seconds spent in all."""
    for _ in range(3):
        if margin > _INTERIOR:
            break
        reduced = [face(b, q, _DROP)[0] if q is not None else []
                   for b, q in zip(bases, values, strict=True)]
        if sum(map(len, reduced)) == sum(map(len, bases)):
            break
        status, margin_r, values_r, seconds = run(reduced)
        elapsed += seconds
        if status != OPTIMAL:
            break
        bases, margin, values = reduced, margin_r, values_r
    return bases, margin, values, elapsed


class _Compiled:
    """The cvxpy problem of a family on given bases, the level a Parameter."""

    def __init__(self, family: SosFamily, bases: Sequence[Sequence[Monomial]]) -> None:
        import cvxpy as cp

        rows: dict[Monomial, int] = {m: i for i, m in enumerate(family.target)}
        polys: list[tuple[Poly, Poly]] = [({(0,) * family.n: Fraction(1)}, {})]
        polys += [(g, level) for _, g, level in family.constraints]
        triples = [(gram_map(b, g, rows), gram_map(b, level, rows) if level else None)
                   for b, (g, level) in zip(bases, polys, strict=True)]
        for m in family.target_level:
            rows.setdefault(m, len(rows))
        n_rows = len(rows)
        rhs0, rhs1 = np.zeros(n_rows), np.zeros(n_rows)
        for m, value in family.target.items():
            rhs0[rows[m]] = float(value)
        for m, value in family.target_level.items():
            rhs1[rows[m]] = float(value)
        self.level = cp.Parameter()
        self.margin = cp.Variable()
        self.grams: list[Any] = []
        expression: Any = 0
        constraints = [self.margin >= 0, self.margin <= 1]
        for basis, (fixed, moving) in zip(bases, triples, strict=True):
            if not basis:
                self.grams.append(None)
                continue
            nb = len(basis)
            q = cp.Variable((nb, nb), symmetric=True)
            self.grams.append(q)
            vec = cp.vec(q, order="F")
            expression = expression + sparse_map(fixed, n_rows, nb) @ vec
            if moving is not None:
                expression = expression + self.level * (sparse_map(moving, n_rows, nb) @ vec)
            constraints.append(q - self.margin * np.eye(nb) >> 0)
        constraints.append(expression == rhs0 + self.level * rhs1)
        self.problem = cp.Problem(cp.Maximize(self.margin), constraints)

    def solve(self, c: Fraction) -> tuple[str, float, list[np.ndarray | None], float]:
        self.level.value = float(c)
        started = time.perf_counter()
        status = solve(self.problem)
        elapsed = time.perf_counter() - started
        if status != OPTIMAL:
            return status, float("nan"), [], elapsed
        return (status, float(self.margin.value),  # type: ignore[arg-type]
                [None if q is None else np.asarray(q.value) for q in self.grams], elapsed)


def multiplied(problem: SosProblem) -> list[Poly]:
    """The polynomial each Gram matrix multiplies: 1 for σ₀, then every g_k."""
    return [{(0,) * problem.n: Fraction(1)}] + [g for _, g in problem.constraints]


def face(basis: Sequence[Monomial], q: np.ndarray, threshold: float
          ) -> tuple[list[Monomial], np.ndarray]:
    """Keep the monomials whose diagonal entry is not (near) zero: in a PSD matrix the
    rows of zero diagonal entries are zero."""
    diagonal = np.diag(q)
    keep = diagonal > threshold * max(1e-300, float(np.max(np.abs(diagonal), initial=0.0)))
    return [m for m, k in zip(basis, keep, strict=True) if k], q[np.ix_(keep, keep)]


def verify(problem: SosProblem, bases: Sequence[Sequence[Monomial]],
           values: Sequence[np.ndarray | None]) -> tuple[bool, str, dict[str, Poly]]:
    """Check p = σ₀ + Σ σ_k g_k in rational arithmetic.

    The solver's Gram matrices are rounded to rationals (near-zero diagonal monomials
    dropped), the exact residual of the identity is removed by the least-norm correction
    of all their entries together (solved in rationals), and every corrected matrix is
    checked positive semidefinite by exact elimination.
    """
    grams: list[tuple[list[Monomial], exact.RationalMatrix, Poly]] = []
    names: list[str] = []
    for basis, value, g, name in zip(bases, values, multiplied(problem),
                                     ["sigma0", *(n for n, _ in problem.constraints)],
                                     strict=True):
        if value is None or not basis:
            continue
        kept, sub = face(basis, (value + value.T) / 2, _FACE)
        if kept:
            grams.append((kept, exact.rational_matrix(sub, symmetric=True), g))
            names.append(name)
    residual = dict(problem.target)
    for basis, gram, g in grams:
        residual = combine((Fraction(1), residual),
                           (Fraction(-1), multiply(gram_poly(basis, gram), g)))
    if residual:
        # unknowns: the upper-triangle entries of every Gram matrix; rows: monomials
        columns: list[tuple[int, int, int]] = []
        rows: dict[Monomial, dict[int, Fraction]] = {}
        for k, (basis, _, g) in enumerate(grams):
            for i in range(len(basis)):
                for j in range(i, len(basis)):
                    col = len(columns)
                    columns.append((k, i, j))
                    weight = Fraction(1 if i == j else 2)
                    base = tuple(a + b for a, b in zip(basis[i], basis[j], strict=True))
                    for mg, coefficient in g.items():
                        m = tuple(a + b for a, b in zip(base, mg, strict=True))
                        row = rows.setdefault(m, {})
                        row[col] = row.get(col, Fraction(0)) + weight * coefficient
        missing = [m for m in residual if m not in rows]
        if missing:
            return False, f"the residual has a monomial {missing[0]} no term can produce", {}
        correction = exact.least_norm(rows, residual)
        if correction is None:
            return False, "the identity's residual cannot be removed exactly", {}
        for col, delta in correction.items():
            k, i, j = columns[col]
            grams[k][1][i][j] += delta
            if i != j:
                grams[k][1][j][i] += delta
    for _, gram, _ in grams:
        if not exact.is_psd(gram):
            return False, "a corrected Gram matrix is not positive semidefinite exactly", {}
    return True, "", {name: gram_poly(basis, gram)
                      for name, (basis, gram, _) in zip(names, grams, strict=True)}
