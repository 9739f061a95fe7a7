"""Exact stability tests of a state matrix: Routh–Hurwitz on the exact characteristic
polynomial, with no margin and no scale.

The matrix entries are taken as the exact rationals their floating-point values are, the
characteristic polynomial is computed in rational arithmetic (sympy ``DomainMatrix``) and
the Routh array decides: a loop with poles at −2e-10 is as stable as one at −2. Discrete
time (|z| < 1) goes through the bilinear map z = (1 + s)/(1 − s), which sends the unit
disc onto the left half-plane.
"""

from __future__ import annotations

import dataclasses
from fractions import Fraction
from typing import Literal

import numpy as np
import sympy as sp

Domain = Literal["continuous", "discrete"]  # Re p < 0, or |p| < 1


@dataclasses.dataclass(frozen=True)
class Stability:
    """The verdict on a state matrix and its (floating-point) poles."""

    domain: Domain
    stable: bool
    poles: np.ndarray
    unstable: int | None  # poles outside the stable region; None: the Routh array degenerates

    @property
    def margin(self) -> float:
        """Distance of the worst pole from the boundary, relative to the spectrum's scale
        (continuous: −max Re p / max |p|; discrete: 1 − max |p|)."""
        if not self.poles.size:
            return float("inf")
        if self.domain == "discrete":
            return 1.0 - float(np.max(np.abs(self.poles)))
        scale = float(np.max(np.abs(self.poles)))
        return -float(np.max(self.poles.real)) / scale if scale > 0 else 0.0

    @property
    def abscissa(self) -> float:
        """max Re p (continuous) or max |p| (discrete)."""
        if not self.poles.size:
            return float("-inf") if self.domain == "continuous" else 0.0
        values = self.poles.real if self.domain == "continuous" else np.abs(self.poles)
        return float(np.max(values))


def _fraction(v: object) -> Fraction:
    """A rational entry exactly; any other number (sqrt(2), pi) as the double nearest it."""
    if isinstance(v, sp.Rational):
        return Fraction(int(v.p), int(v.q))
    return Fraction(float(v))  # type: ignore[arg-type]


def _fractions(A: np.ndarray | sp.Matrix) -> list[list[Fraction]]:
    if isinstance(A, sp.Matrix):
        return [[_fraction(v) for v in row] for row in A.tolist()]
    return [[Fraction(float(v)) for v in row] for row in np.asarray(A, dtype=float)]


def characteristic_polynomial(A: np.ndarray | sp.Matrix) -> list[Fraction]:
    """Exact coefficients of det(sI − A), highest power first, of the rationals in A."""
    from sympy.polys.domains import QQ
    from sympy.polys.matrices import DomainMatrix

    rows = _fractions(A)
    n = len(rows)
    if n == 0:
        return [Fraction(1)]
    M = DomainMatrix([[QQ(f.numerator, f.denominator) for f in row] for row in rows],
                     (n, n), QQ)
    return [Fraction(int(c.numerator), int(c.denominator)) for c in M.charpoly()]


def routh_unstable(coefficients: list[Fraction]) -> int | None:
    """The number of roots in Re s > 0 (sign changes of the Routh array's first column);
    None when a first-column entry is zero (a root on the imaginary axis, or a degenerate
    array: the polynomial is not Hurwitz either way)."""
    c = list(coefficients)
    while c and c[0] == 0:
        c.pop(0)
    if not c:
        return None
    if c[0] < 0:
        c = [-v for v in c]
    rows = [c[0::2], c[1::2]]
    width = len(rows[0])
    rows[1] += [Fraction(0)] * (width - len(rows[1]))
    for _ in range(len(c) - 2):
        upper, lower = rows[-2], rows[-1]
        if lower[0] == 0:
            return None
        new = [(lower[0] * upper[k + 1] - upper[0] * lower[k + 1]) / lower[0]
               for k in range(width - 1)] + [Fraction(0)]
        rows.append(new)
    first = [r[0] for r in rows[:len(c)]]
    if any(v == 0 for v in first):
        return None
    return sum(1 for a, b in zip(first, first[1:], strict=False) if (a > 0) != (b > 0))


def _bilinear(coefficients: list[Fraction]) -> list[Fraction]:
    """q(s) = (1 − s)^n p((1 + s)/(1 − s)) for p(z) = Σ a_k z^{n−k}."""
    n = len(coefficients) - 1
    q = [Fraction(0)] * (n + 1)  # ascending powers of s
    for k, a in enumerate(coefficients):
        # a z^{n−k} -> a (1 + s)^{n−k} (1 − s)^k
        term = [Fraction(1)]
        for factor in [(1, 1)] * (n - k) + [(1, -1)] * k:
            term = [x + y for x, y in zip([*(v * factor[0] for v in term), Fraction(0)],
                                          [Fraction(0), *(v * factor[1] for v in term)],
                                          strict=True)]
        q = [x + a * y for x, y in zip(q, term, strict=True)]
    return q[::-1]


def stability(A: np.ndarray | sp.Matrix, domain: Domain = "continuous") -> Stability:
    """Exact stability of x' = A x (``continuous``) or x[k+1] = A x[k] (``discrete``).

    Example
    -------
    >>> stability(np.array([[-2e-10]])).stable
    True
    >>> stability(np.array([[0.0, 1.0], [-1.0, 0.0]])).stable  # on the axis
    False
    >>> stability(np.array([[0.5, 1.0], [0.0, -0.9]]), "discrete").stable
    True
    """
    numeric = np.array(A.evalf() if isinstance(A, sp.Matrix) else A, dtype=float)
    poles = np.linalg.eigvals(numeric) if numeric.size else np.zeros(0, dtype=complex)
    p = characteristic_polynomial(A)
    if domain == "discrete":
        q = _bilinear(p)
        # degree drop: p(−1) = 0, a pole on the unit circle at z = −1
        unstable = routh_unstable(q) if q[0] != 0 else None
    else:
        unstable = routh_unstable(p)
    return Stability(domain, unstable == 0, poles, unstable)
