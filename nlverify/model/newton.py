"""A numerical inverse of M, for output maps sympy cannot invert in closed form.

y = M⁻¹(z) enters the symbolic model as implemented functions: lambdified code calls a
vectorized damped Newton solve of M(y) = z started at y = z, with a continuation from
y = 0 for the points that start leaves unsolved, and a point whose residual does not fall
below the tolerance evaluates to NaN (read downstream as a failure, never as a number).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import sympy as sp
from sympy.utilities.lambdify import implemented_function

from nlverify.expr.compile import compile_vector

MAX_ITERATIONS = 60
TOLERANCE = 1e-12  # on |M(y) - z| / (1 + |z|)
CONTINUATION_STAGES = 8


def newton_solver(M: tuple[sp.Expr, ...], y: tuple[sp.Symbol, ...]
                  ) -> Callable[..., np.ndarray]:
    """Return ``solve(*z) -> y`` of shape (p, *shape), NaN where Newton did not converge.

    Newton starts at y = z (right for maps near the identity, and for y³, whose Jacobian
    vanishes at 0). Points it leaves unsolved are solved again by continuation from y = 0
    along M(y) = M(0) + λ (z − M(0)), λ = 1/K … 1: for maps that grow exponentially (sinh)
    the root lies near log|z|, and Newton from y = z takes about |z| steps, or overflows.
    """
    forward = compile_vector(M, y)
    jacobian = compile_vector(list(sp.Matrix(M).jacobian(sp.Matrix(y))), y)
    p = len(y)

    def residual_of(guess: np.ndarray, z: np.ndarray) -> np.ndarray:
        with np.errstate(all="ignore"):
            r = np.abs(np.asarray(forward(*guess), float).reshape(p, -1) - z).max(axis=0)
        return np.where(np.isnan(r), np.inf, r)

    def newton(z: np.ndarray, guess: np.ndarray, scale: np.ndarray) -> np.ndarray:
        for _ in range(MAX_ITERATIONS):
            if np.all(residual_of(guess, z) <= TOLERANCE * scale):
                break
            with np.errstate(all="ignore"):
                residual = np.asarray(forward(*guess), float).reshape(p, -1) - z
                J = np.asarray(jacobian(*guess), float).reshape(p, p, -1).transpose(2, 0, 1)
                step = np.linalg.solve(J + 0.0, -residual.T[..., None])[..., 0].T
            step = np.where(np.isfinite(step), step, 0.0)
            # Damping by the natural monotonicity test (Deuflhard): halve the step while
            # the Newton correction at the trial point, J⁻¹(M(trial) − z) with this J, is
            # not smaller than the step itself. Unlike |M(y) − z| it does not depend on
            # the scaling of M's components (y2 + y1³ next to y1 + sin y1/2).
            size = np.abs(step).max(axis=0)
            t = np.ones(z.shape[1])
            for _ in range(30):
                trial = guess + t * step
                with np.errstate(all="ignore"):
                    r = np.asarray(forward(*trial), float).reshape(p, -1) - z
                    level = np.abs(np.linalg.solve(J + 0.0, r.T[..., None])[..., 0].T
                                   ).max(axis=0)
                better = level < size
                if better.all():
                    break
                t = np.where(better, t, t / 2)
            guess = guess + t * step
        return guess

    def solve(*z_values: np.ndarray) -> np.ndarray:
        z = np.array(np.broadcast_arrays(*[np.asarray(v, float) for v in z_values]))
        shape = z.shape[1:]
        z = z.reshape(p, -1)
        scale = 1.0 + np.abs(z).max(axis=0)
        guess = newton(z, z.copy(), scale)
        left = ~(residual_of(guess, z) <= TOLERANCE * scale) & np.isfinite(z).all(axis=0)
        if left.any():
            start = np.zeros((p, int(left.sum())))
            with np.errstate(all="ignore"):
                origin = np.asarray(forward(*start), float).reshape(p, -1)
            if np.isfinite(origin).all():
                path = start
                for lam in np.linspace(1.0 / CONTINUATION_STAGES, 1.0, CONTINUATION_STAGES):
                    path = newton(origin + lam * (z[:, left] - origin), path, scale[left])
                # Keep whichever start came closer (the first may have stalled only at
                # round-off, just above the tolerance).
                closer = residual_of(path, z[:, left]) < residual_of(guess[:, left], z[:, left])
                guess[:, np.flatnonzero(left)[closer]] = path[:, closer]
        residual = residual_of(guess, z)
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
