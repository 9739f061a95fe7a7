"""LTI operators of the spec as state-space matrices (controller canonical realizations)."""

from __future__ import annotations

import dataclasses

import numpy as np
import sympy as sp

from nlverify.errors import ModelError
from nlverify.expr.parse import exact
from nlverify.model.canonical import controller_form, zpk_polynomials
from nlverify.spec.models import LTI, StateSpace, ZerosPolesGain


@dataclasses.dataclass(frozen=True)
class StateSpaceMatrices:
    """x' = A x + B u, y = C x + D u."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    @property
    def n_inputs(self) -> int:
        return self.B.shape[1]

    @property
    def n_outputs(self) -> int:
        return self.C.shape[0]

    @property
    def strictly_proper(self) -> bool:
        return not np.any(self.D)


def realize(lti: LTI, field: str, n_channels: int = 1) -> StateSpaceMatrices:
    """A state-space realization of the spec's LTI operator.

    A scalar ``gain`` acting on ``n_channels`` channels is the diagonal gain.

    Raises
    ------
    ModelError
        When the operator is improper or its matrices do not fit together.
    """
    if lti.gain is not None:
        K = np.atleast_2d(np.asarray(lti.gain, dtype=float))
        if K.shape == (1, 1) and n_channels > 1:
            K = K[0, 0] * np.eye(n_channels)
        return StateSpaceMatrices(np.zeros((0, 0)), np.zeros((0, K.shape[1])),
                                  np.zeros((K.shape[0], 0)), K)
    if lti.tf is not None:
        num = np.trim_zeros(np.asarray(lti.tf.num, dtype=float), "f")
        den = np.trim_zeros(np.asarray(lti.tf.den, dtype=float), "f")
        return _from_polynomials(num, den, field + ".tf")
    if lti.zpk is not None:
        return _from_zpk(lti.zpk, field + ".zpk")
    assert lti.ss is not None
    return _from_ss(lti.ss, field + ".ss")


def _from_polynomials(num: np.ndarray, den: np.ndarray, field: str) -> StateSpaceMatrices:
    if den.size == 0:
        raise ModelError("the denominator is zero", field=field + ".den")
    if num.size == 0:
        raise ModelError("the numerator is zero, so the operator is identically zero and its "
                         "denominator means nothing; write {gain: 0} for a zero operator",
                         field=field + ".num")
    _refuse_improper(num.size > den.size, f"numerator degree {num.size - 1} > denominator "
                     f"degree {den.size - 1}", field)
    if den.size == 1:
        return _static_gain(num[-1] / den[0])
    A, B, C, D = controller_form(num, den)
    return StateSpaceMatrices(np.atleast_2d(A), np.atleast_2d(B), np.atleast_2d(C),
                              np.atleast_2d(D))


def _refuse_improper(improper: bool, why: str, field: str) -> None:
    if improper:
        raise ModelError(f"improper transfer function ({why}); it cannot be realized",
                         field=field)


def _static_gain(gain: float) -> StateSpaceMatrices:
    """The realization of a constant gain: no states."""
    return StateSpaceMatrices(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)),
                              np.array([[gain]]))


def _roots(items: list[float | list[float]], field: str) -> np.ndarray:
    roots: list[complex] = []
    for i, item in enumerate(items):
        if isinstance(item, list):
            if len(item) != 2:
                raise ModelError("a complex pair is written [re, im]", field=f"{field}[{i}]")
            roots += [complex(item[0], item[1]), complex(item[0], -item[1])]
        else:
            roots.append(complex(item))
    return np.asarray(roots)


def _from_zpk(zpk: ZerosPolesGain, field: str) -> StateSpaceMatrices:
    zeros = _roots(zpk.zeros, field + ".zeros")
    poles = _roots(zpk.poles, field + ".poles")
    if zpk.gain == 0:
        raise ModelError("gain 0 makes the operator identically zero, so its zeros and poles "
                         "mean nothing; write {gain: 0} for a zero operator",
                         field=field + ".gain")
    _refuse_improper(zeros.size > poles.size, f"{zeros.size} zeros > {poles.size} poles", field)
    if poles.size == 0:
        return _static_gain(float(zpk.gain))
    A, B, C, D = controller_form(*zpk_polynomials(zeros, poles, float(zpk.gain)))
    return StateSpaceMatrices(*(np.atleast_2d(np.real(m)).astype(float) for m in (A, B, C, D)))


def _from_ss(ss: StateSpace, field: str) -> StateSpaceMatrices:
    def matrix(rows: list[list[float]], name: str) -> np.ndarray:
        if len({len(r) for r in rows}) > 1:
            raise ModelError("rows of different lengths", field=f"{field}.{name}")
        return np.asarray(rows, dtype=float).reshape(len(rows), len(rows[0]) if rows else 0)

    A, B, C = matrix(ss.A, "A"), matrix(ss.B, "B"), matrix(ss.C, "C")
    n = A.shape[0]
    if n == 0 and ss.D is not None:  # a static gain: empty B (0 x m) and C (p x 0) sized by D
        p, m = matrix(ss.D, "D").shape
        B = np.zeros((0, m)) if B.size == 0 else B
        C = np.zeros((p, 0)) if C.size == 0 else C
    if A.shape != (n, n):
        raise ModelError(f"A must be square, got {A.shape[0]}x{A.shape[1]}", field=field + ".A")
    if B.shape[0] != n:
        raise ModelError(f"B must have {n} rows (one per state), got {B.shape[0]}",
                         field=field + ".B")
    if C.shape[1] != n:
        raise ModelError(f"C must have {n} columns (one per state), got {C.shape[1]}",
                         field=field + ".C")
    D = np.zeros((C.shape[0], B.shape[1])) if ss.D is None else matrix(ss.D, "D")
    if D.shape != (C.shape[0], B.shape[1]):
        raise ModelError(f"D must be {C.shape[0]}x{B.shape[1]}, got {D.shape[0]}x{D.shape[1]}",
                         field=field + ".D")
    return StateSpaceMatrices(A, B, C, D)


def feedback_matrix(plant: StateSpaceMatrices, controller: StateSpaceMatrices) -> sp.Matrix:
    """A of the unity-feedback loop u = −C y around an LTI plant (negative feedback), in
    exact rationals of the realizations' entries, state (plant, controller).

    Raises
    ------
    ModelError
        When I + D_c D_p is singular (an ill-posed algebraic loop).
    """
    p, c = plant, controller
    if c.n_inputs != p.n_outputs or c.n_outputs != p.n_inputs:
        raise ModelError(
            f"controller is {c.n_outputs}x{c.n_inputs} but the plant is "
            f"{p.n_outputs}x{p.n_inputs}")
    Ap, Bp, Cp, Dp = (rational_matrix(a) for a in (p.A, p.B, p.C, p.D))
    Ac, Bc, Cc, Dc = (rational_matrix(a) for a in (c.A, c.B, c.C, c.D))
    E = sp.eye(p.n_inputs) + Dc * Dp
    if E.det() == 0:
        raise ModelError("the loop has an ill-posed algebraic loop (I + D_c D_p singular)")
    Ei = E.inv()
    # u = -(Cc xc + Dc y), y = Cp xp + Dp u  =>  u = -Ei (Cc xc + Dc Cp xp)
    Ku_p = -Ei * Dc * Cp
    Ku_c = -Ei * Cc
    y_p = Cp + Dp * Ku_p
    y_c = Dp * Ku_c
    top = (Ap + Bp * Ku_p).row_join(Bp * Ku_c)
    bottom = (Bc * y_p).row_join(Ac + Bc * y_c)
    return top.col_join(bottom)


def rational_matrix(a: object) -> sp.Matrix:
    """A numeric matrix with exact rationals, so symbolic cancellation stays exact."""
    array = np.asarray(a, dtype=float)
    # not nsimplify: it sympifies strings; shape kept for empty (0 x n) matrices
    return sp.Matrix(array.shape[0], array.shape[1] if array.ndim == 2 else 1,
                     [exact(v) for v in array.reshape(-1)])
