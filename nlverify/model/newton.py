"""A numerical inverse of M, for output maps sympy cannot invert in closed form.

y = M⁻¹(z) enters the symbolic model as implemented functions: lambdified code calls a
vectorized damped Newton solve of M(y) = z started at y = z, with a continuation from
y = 0 for the points that start leaves unsolved, and a point whose residual does not fall
below the tolerance evaluates to NaN (read downstream as a failure, never as a number).
Each function carries its :class:`NumericInverse` (M, y and M's parameters), from which
:mod:`nlverify.sim.inverse` compiles the same algorithm, point by point, for the numba
kernel.

Newton's Jacobian at a kink of M (abs, min, max, sat) is one piece's
(:func:`nlverify.expr.selection.selection_jacobian`), never sympy's average of the
pieces (Heaviside(0) = 1/2), which need not be the Jacobian of any piece and can be
singular where every piece's is not. Where M jumps (sign), Newton's method does not
apply at all; the solve still runs, and :attr:`NumericInverse.caveat` says so: every
value is kept only where its residual |M(y) − z| is below the tolerance, and the
structure check tests M(M⁻¹(z)) = z on samples.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
import sympy as sp
from sympy.core.function import AppliedUndef, UndefinedFunction
from sympy.utilities.lambdify import implemented_function

from nlverify.expr.compile import compile_vector
from nlverify.expr.functions import jumps
from nlverify.expr.selection import selection_jacobian

MAX_ITERATIONS = 60
TOLERANCE = 1e-12  # on |M(y) - z| / (1 + |z|)
FAILURE = 1e3 * TOLERANCE  # a final residual above it (relative, as TOLERANCE) is NaN
HALVINGS = 30  # damping: at most this many halvings of a Newton step
CONTINUATION_STAGES = 8
STAGES = np.linspace(1.0 / CONTINUATION_STAGES, 1.0, CONTINUATION_STAGES)  # λ of the path


@dataclasses.dataclass(frozen=True)
class NumericInverse:
    """What a numerically inverted M is: M(y) with the other symbols ``params`` of M."""

    M: tuple[sp.Expr, ...]
    y: tuple[sp.Symbol, ...]
    params: tuple[sp.Symbol, ...]
    caveat: str = ""  # why Newton's method does not apply to M ("" when it does)


def newton_caveat(M: tuple[sp.Expr, ...]) -> str:
    """Why Newton's method does not apply to M (a jump of M), or ""."""
    found = sorted((str(j) for e in M for j in jumps(e)), key=str)
    if not found:
        return ""
    return (f"M jumps at {', '.join(found)}: Newton's method does not apply there, and "
            "a value of M^-1 is kept only where M(M^-1(z)) = z to the tolerance")


def inverse_of(expr: sp.Basic) -> tuple[NumericInverse, int] | None:
    """(the inverse, the component k) of an application ``Minv_k(z, params)``, else None."""
    if isinstance(expr, AppliedUndef):
        inverse = getattr(type(expr), "inverse", None)
        if isinstance(inverse, NumericInverse):
            return inverse, int(type(expr).component)
    return None


def numeric_inverses(exprs: tuple[sp.Expr, ...]) -> tuple[NumericInverse, ...]:
    """The numeric inverses the expressions apply, in a deterministic order."""
    found = {hit[0] for e in exprs for a in e.atoms(AppliedUndef)
             if (hit := inverse_of(a)) is not None}
    return tuple(sorted(found, key=repr))


