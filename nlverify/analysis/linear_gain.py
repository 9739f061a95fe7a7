"""The exact incremental gain of a linear dynamic block: the induced sup-norm gain.

For x' = A x + B u + c, out = C x + D u + d, a deviation v of the input moves the output by
h * v, h(t) = C e^{At} B + D δ(t). With A Hurwitz the block is incrementally stable and the
smallest φ̃ is φ̃(δ) = γ δ with γ = max_i Σ_j (∫₀^∞ |h_ij(t)| dt + |D_ij|), the ∞-induced
norm (attained by v_j(t) = δ sign h_ij(T − t)). Offsets c, d do not move increments.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
import sympy as sp

from nlverify.analysis.l1_norm import coordinates, l1_norm
from nlverify.analysis.symbolic_bounds import polynomial_degree
from nlverify.model.stability import stability


@dataclasses.dataclass(frozen=True)
class LinearBlock:
    """The matrices of a block linear in its states and inputs."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    @property
    def hurwitz(self) -> bool:
        """Every pole in Re s < 0, decided exactly (Routh array), not by rounded poles."""
        return self.A.size == 0 or stability(self.A).stable


def linear_block(states: Sequence[sp.Symbol], dynamics: Sequence[sp.Expr],
                 outputs: Sequence[sp.Expr], inputs: Sequence[sp.Symbol]) -> LinearBlock | None:
    """The matrices when every expression is affine in (states, inputs) with constant
    coefficients, else None. The offsets may depend on anything (r(t), t): they do not
    move increments.

    Example
    -------
    >>> x, u = sp.symbols("x u", real=True)
    >>> linear_block([x], [-2 * x + 3 * u], [x + u], [u]).A.tolist()
    [[-2.0]]
    """
    variables = [*states, *inputs]
    exprs = [*dynamics, *outputs]
    for e in exprs:
        if polynomial_degree(e, variables) not in (0, 1):
            return None
    J = sp.Matrix(exprs).jacobian(variables) if variables else sp.zeros(len(exprs), 0)
    if J.free_symbols:
        return None  # a gain that varies with t or r: not a constant linear block
    M = np.array(J.tolist(), dtype=float).reshape(len(exprs), len(variables))
    n = len(states)
    return LinearBlock(M[:n, :n], M[:n, n:], M[n:, :n], M[n:, n:])


def incremental_gain(block: LinearBlock) -> float | None:
    """γ = max_i Σ_j ‖h_ij‖₁ + |D_ij| for a Hurwitz block, an upper bound on the exact value
    (None when A is not Hurwitz, or in the rare case that the ℓ₁ bound cannot be verified).

    Each ‖h_ij‖₁ is integrated between the sign changes of h_ij in closed form, with a
    rigorous tail bound and every rounding error added (:mod:`nlverify.analysis.l1_norm`):
    the time scales of the poles may be any distance apart.

    Example
    -------
    >>> b = LinearBlock(np.array([[-2.0]]), np.array([[3.0]]), np.array([[1.0]]),
    ...                 np.array([[1.0]]))
    >>> round(incremental_gain(b), 9)  # 3/2 + 1
    2.5
    """
    A, B, C, D = block.A, block.B, block.C, block.D
    direct = np.abs(D)
    if A.size == 0:
        return float(np.max(direct.sum(axis=1))) if direct.size else 0.0
    if not block.hurwitz:
        return None
    coords = coordinates(A)
    if coords is None:
        return None
    rows = []
    for i in range(C.shape[0]):
        row = float(np.sum(direct[i]))
        for j in range(B.shape[1]):
            norm = l1_norm(A, B[:, j], C[i], coords)
            if norm is None:
                return None
            row += norm
        rows.append(float(np.nextafter(row * (1 + 4 * B.shape[1] * np.finfo(float).eps),
                                       np.inf)))
    return max(rows) if rows else 0.0
