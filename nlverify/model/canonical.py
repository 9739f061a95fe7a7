"""The controller canonical realization of a transfer function, without scipy.signal.

Importing ``scipy.signal`` costs over a second (it imports scipy.stats, interpolate and
optimize with it), and every spec whose plant is written as ``tf`` or ``zpk`` is realized
when it is built, so ``nlverify validate`` and every check would pay it. The realization
itself is a few array operations: these are those of ``scipy.signal.tf2ss`` and
``zpk2tf`` (scipy 1.17), in the same order, so the matrices are the same to the last bit
(``tests/test_canonical_realization.py`` compares them with scipy's on random operators).
"""

from __future__ import annotations

import numpy as np

# scipy.signal.normalize drops leading numerator coefficients this small (after dividing
# by den[0]) as zeros: the same threshold, so the two realizations have the same size.
_NEGLIGIBLE = 1e-14


def controller_form(num: np.ndarray, den: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A, B, C, D of num(s)/den(s) in controller canonical form (as ``scipy.signal.tf2ss``).

    ``num`` and ``den`` are coefficient vectors, highest power first, of a proper
    operator with at least one pole (``len(num) <= len(den)``, ``len(den) >= 2`` after
    leading zeros are trimmed): a constant gain has no states and is realized apart.
    """
    den = np.trim_zeros(np.atleast_1d(np.asarray(den)), "f")
    num = np.atleast_1d(np.asarray(num))
    num, den = num / den[0], den / den[0]
    leading = 0
    while leading < num.size - 1 and abs(num[leading]) <= _NEGLIGIBLE:
        leading += 1
    num = num[leading:]
    K = den.size
    num = np.hstack((np.zeros(K - num.size, dtype=num.dtype), num))[np.newaxis, :]
    D = np.atleast_2d(num[:, 0])
    A = np.r_[-np.array([den[1:]]), np.eye(K - 2, K - 1)]
    B = np.eye(K - 1, 1)
    C = num[:, 1:] - np.outer(num[:, 0], den[1:])
    return A, B, C, D.reshape((C.shape[0], B.shape[1]))


def monic_product(roots: np.ndarray) -> np.ndarray:
    """The coefficients of prod (s - r) over ``roots`` (as scipy.signal's ``poly``): real
    when the roots come in conjugate pairs."""
    roots = np.atleast_1d(np.asarray(roots))
    if roots.size == 0:
        return np.asarray(1.0, dtype=np.real(roots).dtype)
    a = np.ones((1,), dtype=roots.dtype)
    one = np.ones_like(roots[0])
    for root in roots:
        a = np.convolve(a, np.stack((one, -root)), mode="full")
    if np.iscomplexobj(a):
        as_complex = np.asarray(roots, dtype=np.complex128)
        if np.all(np.sort(np.imag(as_complex)) == np.sort(np.imag(np.conj(as_complex)))):
            a = np.array(np.real(a), copy=True)
    return a


def zpk_polynomials(zeros: np.ndarray, poles: np.ndarray, gain: float
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Numerator and denominator of gain·prod(s - z)/prod(s - p) (as ``scipy.signal.zpk2tf``)."""
    k = np.atleast_1d(np.asarray(gain, dtype=np.result_type(np.real(zeros), np.real(poles),
                                                            gain)))
    return np.multiply(k, monic_product(zeros)), np.atleast_1d(monic_product(poles))
