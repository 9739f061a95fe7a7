"""Equilibria of the closed loop under constant disturbances, and their linearization.

For a constant w the loop x' = f(t, x, w) (with a constant reference) is autonomous; a
trajectory is bounded for certain when it converges to an equilibrium whose Jacobian is
Hurwitz, and cannot settle when the only equilibria near it are unstable or there is none.
Newton's method runs on all trajectories at once from their final states.

At a kink (:func:`nlverify.expr.functions.kinks`) the Jacobian is a piece's: Newton steps
with the Jacobian of one piece (:func:`nlverify.expr.selection.selection_jacobian`), and
an equilibrium on a kink is judged by every piece active there (stable only when each
piece's Jacobian is Hurwitz, unknown at a jump), never by sympy's average of the pieces.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from nlverify.certify.pieces import piece_jacobians_near
from nlverify.expr.compile import VectorFunction, compile_vector
from nlverify.expr.selection import selection_jacobian, switching_arguments
from nlverify.model.system import ClosedLoop, T


@dataclasses.dataclass(frozen=True)
class Equilibria:
    """Per trajectory: the equilibrium Newton reached from its state (NaN where it did
    not converge) and the largest real part of the Jacobian's eigenvalues there."""

    x: np.ndarray  # (N, n)
    converged: np.ndarray  # (N,) bool
    abscissa: np.ndarray  # (N,) max Re eig(J(x*)), at a kink over every active piece's
    # J; NaN where not converged or not decided (a jump, too many kink points)

    @property
    def stable(self) -> np.ndarray:
        return self.converged & (self.abscissa < 0)


KINK_TOLERANCE = 1e-9  # |switching argument| <= this·(1 + |x*|): x* is on the kink
MAX_KINK_POINTS = 16  # distinct equilibria on kinks judged piece by piece, per call

# keyed by id: a ClosedLoop holds arrays and is not hashable; the loop is kept alive with
# its compiled functions so that the id cannot be reused while the entry exists
_JACOBIANS: dict[int, tuple[ClosedLoop, VectorFunction, VectorFunction | None]] = {}


def _compiled(loop: ClosedLoop) -> tuple[VectorFunction, VectorFunction | None]:
    """The selection Jacobian (one piece's at a kink; sign() differentiates to 0) and the
    switching arguments of the loop's kinks (None: the loop has none)."""
    entry = _JACOBIANS.get(id(loop))
    if entry is None or entry[0] is not loop:
        if len(_JACOBIANS) > 64:
            _JACOBIANS.clear()
        args = [T, *loop.states, *loop.w]
        J = selection_jacobian(loop.rhs, loop.states)
        switches = switching_arguments(loop.rhs)
        entry = (loop, compile_vector(list(J), args),
                 compile_vector(switches, args) if switches else None)
        _JACOBIANS[id(loop)] = entry
    return entry[1], entry[2]


def jacobian(loop: ClosedLoop, t: float, x: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The Jacobian ∂f/∂x at (t, x, w), shape (N, n, n); at a kink, one piece's."""
    n = len(loop.states)
    flat = _compiled(loop)[0](t, *np.atleast_2d(x).T, *np.atleast_2d(w).T)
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
        _on_kinks(loop, t, x, w, good, abscissa)
    x[~converged] = np.nan
    return Equilibria(x, converged, abscissa)


def _on_kinks(loop: ClosedLoop, t: float, x: np.ndarray, w: np.ndarray, good: np.ndarray,
              abscissa: np.ndarray) -> None:
    """Replace, in place, the abscissa of the equilibria that lie on a kink by the largest
    over the pieces active there (NaN where those are unknown, or past
    ``MAX_KINK_POINTS`` distinct points): one piece's Jacobian says nothing of the others."""
    switches = _compiled(loop)[1]
    if switches is None:
        return
    with np.errstate(all="ignore"):
        gaps = np.abs(switches(t, *x[good].T, *w[good].T)).min(axis=0)
    size = 1.0 + np.abs(x[good]).max(axis=1)
    on = good[~(gaps > KINK_TOLERANCE * size)]
    judged: dict[bytes, float] = {}
    for k in on:
        key = np.concatenate([x[k], w[k]]).round(9).tobytes()
        if key not in judged:
            judged[key] = (_pieces_abscissa(loop, t, x[k], w[k])
                           if len(judged) < MAX_KINK_POINTS else np.nan)
        abscissa[k] = judged[key]


def _pieces_abscissa(loop: ClosedLoop, t: float, x: np.ndarray, w: np.ndarray) -> float:
    found = piece_jacobians(loop, t, x, w)
    if not found or not all(np.isfinite(a).all() for a in found):
        return np.nan
    return max(float(np.linalg.eigvals(a).real.max()) for a in found)


def piece_jacobians(loop: ClosedLoop, t: float, x: np.ndarray, w: np.ndarray
                    ) -> list[np.ndarray]:
    """The Jacobians ∂f/∂x of every piece active at one point (x, w) (n,), (m,): the one
    Jacobian away from kinks, each active piece's on a kink (within ``KINK_TOLERANCE``),
    none where the pieces are unknown (a jump, an undecided kink)."""
    switches = _compiled(loop)[1]
    size = 1.0 + float(np.abs(x).max(initial=0.0))
    if switches is not None:
        with np.errstate(all="ignore"):
            gaps = np.abs(switches(t, *x, *w)).ravel()
        if not np.all(gaps > KINK_TOLERANCE * size):
            point = {T: t, **dict(zip(loop.states, x, strict=True)),
                     **dict(zip(loop.w, w, strict=True))}
            found = piece_jacobians_near(loop.rhs, loop.states, point, KINK_TOLERANCE * size)
            return found or []
    return [jacobian(loop, t, x[None, :], w[None, :])[0]]
