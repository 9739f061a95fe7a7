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

from nlverify.analysis.symbolic_bounds import polynomial_degree

_MAX_POINTS = 400_000  # grid points of the impulse-response integral (stiff blocks: none)


@dataclasses.dataclass(frozen=True)
class LinearBlock:
    """The matrices of a block linear in its states and inputs."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    @property
    def hurwitz(self) -> bool:
        return bool(self.A.size == 0 or np.max(np.linalg.eigvals(self.A).real) < 0)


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
    """γ = max_i Σ_j ‖h_ij‖₁ + |D_ij| for a Hurwitz block (None when A is not Hurwitz or
    its time scales are too far apart for the grid).

    The integral is the trapezoid rule on a grid of 1/50 of the fastest time constant,
    up to 60 slowest time constants (the tail is below e^-60 of the peak), with the exact
    transition matrix expm(A dt) per step: relative error about 1e-4 or less (3e-5 on a
    first-order lag, an over-estimate there since |h| is convex).

    Example
    -------
    >>> b = LinearBlock(np.array([[-2.0]]), np.array([[3.0]]), np.array([[1.0]]),
    ...                 np.array([[1.0]]))
    >>> round(incremental_gain(b), 3)  # 3/2 + 1
    2.5
    """
    A, B, C, D = block.A, block.B, block.C, block.D
    direct = np.abs(D)
    if A.size == 0:
        return float(np.max(direct.sum(axis=1))) if direct.size else 0.0
    if not block.hurwitz:
        return None
    eig = np.linalg.eigvals(A)
    fast, slow = float(np.max(np.abs(eig))), float(np.min(-eig.real))
    dt = 1.0 / (50.0 * fast)
    points = int(np.ceil(60.0 / slow / dt)) + 1
    if points > _MAX_POINTS:
        return None
    import scipy.linalg  # deferred: any scipy import costs a quarter second

    step = scipy.linalg.expm(A * dt)
    state = B.copy()  # e^{A t} B, advanced exactly
    total = np.zeros((C.shape[0], B.shape[1]))
    previous = np.abs(C @ state)
    for _ in range(points - 1):
        state = step @ state
        current = np.abs(C @ state)
        total += 0.5 * dt * (previous + current)
        previous = current
    return float(np.max((total + direct).sum(axis=1)))
