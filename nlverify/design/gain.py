"""The linear part of the design: K (pole placement or LQR) and the Lyapunov matrix P̄."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
import sympy as sp

from nlverify.errors import UsageError

EIGEN_TOLERANCE = 1e-9  # relative agreement of the closed-loop poles with the requested ones


@dataclasses.dataclass(frozen=True)
class GainChoice:
    """How K is chosen: the poles of A − BK, or LQR weights (Q diagonal, R > 0)."""

    poles: tuple[complex, ...] | None = None
    lqr_q: tuple[float, ...] | None = None  # the diagonal of Q; one value: that times I
    lqr_r: float = 1.0

    def describe(self) -> str:
        if self.poles is not None:
            return "pole placement at " + ", ".join(_number(p) for p in self.poles)
        weights = ", ".join(f"{w:g}" for w in self.lqr_q or ())
        q = "I" if self.lqr_q in (None, (1.0,)) else f"diag({weights})"
        return f"LQR with Q = {q}, R = {self.lqr_r:g}"


@dataclasses.dataclass(frozen=True)
class LinearDesign:
    """K, the closed-loop matrix A − BK, its poles, P̄ and Q with (A − BK)ᵀP̄ + P̄(A − BK) + Q = 0.

    K and P̄ are rounded to ``DIGITS`` significant digits, so that they are written exactly
    as decimals; Q is then computed from them in exact arithmetic (it differs from I by
    the rounding) and proved positive definite.
    """

    K: np.ndarray  # shape (n,)
    A_cl: np.ndarray
    poles: np.ndarray
    P: np.ndarray
    Q: np.ndarray
    PB: np.ndarray  # P̄B, the direction whose sign the damping term follows
    method: str


DIGITS = 12


def linear_design(A: sp.Matrix, b: sp.Matrix, choice: GainChoice) -> LinearDesign:
    """K by the chosen method and P̄ from the Lyapunov equation with Q = I (scipy).

    Raises
    ------
    UsageError
        For poles that are not n, not in the open left half-plane or not in conjugate
        pairs, LQR weights that are not positive, or a K that does not make A − BK Hurwitz.
    """
    import control
    import scipy.linalg

    n = A.shape[0]
    A_f = np.array(A.tolist(), dtype=float)
    b_f = np.array(b.tolist(), dtype=float).reshape(-1, 1)
    if choice.poles is not None:
        poles = np.array(choice.poles, dtype=complex)
        if len(poles) != n:
            raise UsageError(f"--poles: the plant has {n} state(s), so give {n} poles, got "
                             f"{len(poles)}")
        if np.any(poles.real >= 0):
            raise UsageError("--poles: every pole must have a negative real part (A − BK "
                             "Hurwitz)")
        if not np.array_equal(np.sort_complex(poles), np.sort_complex(poles.conj())):
            raise UsageError("--poles: complex poles must come in conjugate pairs "
                             "(-1+2j,-1-2j)")
        K = np.asarray(control.acker(A_f, b_f, poles), dtype=float).reshape(-1)
    else:
        q = np.array(choice.lqr_q or (1.0,), dtype=float)
        if q.size == 1:
            q = np.full(n, q[0])
        if q.size != n:
            raise UsageError(f"--lqr-q: give one weight or {n}, got {q.size}")
        if np.any(q <= 0) or choice.lqr_r <= 0:
            raise UsageError("--lqr-q and --lqr-r must be positive")
        K_lqr, _, _ = control.lqr(A_f, b_f, np.diag(q), np.array([[choice.lqr_r]]))
        K = np.asarray(K_lqr, dtype=float).reshape(-1)
    K = _rounded(K)
    A_cl = A_f - b_f @ K.reshape(1, -1)
    eig = np.linalg.eigvals(A_cl)
    if np.any(eig.real >= 0):
        raise UsageError(f"A − BK is not Hurwitz (poles {poles_text(eig)}); choose other "
                         "poles or weights")
    if choice.poles is not None:
        _check_poles(eig, np.array(choice.poles, dtype=complex))
    P = scipy.linalg.solve_continuous_lyapunov(A_cl.T, -np.eye(n))
    P = _rounded((P + P.T) / 2)
    Q = _exact_q(A, b, K, P)
    return LinearDesign(K, A_cl, eig, P, Q, P @ b_f.reshape(-1), choice.describe())


def _rounded(values: np.ndarray) -> np.ndarray:
    return np.vectorize(lambda v: float(f"{v:.{DIGITS}g}"))(values).astype(float)


def exact(values: np.ndarray) -> sp.Matrix:
    """The decimals of a float array as an exact rational matrix."""
    array = np.atleast_2d(values)
    return sp.Matrix([[sp.Rational(repr(float(v))) for v in row] for row in array])


def _exact_q(A: sp.Matrix, b: sp.Matrix, K: np.ndarray, P: np.ndarray) -> np.ndarray:
    """Q = −((A − BK)ᵀP̄ + P̄(A − BK)) in rationals, proved positive definite (minors)."""
    A_cl = A - b * exact(K)
    P_ex = exact(P)
    Q = -(A_cl.T * P_ex + P_ex * A_cl)
    minors = [Q[:k, :k].det() for k in range(1, Q.shape[0] + 1)]
    if not all(m > 0 for m in minors):
        raise UsageError("the rounded Lyapunov matrix does not certify A − BK (Q not "
                         "positive definite); choose better-conditioned poles or weights")
    return np.array(Q.tolist(), dtype=float)


def _check_poles(eig: np.ndarray, wanted: np.ndarray) -> None:
    """Ackermann's formula is ill-conditioned for large n: refuse a K that misses."""
    got = np.sort_complex(eig)
    want = np.sort_complex(wanted)
    ok: bool
    if len(set(np.round(want, 12))) == len(want):
        ok = bool(np.all(np.abs(got - want) <= EIGEN_TOLERANCE * np.maximum(1, np.abs(want))))
    else:  # repeated poles are ill-conditioned eigenvalues: compare the polynomials
        ok = bool(np.allclose(np.poly(eig), np.poly(wanted).real, rtol=EIGEN_TOLERANCE, atol=0))
    if not ok:
        raise UsageError(f"--poles: K places the poles at {', '.join(map(_number, got))} "
                         "(pole placement lost accuracy); choose poles closer together")