def solve_linear(J: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x with J x = b for a stack of p×p systems (J (N, p, p), b (N, p)); NaN rows where
    J is exactly singular, as LAPACK reports it (a zero pivot), instead of an error for
    the whole stack."""
    with np.errstate(all="ignore"):
        try:
            return np.linalg.solve(J, b[..., None])[..., 0]
        except np.linalg.LinAlgError:
            out = np.full(b.shape, np.nan)
            for i in range(len(b)):
                try:
                    out[i] = np.linalg.solve(J[i], b[i])
                except np.linalg.LinAlgError:
                    pass
            return out


def newton_solver(M: tuple[sp.Expr, ...], y: tuple[sp.Symbol, ...],
                  params: tuple[sp.Symbol, ...] = ()) -> Callable[..., np.ndarray]:
    """Return ``solve(*z, *params) -> y`` of shape (p, *shape), NaN where Newton failed.

    ``params`` are the other symbols of M (spec parameters, possibly per trajectory), given
    after z and broadcast with it.

    Newton starts at y = z (right for maps near the identity, and for y³, whose Jacobian
    vanishes at 0). Points it leaves unsolved are solved again by continuation from y = 0
    along M(y) = M(0) + λ (z − M(0)), λ = 1/K … 1: for maps that grow exponentially (sinh)
    the root lies near log|z|, and Newton from y = z takes about |z| steps, or overflows.
    """
    forward_fn = compile_vector(M, (*y, *params))
    jacobian_fn = compile_vector(list(selection_jacobian(M, y)), (*y, *params))
    p = len(y)

    def forward(guess: np.ndarray, q: np.ndarray) -> np.ndarray:
        with np.errstate(all="ignore"):
            return np.asarray(forward_fn(*guess, *q), float).reshape(p, -1)

    def jacobian(guess: np.ndarray, q: np.ndarray) -> np.ndarray:
        with np.errstate(all="ignore"):
            J = np.asarray(jacobian_fn(*guess, *q), float).reshape(p, p, -1)
        return J.transpose(2, 0, 1) + 0.0

    def residual_of(guess: np.ndarray, z: np.ndarray, q: np.ndarray) -> np.ndarray:
        r = np.abs(forward(guess, q) - z).max(axis=0)
        return np.where(np.isnan(r), np.inf, r)

    def newton(z: np.ndarray, q: np.ndarray, guess: np.ndarray, scale: np.ndarray
               ) -> np.ndarray:
        guess = guess.copy()
        active = np.flatnonzero(~(residual_of(guess, z, q) <= TOLERANCE * scale))
        for _ in range(MAX_ITERATIONS):
            if active.size == 0:
                break
            # Only the points not yet solved are iterated: in a simulation nearly all are
            # solved in a few steps, and a converged point cannot be improved further.
            g, za, qa = guess[:, active], z[:, active], q[:, active]
            J = jacobian(g, qa)
            step = solve_linear(J, -(forward(g, qa) - za).T).T
            step = np.where(np.isfinite(step), step, 0.0)
            # Damping by the natural monotonicity test (Deuflhard): halve the step while
            # the Newton correction at the trial point, J⁻¹(M(trial) − z) with this J, is
            # not smaller than the step itself. Unlike |M(y) − z| it does not depend on
            # the scaling of M's components (y2 + y1³ next to y1 + sin y1/2).
            size = np.abs(step).max(axis=0)
            t = np.ones(active.size)
            for _ in range(HALVINGS):
                r = forward(g + t * step, qa) - za
                level = np.abs(solve_linear(J, r.T).T).max(axis=0)
                better = level < size
                if better.all():
                    break
                t = np.where(better, t, t / 2)
            g = g + t * step
            guess[:, active] = g
            moved = (t * size) > 0
            unsolved = ~(residual_of(g, za, qa) <= TOLERANCE * scale[active])
            active = active[unsolved & moved]
        return guess

    def solve(*values: np.ndarray) -> np.ndarray:
        arrays = np.array(np.broadcast_arrays(*[np.asarray(v, float) for v in values]))
        shape = arrays.shape[1:]
        arrays = arrays.reshape(len(values), -1)
        z, q = arrays[:p], arrays[p:]
        scale = 1.0 + np.abs(z).max(axis=0)
        guess = newton(z, q, z.copy(), scale)
        left = ~(residual_of(guess, z, q) <= TOLERANCE * scale) & np.isfinite(arrays).all(axis=0)
        if left.any():
            # the path starts at M(0), which must be finite (per point: M's parameters may
            # differ between points)
            left[left] = np.isfinite(forward(np.zeros((p, int(left.sum()))), q[:, left])
                                     ).all(axis=0)
        if left.any():
            zl, ql = z[:, left], q[:, left]
            path = np.zeros((p, int(left.sum())))
            origin = forward(path, ql)
            for lam in STAGES:
                path = newton(origin + lam * (zl - origin), ql, path, scale[left])
            # Keep whichever start came closer (the first may have stalled only at
            # round-off, just above the tolerance).
            closer = residual_of(path, zl, ql) < residual_of(guess[:, left], zl, ql)
            guess[:, np.flatnonzero(left)[closer]] = path[:, closer]
        residual = residual_of(guess, z, q)
        guess[:, ~(residual <= FAILURE * scale)] = np.nan
        return guess.reshape((p, *shape))

    return solve


def numeric_inverse(M: tuple[sp.Expr, ...], y: tuple[sp.Symbol, ...],
                    z: tuple[sp.Symbol, ...]) -> tuple[sp.Expr, ...]:
    """M⁻¹(z) as implemented sympy functions of z, one per component of y.

    The other symbols of M (its parameters) become further arguments of each function, so
    that substituting their values, or leaving them symbolic, reaches the solve. The
    functions differentiate symbolically by the implicit function theorem,
    ∂y/∂z = J⁻¹ and ∂y/∂a = −J⁻¹ ∂M/∂a with J = ∂M/∂y at y = M⁻¹(z), so that Jacobians of
    the closed loop (equilibria, stiffness) can be compiled like any other expression.
    """
    params = tuple(sorted(set().union(*(m.free_symbols for m in M)) - set(y),
                          key=lambda s: s.name))
    solve = _last_call_cached(newton_solver(M, y, params))
    p = len(y)
    # one piece's derivatives at a kink of M, as the solve's own Jacobian
    jacobian = selection_jacobian(M, y)
    sensitivity: list[sp.Matrix] = []  # [J⁻¹, −J⁻¹ ∂M/∂a for each a], derived when asked

    def derivative(self: sp.Function, argindex: int) -> sp.Expr:
        if not sensitivity:
            inverse = jacobian.inv()
            sensitivity.append(inverse)
            sensitivity.extend(-inverse * selection_jacobian(M, [a]) for a in params)
        k, i = functions.index(type(self)), argindex - 1
        at = dict(zip(y, (f(*self.args) for f in functions), strict=True))
        at.update(zip(params, self.args[p:], strict=True))
        entry = sensitivity[0][k, i] if i < p else sensitivity[1 + i - p][k, 0]
        return entry.xreplace(at)

    inverse = NumericInverse(tuple(M), tuple(y), params, newton_caveat(tuple(M)))
    functions = [implemented_function(
        UndefinedFunction(f"Minv_{k + 1}", fdiff=derivative, inverse=inverse, component=k),
        lambda *args, k=k: solve(*args)[k]) for k in range(p)]
    return tuple(f(*z, *params) for f in functions)


def _last_call_cached(solve: Callable[..., np.ndarray]) -> Callable[..., np.ndarray]:
    """Answer a repeated call from the last result: each component Minv_k asks for the
    same solve with the same arguments, one after the other."""
    last: list[tuple[list[np.ndarray], np.ndarray]] = []

    def cached(*args: np.ndarray) -> np.ndarray:
        arrays = [np.asarray(a, float) for a in args]
        if last and len(last[0][0]) == len(arrays) and all(
                a.shape == b.shape and np.array_equal(a, b, equal_nan=True)
                for a, b in zip(last[0][0], arrays, strict=True)):
            return last[0][1]
        result = solve(*arrays)
        last[:] = [([a.copy() for a in arrays], result)]
        return result

    return cached
