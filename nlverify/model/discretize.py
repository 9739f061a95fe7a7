"""Discretization of LTI blocks for a sampled loop: the controller as the spec asks (zoh,
tustin, or one euler / rk4 step of its ODE) and the plant exactly under a zero-order hold.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from nlverify.errors import ModelError
from nlverify.model.lti import StateSpaceMatrices

Discrete = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def discretize(m: StateSpaceMatrices, period: float, method: str) -> Discrete:
    """(Ad, Bd, Cd, Dd) of x[k+1] = Ad x[k] + Bd e[k], u[k] = Cd x[k] + Dd e[k].

    ``zoh`` and ``tustin`` are scipy's ``cont2discrete`` (tustin is its bilinear method);
    ``euler`` and ``rk4`` are one step of the ODE with e held over the period, as the
    simulator takes it.

    Raises
    ------
    ModelError
        For tustin when 2/T is a pole of the block: the bilinear map sends s = 2/T to
        z = ∞, so the discretization does not exist.

    Example
    -------
    >>> m = StateSpaceMatrices(np.array([[-1.0]]), np.array([[1.0]]), np.array([[1.0]]),
    ...                        np.array([[0.0]]))
    >>> float(discretize(m, 0.5, "euler")[0][0, 0])
    0.5
    """
    A, B, C, D = m.A, m.B, m.C, m.D
    n = m.n_states
    if n == 0:
        return A, B, C, D
    if method in ("euler", "rk4"):
        return (*ode_step(A, B, period, method), C, D)
    if method == "tustin":
        _check_bilinear(A, period)
    import scipy.signal  # deferred: importing it costs 0.4 s, most runs never discretize

    Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete(
        (A, B, C, D), period, method="bilinear" if method == "tustin" else "zoh")
    return tuple(np.atleast_2d(np.asarray(a, dtype=float)) for a in (Ad, Bd, Cd, Dd))  # type: ignore[return-value]


def ode_step(A: np.ndarray, B: np.ndarray, period: Any, method: str
             ) -> tuple[np.ndarray, np.ndarray]:
    """(Ad, Bd) of one ``euler`` or ``rk4`` step of x' = A x + B e with e held.

    Generic in the entries: float arrays, or object arrays of exact or ball numbers (the
    certificates enclose the step with arb balls, ``period`` a ball of 1/rate).
    """
    M = period * A
    eye = np.eye(len(A))
    if method == "euler":
        return eye + M, period * B
    M2 = M @ M
    M3 = M2 @ M
    # one RK4 step of x' = A x + B e, e constant: the degree-4 Taylor polynomial
    Ad = eye + M + M2 / 2 + M3 / 6 + M3 @ M / 24
    Bd = period * (eye + M / 2 + M2 / 6 + M3 / 24) @ B
    return Ad, Bd


def loop_map(Phi: np.ndarray, Gamma: np.ndarray, Cp: np.ndarray, Ad: np.ndarray,
             Bd: np.ndarray, Cd: np.ndarray, Dd: np.ndarray) -> np.ndarray:
    """Φ_cl of z = (x_p, x_c): the plant under the hold (Φ, Γ), measured by ŷ = C_p x_p at
    t_k, the controller x_c[k+1] = A_d x_c[k] + B_d ŷ_k, u_k = C_d x_c[k] + D_d ŷ_k put out
    at once (the simulator's convention). Generic in the entries, as :func:`ode_step`."""
    top = np.hstack([Phi + Gamma @ Dd @ Cp, Gamma @ Cd])
    bottom = np.hstack([Bd @ Cp, Ad])
    return np.vstack([top, bottom])


def _check_bilinear(A: np.ndarray, period: float) -> None:
    pole = 2.0 / period
    shifted = np.eye(A.shape[0]) - (period / 2) * A
    singular = np.linalg.cond(shifted) > 1e12
    if singular:
        eig = np.linalg.eigvals(A)
        near = eig[int(np.argmin(np.abs(eig - pole)))]
        rate = 1.0 / period
        raise ModelError(
            f"tustin at {rate:g} Hz maps s = 2·rate_hz = {pole:g} to z = ∞, and the "
            f"controller has a pole there (s = {_format(near)}): its bilinear "
            "discretization does not exist; use another rate or method zoh")


def _format(z: complex) -> str:
    return f"{z.real:.6g}" if abs(z.imag) <= 1e-12 * max(1.0, abs(z)) else f"{z:.6g}"


def zoh_plant(A: np.ndarray, B: np.ndarray, period: float) -> tuple[np.ndarray, np.ndarray]:
    """Φ = e^{AT} and Γ = ∫₀^T e^{As} ds B, exactly (Van Loan's block exponential).

    Example
    -------
    >>> Phi, Gamma = zoh_plant(np.array([[-1.0]]), np.array([[1.0]]), 1.0)
    >>> bool(np.isclose(Gamma[0, 0], 1 - np.exp(-1)))
    True
    """
    import scipy.linalg

    n, m = B.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = A, B
    E = scipy.linalg.expm(block * period)
    return E[:n, :n], E[:n, n:]
