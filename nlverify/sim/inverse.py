"""The numeric inverse of M for the numba kernel: :mod:`nlverify.model.newton`'s damped
Newton, one point at a time, compiled.

The algorithm is the numpy one point by point: Newton from y = z; each step damped by the
natural monotonicity test (halve it while the correction J⁻¹(M(trial) − z), with the
step's J, is not smaller than the step); stop when |M(y) − z| ≤ tolerance·(1 + |z|) or the
step does not move; a point left unsolved is solved again by continuation from y = 0
(when M(0) is finite), keeping the closer of the two; NaN where the final residual stays
above the failure level. Linear systems are solved by Gaussian elimination with partial
pivoting (NaN where a pivot is exactly zero, LAPACK's test), so the two differ only in
round-off. At a kink of M the Jacobian is one piece's, as in the numpy solve
(:func:`nlverify.expr.selection.selection_jacobian`).

:func:`with_inverses` wraps a group's scalar function: the solves run first, into a work
vector ``Y`` that the group's expressions then read.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from typing import Any

import numba
import numpy as np
import sympy as sp

from nlverify.expr.compile import as_expr, numerically_stable_form
from nlverify.expr.selection import selection_jacobian
from nlverify.model.newton import (
    FAILURE,
    HALVINGS,
    MAX_ITERATIONS,
    STAGES,
    TOLERANCE,
    NumericInverse,
)

# error_model="numpy" on every function here: 1/0 is inf (then a failed point), never an
# exception, which a cfunc could not propagate. M and its Jacobian are cfuncs with one
# signature, f(y, q, out), so that the algorithm takes them as first-class functions: it
# is compiled once and cached on disk, and a new M costs only its two small functions.
_VECTOR = numba.types.float64[::1]
SIGNATURE = numba.types.void(_VECTOR, _VECTOR, _VECTOR)


@numba.njit(cache=True, error_model="numpy")
def _largest(v: np.ndarray) -> float:  # pragma: no cover - compiled
    """max_i |v_i|, NaN when some v_i is NaN (as numpy's max)."""
    largest = 0.0
    for i in range(v.shape[0]):
        a = abs(v[i])
        if a != a:
            return np.nan
        largest = max(largest, a)
    return largest


@numba.njit(cache=True, error_model="numpy")
def _residual(forward: Any, y: np.ndarray, z: np.ndarray, q: np.ndarray,
              m: np.ndarray) -> float:  # pragma: no cover - compiled
    """max_i |M_i(y) − z_i|, inf where it is not a number."""
    forward(y, q, m)
    for i in range(z.shape[0]):
        m[i] -= z[i]
    r = _largest(m)
    return math.inf if r != r else r


@numba.njit(cache=True, error_model="numpy")
def _linear(J: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover
    """out = J⁻¹ b by elimination with partial pivoting; NaN when J is singular."""
    p = b.shape[0]
    if p == 1:  # the common case, without the copies
        out[0] = b[0] / J[0, 0] if J[0, 0] != 0.0 else np.nan
        return
    A = J.copy()
    x = b.copy()
    for c in range(p):
        pivot, best = c, abs(A[c, c])
        for r in range(c + 1, p):
            if abs(A[r, c]) > best:
                pivot, best = r, abs(A[r, c])
        if best == 0.0:
            out[:] = np.nan
            return
        if pivot != c:
            for k in range(p):
                A[c, k], A[pivot, k] = A[pivot, k], A[c, k]
            x[c], x[pivot] = x[pivot], x[c]
        for r in range(c + 1, p):
            f = A[r, c] / A[c, c]
            for k in range(c, p):
                A[r, k] -= f * A[c, k]
            x[r] -= f * x[c]
    for c in range(p - 1, -1, -1):
        s = x[c]
        for k in range(c + 1, p):
            s -= A[c, k] * out[k]
        out[c] = s / A[c, c]


@numba.njit(cache=True, error_model="numpy")
def _newton(forward: Any, jacobian: Any, z: np.ndarray, q: np.ndarray, y: np.ndarray,
            scale: float, work: np.ndarray, entries: np.ndarray
            ) -> None:  # pragma: no cover - compiled
    """Damped Newton on M(y) = z from y, in place (work: (5, p), entries: p² buffers)."""
    p = z.shape[0]
    m, r, step, correction, trial = work[0], work[1], work[2], work[3], work[4]
    if _residual(forward, y, z, q, m) <= TOLERANCE * scale:
        return
    for _ in range(MAX_ITERATIONS):
        jacobian(y, q, entries)
        J = entries.reshape((p, p))
        forward(y, q, m)
        for i in range(p):
            r[i] = -(m[i] - z[i])
        _linear(J, r, step)
        size = 0.0
        for i in range(p):
            if not math.isfinite(step[i]):
                step[i] = 0.0
            size = max(size, abs(step[i]))
        t = 1.0
        for _ in range(HALVINGS):
            for i in range(p):
                trial[i] = y[i] + t * step[i]
            forward(trial, q, m)
            for i in range(p):
                r[i] = m[i] - z[i]
            _linear(J, r, correction)
            if _largest(correction) < size:
                break
            t = t / 2
        for i in range(p):
            y[i] = y[i] + t * step[i]
        if not t * size > 0:
            return
        if _residual(forward, y, z, q, m) <= TOLERANCE * scale:
            return


@numba.njit(cache=True, error_model="numpy")
def _solve(forward: Any, jacobian: Any, p: int, values: np.ndarray, Y: np.ndarray,
           offset: int) -> None:  # pragma: no cover - compiled
    """Y[offset:offset + p] = M⁻¹(z) for values = (z, M's parameters); NaN on failure."""
    z = values[:p]
    q = values[p:]
    finite = True
    for i in range(values.shape[0]):
        finite = finite and math.isfinite(values[i])
    scale = 1.0 + _largest(z)
    work = np.empty((8, p))  # Newton's five buffers, then y, the path and its target
    entries = np.empty(p * p)
    m, y = work[0], work[5]
    y[:] = z
    _newton(forward, jacobian, z, q, y, scale, work, entries)
    best = _residual(forward, y, z, q, m)
    if not best <= TOLERANCE * scale and finite:
        path, target = work[6], work[7]
        path[:] = 0.0
        forward(path, q, target)  # M(0), the path's origin
        origin = target.copy()
        for i in range(p):
            finite = finite and math.isfinite(origin[i])
        if finite:
            for lam in STAGES:
                for i in range(p):
                    target[i] = origin[i] + lam * (z[i] - origin[i])
                _newton(forward, jacobian, target, q, path, scale, work, entries)
            closer = _residual(forward, path, z, q, m)
            if closer < best:
                best = closer
                y[:] = path
    if not best <= FAILURE * scale:
        y[:] = np.nan
    for i in range(p):
        Y[offset + i] = y[i]


def _cfunc(exprs: Sequence[sp.Expr], inverse: NumericInverse) -> Any:
    """The cfunc ``f(y, q, out)`` of expressions of M's y and parameters q."""
    Yb, Qb = sp.IndexedBase("_Yv"), sp.IndexedBase("_Q")
    index = {**{s: Yb[i] for i, s in enumerate(inverse.y)},
             **{s: Qb[i] for i, s in enumerate(inverse.params)}}
    # the forms the numpy solve evaluates (expr.compile), constants as exact doubles
    forms = tuple(sp.Float(float(f), 17) if f.is_number else f.xreplace(index)
                  for f in (numerically_stable_form(as_expr(e)) for e in exprs))
    inner = numba.njit(sp.lambdify([Yb, Qb], forms, modules="math", cse=True),
                       error_model="numpy")
    count = len(forms)

    def write(y: np.ndarray, q: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover
        r = inner(y, q)
        for i in range(count):
            out[i] = r[i]

    return numba.cfunc(SIGNATURE, error_model="numpy")(write)


@functools.lru_cache(maxsize=64)
def compiled_solver(inverse: NumericInverse) -> Callable[..., None]:
    """``solve(values, Y, offset)``: M⁻¹ at values = (z, parameters), a tuple, into Y."""
    forward = _cfunc(inverse.M, inverse)
    jacobian = _cfunc(list(selection_jacobian(inverse.M, inverse.y)), inverse)
    p, n = len(inverse.y), len(inverse.y) + len(inverse.params)

    @numba.njit(error_model="numpy")
    def solve(values: Any, Y: np.ndarray, offset: int) -> None:  # pragma: no cover
        v = np.empty(n)
        for i in range(n):
            v[i] = values[i]
        _solve(forward, jacobian, p, v, Y, offset)

    return solve


def _stage(arguments: Any, solve: Any, offset: int, rest: Any) -> Any:
    def run(t: float, X: np.ndarray, A: np.ndarray, W: np.ndarray, P: np.ndarray,
            Y: np.ndarray) -> Any:  # pragma: no cover - compiled
        solve(arguments(t, X, A, W, P, Y), Y, offset)
        return rest(t, X, A, W, P, Y)

    return run


def with_inverses(body: Callable[..., tuple[float, ...]],
                  stages: Sequence[tuple[Callable[..., tuple[float, ...]], NumericInverse, int]],
                  size: int) -> Callable[..., tuple[float, ...]]:
    """``f(t, x, a, w, p)``: each stage's M⁻¹ into Y (in order), then ``body(..., Y)``.

    ``stages``: (the solve's arguments as a function of (t, x, a, w, p, Y), the inverse,
    its offset in Y); ``body`` reads the solutions from Y. ``f`` itself is plain Python
    (the kernel ``njit``-compiles it; the reference engine calls it as it is), and so is
    the first stage within it (one function less to compile).
    """
    run: Any = numba.njit(body, error_model="numpy")
    for arguments, inverse, offset in reversed(stages[1:]):
        run = numba.njit(_stage(numba.njit(arguments, error_model="numpy"),
                                compiled_solver(inverse), offset, run), error_model="numpy")
    arguments = numba.njit(stages[0][0], error_model="numpy")
    solve, offset = compiled_solver(stages[0][1]), stages[0][2]

    def function(t: float, X: np.ndarray, A: np.ndarray, W: np.ndarray,
                 P: np.ndarray) -> tuple[float, ...]:
        Y = np.empty(size)
        solve(arguments(t, X, A, W, P, Y), Y, offset)
        return run(t, X, A, W, P, Y)

    return function
