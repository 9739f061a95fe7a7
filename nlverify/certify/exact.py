"""Exact rational arithmetic for re-verifying certificates.

A solver returns floating-point matrices; a certificate is called proved only when the
inequality it claims holds for rational numbers close to them, checked here without
rounding: positive semidefiniteness by an exact LDLᵀ elimination, square roots rounded
outward.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Mapping, Sequence
from fractions import Fraction
from typing import TypeVar

import numpy as np

RationalMatrix = list[list[Fraction]]
Key = TypeVar("Key", bound=Hashable)

_GRID = 2 ** 40  # solver values are rounded to this dyadic grid: short exact numbers


def rational(value: float) -> Fraction:
    """A float rounded to the nearest multiple of 2⁻⁴⁰ (the exact check does not need
    more digits than the solver has, and short numbers keep the elimination fast)."""
    return Fraction(round(float(value) * _GRID), _GRID)


def exact(value: float) -> Fraction:
    """A float as the rational number it is, digit for digit."""
    return Fraction(float(value))


def rational_matrix(a: np.ndarray, *, symmetric: bool = False) -> RationalMatrix:
    """A float matrix as rationals (symmetrized exactly when ``symmetric``)."""
    a = np.asarray(a, dtype=float)
    if symmetric:
        a = (a + a.T) / 2
    return [[rational(v) for v in row] for row in a]


def to_float(a: RationalMatrix) -> np.ndarray:
    return np.array([[float(v) for v in row] for row in a], dtype=float)


def matmul(a: RationalMatrix, b: RationalMatrix) -> RationalMatrix:
    return [[sum((a[i][k] * b[k][j] for k in range(len(b))), Fraction(0))
             for j in range(len(b[0]))] for i in range(len(a))]


def transpose(a: RationalMatrix) -> RationalMatrix:
    return [list(col) for col in zip(*a, strict=True)]


def add(*terms: tuple[Fraction, RationalMatrix]) -> RationalMatrix:
    """Σ c_k A_k for (c_k, A_k) pairs of matrices of one shape."""
    rows, cols = len(terms[0][1]), len(terms[0][1][0])
    return [[sum((c * a[i][j] for c, a in terms), Fraction(0)) for j in range(cols)]
            for i in range(rows)]


def identity(n: int) -> RationalMatrix:
    return [[Fraction(int(i == j)) for j in range(n)] for i in range(n)]


def is_psd(a: RationalMatrix, *, strict: bool = False) -> bool:
    """Exactly: is the symmetric rational matrix positive semidefinite (definite when
    ``strict``)? Gaussian elimination with symmetric pivoting, no rounding."""
    n = len(a)
    m = [list(row) for row in a]
    if any(m[i][j] != m[j][i] for i in range(n) for j in range(i)):
        return False
    active = list(range(n))
    while active:
        k = max(active, key=lambda i: m[i][i])
        pivot = m[k][k]
        if pivot < 0 or (pivot == 0 and strict):
            return False
        active.remove(k)
        if pivot == 0:  # every diagonal entry left is 0: PSD iff the rest is 0
            return all(m[i][j] == 0 for i in active for j in active)
        for i in active:
            factor = m[i][k] / pivot
            if factor:
                for j in active:
                    m[i][j] -= factor * m[k][j]
    return True


def inverse(a: RationalMatrix) -> RationalMatrix:
    """The exact inverse of a nonsingular rational matrix (Gauss-Jordan)."""
    n = len(a)
    m = [list(row) + identity(n)[i] for i, row in enumerate(a)]
    if len(_reduce(m, n)) < n:
        raise ZeroDivisionError("the matrix is singular")
    return [row[n:] for row in m]


def _reduce(m: RationalMatrix, columns: int) -> list[tuple[int, int]]:
    """Reduce the rows of ``m`` in place to reduced row echelon form over its first
    ``columns`` columns (exact Gauss-Jordan); the (row, column) of every pivot."""
    pivots: list[tuple[int, int]] = []
    row = 0
    for col in range(columns):
        pivot = next((r for r in range(row, len(m)) if m[r][col] != 0), None)
        if pivot is None:
            continue
        m[row], m[pivot] = m[pivot], m[row]
        p = m[row][col]
        m[row] = [v / p for v in m[row]]
        for r in range(len(m)):
            if r != row and m[r][col] != 0:
                f = m[r][col]
                m[r] = [v - f * w for v, w in zip(m[r], m[row], strict=True)]
        pivots.append((row, col))
        row += 1
    return pivots


def quadratic_form(a: RationalMatrix, v: Sequence[Fraction]) -> Fraction:
    return sum((v[i] * a[i][j] * v[j] for i in range(len(v)) for j in range(len(v))),
               Fraction(0))


def sqrt_up(q: Fraction) -> float:
    """A float s with s ≥ √q for certain (checked in rationals)."""
    s = math.sqrt(float(q))
    while Fraction(s) ** 2 < q:
        s = math.nextafter(s, math.inf)
    return s


def sqrt_down(q: Fraction) -> float:
    """A float s ≥ 0 with s ≤ √q for certain."""
    if q <= 0:
        return 0.0
    s = math.sqrt(float(q))
    while s > 0 and Fraction(s) ** 2 > q:
        s = math.nextafter(s, 0.0)
    return s


def down(q: Fraction) -> float:
    """The largest float not above q."""
    f = float(q)
    return f if Fraction(f) <= q else math.nextafter(f, -math.inf)


def up(q: Fraction) -> float:
    """The smallest float not below q."""
    f = float(q)
    return f if Fraction(f) >= q else math.nextafter(f, math.inf)


def least_norm(rows: Mapping[Key, Mapping[int, Fraction]], rhs: Mapping[Key, Fraction]
               ) -> dict[int, Fraction] | None:
    """The least-norm solution δ of A δ = b, exactly: δ = Aᵀy with (AAᵀ) y = b.

    ``rows`` maps a row key to its sparse entries; rows absent from ``rhs`` have b = 0.
    None when the system is inconsistent.
    """
    keys = list(rows)
    index = {k: i for i, k in enumerate(keys)}
    n = len(keys)
    by_column: dict[int, list[tuple[int, Fraction]]] = {}
    for k, row in rows.items():
        for col, v in row.items():
            by_column.setdefault(col, []).append((index[k], v))
    gram = [[Fraction(0)] * n for _ in range(n)]
    for column in by_column.values():
        for i, vi in column:
            for j, vj in column:
                gram[i][j] += vi * vj
    y = _solve_consistent(gram, [rhs.get(k, Fraction(0)) for k in keys])
    if y is None:
        return None
    out: dict[int, Fraction] = {}
    for col, column in by_column.items():
        value = sum((v * y[r] for r, v in column), Fraction(0))
        if value:
            out[col] = value
    return out


def _solve_consistent(m: RationalMatrix, b: list[Fraction]) -> list[Fraction] | None:
    """Some solution of the (possibly singular) symmetric system m y = b, or None."""
    n = len(m)
    a = [list(row) + [b[i]] for i, row in enumerate(m)]
    pivots = _reduce(a, n)
    row = len(pivots)
    if any(a[r][n] != 0 for r in range(row, n)):
        return None
    y = [Fraction(0)] * n
    for r, col in pivots:
        y[col] = a[r][n]
    return y
