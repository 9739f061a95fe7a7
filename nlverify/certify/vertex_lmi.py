"""The common decay rate of many exact vertex matrices: the rate LMI posed for the
slowest of them, the rate then re-checked for all.

A P that makes every matrix of a subset decay at rate α need not make the others do so,
but the rate P certifies for all of them (:func:`nlverify.certify.linear.certified_rate`,
exact) is a rate that holds; where it falls short of α the slowest of the others join the
LMI and it is solved again. So a polytope of hundreds of vertices costs the LMI of the few
that bind, and the rate is the one the whole set has in the metric found. The matrices are
exact rationals: the LMI and the first re-check use their doubles, and where a double is
not the rational itself the rate is re-checked once more for the rationals.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from fractions import Fraction

import numpy as np

from nlverify.certify import exact
from nlverify.certify.linear import LinearCertificate, certified_rate, decay_rate
from nlverify.certify.pieces import holds_for

ACTIVE = 48
"""Vertex matrices the LMI takes at a time where a metric hints which are slowest."""


def vertex_rates(matrices: Sequence[np.ndarray], P: np.ndarray) -> np.ndarray:
    """The largest α with AᵀP + PA ⪯ −2αP, for each matrix A (floating point)."""
    import scipy.linalg as sla

    return np.array([sla.eigh(-(a.T @ P + P @ a), 2 * P, eigvals_only=True)[0]
                     for a in matrices])


def common_rate(matrices: Sequence[exact.RationalMatrix], tolerance: float,
                hint: np.ndarray | None = None) -> LinearCertificate:
    """The common decay rate of the matrices (bisection to ``tolerance``, relative),
    re-verified exactly for every one of them; ``hint``: a metric whose slowest matrices
    are posed first (None: all of them at once)."""
    floats = [np.array([[float(v) for v in row] for row in m]) for m in matrices]
    active = (list(range(len(floats))) if hint is None or len(floats) <= ACTIVE
              else _slowest(floats, hint, set()))
    while True:
        cert = decay_rate([floats[i] for i in active], tolerance)
        if not cert.proved or cert.P is None or len(active) == len(floats):
            break
        rate, reason = certified_rate(floats, cert.P)
        more = _slowest(floats, cert.P, set(active))
        if rate >= cert.rate * (1 - tolerance) or not more:
            cert = dataclasses.replace(cert, rate=rate, verified=bool(np.isfinite(rate)),
                                       reason=reason)
            break
        active += more
    return _exactly(matrices, cert)


def _slowest(floats: Sequence[np.ndarray], P: np.ndarray, taken: set[int]) -> list[int]:
    rates = vertex_rates(floats, P)
    return [int(i) for i in np.argsort(rates) if int(i) not in taken][:ACTIVE]


def _exactly(matrices: Sequence[exact.RationalMatrix], cert: LinearCertificate
             ) -> LinearCertificate:
    """The certificate re-checked for the rational matrices where a double is not one of
    them (its rate shrunk a little where that is needed)."""
    if not cert.proved or cert.P is None or all(
            Fraction(float(v)) == v for m in matrices for row in m for v in row):
        return cert
    for shrink in (0.0, 1e-9, 1e-6, 1e-3):
        rate = cert.rate * (1 - shrink)
        if holds_for(matrices, cert.P, rate):
            return dataclasses.replace(cert, rate=rate)
    return dataclasses.replace(cert, verified=False,
                               reason="the LMI does not hold exactly for the exact matrices")
