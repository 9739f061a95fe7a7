"""A numerical inverse of M, for output maps sympy cannot invert in closed form.

y = M⁻¹(z) enters the symbolic model as implemented functions: lambdified code calls a
vectorized damped Newton solve of M(y) = z started at y = z, and a point whose residual
does not fall below the tolerance evaluates to NaN (read downstream as a failure, never as
a number).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import sympy as sp
from sympy.utilities.lambdify import implemented_function

from nlverify.expr.compile import compile_vector

MAX_ITERATIONS = 60
TOLERANCE = 1e-12  # on |M(y) - z| / (1 + |z|)


def newton_solver(M: tuple[sp.Expr, ...], y: tuple[sp.Symbol, ...]
                  ) -> Callable[..., np.ndarray]:
    """Return ``solve(*z) -> y`` of shape (p, *shape), NaN where Newton did not converge."""
    forward = compile_vector(M, y)
    jacobian = compile_vector(list(sp.Matrix(M).jacobian(sp.Matrix(y))), y)
    p = len(y)

    def solve(*z_values: np.ndarray) -> np.ndarray:
        z = np.array(np.broadcast_arrays(*[np.asarray(v, float) for v in z_values]))
        shape = z.shape[1:]
        z = z.reshape(p, -1)
        guess = z.copy()
        scale = 1.0 + np.abs(z).max(axis=0)
        for _ in range(MAX_ITERATIONS):
            residual = forward(*guess) - z
            if np.all(np.abs(residual).max(axis=0) <= TOLERANCE * scale):
                break
            J = jacobian(*guess).reshape(p, p, -1).transpose(2, 0, 1)
            with np.errstate(all="ignore"):
                step = np.linalg.solve(J + 0.0, -residual.T[..., None])[..., 0].T
            step = np.where(np.isfinite(step), step, 0.0)
            # Damping: halve the step while it does not reduce the residual.
            norm = np.abs(residual).max(axis=0)
            t = np.ones(z.shape[1])
            for _ in range(30):
                trial = guess + t * step
                better = np.abs(forward(*trial) - z).max(axis=0) < norm
                if better.all():
                    break
                t = np.where(better, t, t / 2)
            guess = guess + t * step
        residual = np.abs(forward(*guess) - z).max(axis=0)
        guess[:, ~(residual <= 1e3 * TOLERANCE * scale)] = np.nan
        return guess.reshape((p, *shape))

    return solve


def numeric_inverse(M: tuple[sp.Expr, ...], y: tuple[sp.Symbol, ...],
                    z: tuple[sp.Symbol, ...]) -> tuple[sp.Expr, ...]:
    """M⁻¹(z) as implemented sympy functions of z, one per component of y."""
    solve = newton_solver(M, y)
    return tuple(
        implemented_function(f"Minv_{k + 1}", lambda *zs, k=k: solve(*zs)[k])(*z)
        for k in range(len(y))
    )
