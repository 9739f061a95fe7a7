"""Equilibria of the closed loop under constant disturbances, and their linearization.

For a constant w the loop x' = f(t, x, w) (with a constant reference) is autonomous; a
trajectory is bounded for certain when it converges to an equilibrium whose Jacobian is
Hurwitz, and cannot settle when the only equilibria near it are unstable or there is none.
Newton's method runs on all trajectories at once from their final states.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import sympy as sp

from nlverify.expr.compile import VectorFunction, compile_vector
from nlverify.model.system import ClosedLoop, T


@dataclasses.dataclass(frozen=True)
class Equilibria:
    """Per trajectory: the equilibrium Newton reached from its state (NaN where it did
    not converge) and the largest real part of the Jacobian's eigenvalues there."""

    x: np.ndarray  # (N, n)
    converged: np.ndarray  # (N,) bool
    abscissa: np.ndarray  # (N,) max Re eig(J(x*)); NaN where not converged

    @property
    def stable(self) -> np.ndarray:
        return self.converged & (self.abscissa < 0)


# keyed by id: a ClosedLoop holds arrays and is not hashable; the loop is kept alive with
# its compiled Jacobian so that the id cannot be reused while the entry exists
_JACOBIANS: dict[int, tuple[ClosedLoop, VectorFunction]] = {}


def _jacobian_fn(loop: ClosedLoop) -> VectorFunction:
    entry = _JACOBIANS.get(id(loop))
    if entry is None or entry[0] is not loop:
        if len(_JACOBIANS) > 64:
            _JACOBIANS.clear()
        # sign() differentiates to DiracDelta: zero almost everywhere, which is what a
        # Newton step and an eigenvalue test away from the switching surface need
        J = sp.Matrix(loop.rhs).jacobian(sp.Matrix(loop.states)).replace(
            sp.DiracDelta, lambda *args: sp.Integer(0))
        entry = (loop, compile_vector(list(J), [T, *loop.states, *loop.w]))
        _JACOBIANS[id(loop)] = entry
    return entry[1]


def jacobian(loop: ClosedLoop, t: float, x: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The Jacobian ∂f/∂x at (t, x, w), shape (N, n, n)."""
    n = len(loop.states)
    flat = _jacobian_fn(loop)(t, *np.atleast_2d(x).T, *np.atleast_2d(w).T)
    return np.moveaxis(flat.reshape(n, n, -1), -1, 0)


def newton_equilibria(loop: ClosedLoop, t: float, x_start: np.ndarray, w: np.ndarray, *,
                      iterations: int = 60, tolerance: float = 1e-10) -> Equilibria:
    """Solve f(t, x, w) = 0 by damped Newton from ``x_start`` (N, n), w constant (N, m).

    Converged means |f(x*)| ≤ tolerance·(1 + |x*|) (max norms) with a finite x*.
    """
    x = np.array(x_start, dtype=float, copy=True)
    N, n = x.shape
    w = np.broadcast_to(np.atleast_2d(w), (N, len(loop.w)))
    active = np.isfinite(x).all(axis=1)
    converged = np.zeros(N, dtype=bool)
    with np.errstate(all="ignore"):
        for _ in range(iterations):
            idx = np.flatnonzero(active & ~converged)
            if idx.size == 0:
                break
            fx = loop.f(t, x[idx], w[idx])
            size = 1.0 + np.abs(x[idx]).max(axis=1)
            done = np.abs(fx).max(axis=1) <= tolerance * size
            converged[idx[done]] = True
            idx, fx = idx[~done], fx[~done]
            if idx.size == 0:
                break
            J = jacobian(loop, t, x[idx], w[idx])
            ok = np.isfinite(J).all(axis=(1, 2)) & (np.abs(np.linalg.det(J)) > 1e-300)
            step = np.zeros_like(fx)
            if ok.any():
                step[ok] = np.linalg.solve(J[ok], -fx[ok][..., None])[..., 0]
            active[idx[~ok]] = False
            # damping: at most a doubling of the state's size per iteration, so that a
            # nearly singular Jacobian cannot throw the iterate far away
            scale = np.minimum(1.0, (1.0 + np.abs(x[idx]).max(axis=1))
                               / np.maximum(np.abs(step).max(axis=1), 1e-300))
            x[idx] += step * scale[:, None]
            active[idx[~np.isfinite(x[idx]).all(axis=1)]] = False
    abscissa = np.full(N, np.nan)
    good = np.flatnonzero(converged)
    if good.size:
        with np.errstate(all="ignore"):
            J = jacobian(loop, t, x[good], w[good])
        finite = np.isfinite(J).all(axis=(1, 2))
        eig = np.full(good.size, np.nan)
        if finite.any():
            eig[finite] = np.linalg.eigvals(J[finite]).real.max(axis=1)
        abscissa[good] = eig
    x[~converged] = np.nan
    return Equilibria(x, converged, abscissa)


def settles(equilibria: Equilibria, x_mid: np.ndarray, x_end: np.ndarray,
            tolerance: float, interval: float) -> np.ndarray:
    """Where a trajectory settles on a stable equilibrium x*: at the end it is within
    ``tolerance``·(1 + |x*|) of x*, or its distance to x* shrank over the ``interval``
    from ``x_mid`` to ``x_end`` at least as fast as half the slowest rate a of the
    linearization predicts (factor e^(−a·interval/2)), or halved.

    The linearization's rate is what makes a slow but stable approach visible: a loop
    whose slowest mode decays at a = 0.01/s closes only 1 − e^(−0.5) = 39 % of its
    distance in 50 s, never halving it; the rate test accepts it while a trajectory that
    drifts without approaching x* (no equilibrium near, or an unstable one) is refused.
    Decays resolved this way: factors ≤ 0.99, i.e. a ≥ 0.02/interval; slower ones must
    halve their distance.
    """
    with np.errstate(all="ignore"):
        d_end = np.abs(x_end - equilibria.x).max(axis=1)
        d_mid = np.abs(x_mid - equilibria.x).max(axis=1)
        size = 1.0 + np.abs(equilibria.x).max(axis=1)
        close = d_end <= tolerance * size
        factor = np.exp(0.5 * equilibria.abscissa * interval)  # abscissa = −a < 0
        factor = np.where(factor <= 0.99, np.maximum(factor, 0.5), 0.5)
        approaching = d_end <= factor * d_mid
    return equilibria.stable & (close | approaching)
