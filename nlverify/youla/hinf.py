"""H∞ norm of a stable SISO transfer function: a dense frequency grid refined by local
maximization gives a lower bound, the Hamiltonian test (Boyd–Balakrishnan) an upper one.

γ exceeds ‖G‖∞ exactly when the Hamiltonian matrix H(γ) of a realization has no
eigenvalue on the imaginary axis; where it has some, their frequencies bracket a peak
above the current lower bound, which is raised there and the test repeated.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from nlverify.errors import SolverError
from nlverify.youla.factors import frequency_grid
from nlverify.youla.transfer import Rational

RELATIVE_GAP = 1e-9


@dataclasses.dataclass(frozen=True)
class HinfNorm:
    """``lower`` = |G(j frequency)| attained, ``upper`` certified by the Hamiltonian test."""

    lower: float
    upper: float
    frequency: float  # rad/s where the lower bound is attained (inf: at s = ∞)


def _magnitude(g: Rational, w: np.ndarray | float) -> np.ndarray:
    return np.abs(g(1j * np.asarray(w, dtype=float)))


def _refine(g: Rational, w: np.ndarray, mags: np.ndarray) -> tuple[float, float]:
    """Local maximization of |G(jω)| around the grid's best point (log-frequency)."""
    import scipy.optimize

    k = int(np.argmax(mags))
    if k == 0 or k == len(w) - 1:
        return float(w[k]), float(mags[k])
    lo, hi = np.log(w[k - 1]), np.log(w[k + 1])
    res = scipy.optimize.minimize_scalar(lambda x: -float(_magnitude(g, np.exp(x))),
                                         bounds=(lo, hi), method="bounded",
                                         options={"xatol": 1e-12})
    best = -float(res.fun)
    return (float(np.exp(res.x)), best) if best > mags[k] else (float(w[k]), float(mags[k]))


def _imaginary_frequencies(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: float,
                           gamma: float) -> np.ndarray:
    """Frequencies ω ≥ 0 of the imaginary-axis eigenvalues of H(γ) (γ > |D|)."""
    r = gamma ** 2 - D ** 2
    Ak = A + B @ C * (D / r)
    H = np.block([[Ak, gamma * (B @ B.T) / r],
                  [-gamma * (C.T @ C) / r, -Ak.T]])
    eig = np.linalg.eigvals(H)
    scale = max(1.0, float(np.max(np.abs(eig))))
    on_axis = np.abs(eig.real) < 1e-8 * scale
    return np.sort(np.unique(np.round(np.abs(eig[on_axis].imag), 12)))


def hinf_norm(g: Rational) -> HinfNorm:
    """‖G‖∞ = sup_ω |G(jω)| of a proper, stable G, bracketed within a relative 1e-9.

    Raises
    ------
    SolverError
        When G is not proper and stable, or the bracket does not close in 100 rounds.
    """
    if not (g.proper and g.stable()):
        raise SolverError("the H∞ norm is defined here for proper, stable transfer functions")
    direct = float(g.num[0] / g.den[0]) if g.num.size == g.den.size else 0.0
    if g.den.size == 1:
        return HinfNorm(abs(direct), abs(direct), float("inf"))
    w = frequency_grid(g, points=2000)
    mags = _magnitude(g, w)
    frequency, lower = _refine(g, w, mags)
    if abs(direct) >= lower:
        frequency, lower = float("inf"), abs(direct)
    A, B, C, _ = g.state_space()
    for _ in range(100):
        gamma = max(lower * (1 + RELATIVE_GAP), 1e-300)
        crossings = _imaginary_frequencies(A, B, C, direct, gamma)
        if crossings.size == 0:
            return HinfNorm(lower, gamma, frequency)
        # Boyd–Balakrishnan: the peaks lie between consecutive crossing frequencies.
        trial = np.concatenate([crossings, (crossings[:-1] + crossings[1:]) / 2])
        values = _magnitude(g, trial)
        k = int(np.argmax(values))
        if values[k] <= lower:
            # Eigenvalues at the gap's edge from rounding: the peak is lower itself.
            return HinfNorm(lower, lower * (1 + 10 * RELATIVE_GAP), frequency)
        frequency, lower = float(trial[k]), float(values[k])
    raise SolverError("the H∞ norm bisection did not converge in 100 rounds")