def parse_poles(text: str) -> tuple[complex, ...]:
    """``"-1,-2"`` or ``"-1+2j,-1-2j"`` as complex numbers (Python's number syntax only)."""
    out = []
    for part in text.split(","):
        try:
            out.append(complex(part.strip().replace(" ", "")))
        except ValueError:
            raise UsageError(f"--poles: '{part.strip()}' is not a number (write -1 or "
                             "-1+2j, separated by commas)") from None
    if not all(np.isfinite(p.real) and np.isfinite(p.imag) for p in out):
        raise UsageError("--poles: poles must be finite")
    return tuple(out)


def parse_weights(text: str) -> tuple[float, ...]:
    """``"1"`` or ``"10,1"``: the diagonal of the LQR state weight."""
    out = []
    for part in text.split(","):
        try:
            out.append(float(part))
        except ValueError:
            raise UsageError(f"--lqr-q: '{part.strip()}' is not a number") from None
    if not all(np.isfinite(out)):
        raise UsageError("--lqr-q: weights must be finite")
    return tuple(out)


def _number(z: complex | float) -> str:
    z = complex(z)
    if z.imag == 0:
        return f"{z.real:.6g}"
    return f"{z.real:.6g}{z.imag:+.6g}j"


def poles_text(poles: Sequence[complex] | np.ndarray) -> str:
    return ", ".join(_number(p) for p in np.sort_complex(np.asarray(poles)))
