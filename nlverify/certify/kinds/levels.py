"""The level-set certificates' shared parts: the quadratic V from the linearization, the
evidence of a level, V' samples for plots, the bounding box of {V <= c} and the
range of a linear output y over it.

``proved`` only when the certificate passed the exact re-verification, ``falsified``
only with an instability proof, otherwise ``inconclusive`` with the reason.
"""

from __future__ import annotations

import itertools
from fractions import Fraction

import numpy as np
import sympy as sp

from nlverify.certify import exact
from nlverify.certify.bounded import (
    LevelCertificate,
    normalized_lyapunov,
)
from nlverify.certify.kinds.common import certificate, quadratic_text
from nlverify.certify.loop import CertLoop, jacobian_at_center
from nlverify.certify.polynomial import exact_expr
from nlverify.evidence import CertificateEvidence
from nlverify.expr.compile import as_expr
from nlverify.model.system import System


def quadratic_P(cert_loop: CertLoop) -> exact.RationalMatrix:
    return normalized_lyapunov(jacobian_at_center(cert_loop), len(cert_loop.states))


def level_evidence(method: str, cert_loop: CertLoop, cert: LevelCertificate,
                    region: dict[str, list[float]], bounds: dict[str, float],
                    epsilon: float) -> CertificateEvidence:
    return certificate(
        method=method, states=cert_loop.names, V=quadratic_text(cert.P, cert_loop),
        P=exact.to_float(cert.P).tolist(),
        center=[float(c) for c in cert_loop.center],
        # outward for a bound, inward for a set of initial states (every {V <= c} with
        # c_in <= c <= c_out is a robust region too)
        level=None if cert.level is None else (
            exact.down(cert.level) if method in ("region_of_attraction", "robust_region")
            else exact.up(cert.level)),
        region=region,
        margins={"epsilon": epsilon, **cert.margins}, bounds=bounds, status=cert.status,
        solve_time_s=cert.solve_time_s,
        rechecked={"identity": "SOS identity of every piece in exact rationals",
                   "programs": cert.programs_count, "programs_solved": cert.steps,
                   "program_pieces": cert.programs,
                   "variables": [v.name for v in cert_loop.variables],
                   "multipliers": cert.multipliers},
        # a region of attraction is about the loop at w = 0, a bound about every w
        samples=vdot_samples(cert_loop, cert.P, cert.level,
                             worst=method != "region_of_attraction"))


def vdot_samples(cert_loop: CertLoop, P: exact.RationalMatrix, level: Fraction | None,
                 worst: bool = True) -> list[list[float]]:
    """V' on a 9-point-per-axis grid of 1.5 times the box of V <= level, rows (x_1, ...,
    x_n, V'), for plots of loops with at most 3 states: under the ``worst`` disturbance
    (what a bound is about), else at w = 0. The worst is the max over the points -b, 0, b
    of each channel (the box's vertices, centre and midpoints): exact where V' is affine
    in w (an additive disturbance), a lower bound elsewhere."""
    n = len(cert_loop.states)
    if level is None or level <= 0 or n > 3:
        return []
    from nlverify.expr.compile import compile_vector

    rhs = compile_vector([as_expr(e) for e in cert_loop.rhs], list(cert_loop.variables))
    p = exact.to_float(P)
    half = 1.5 * np.sqrt(float(level) * np.diag(np.linalg.inv(p)))
    axes = [np.linspace(-h, h, 9) for h in half]
    xi = np.array(np.meshgrid(*axes, indexing="ij")).reshape(n, -1).T
    vdot = np.full(len(xi), -np.inf)
    levels = [(-float(b), 0.0, float(b)) if worst else (0.0,) for b in cert_loop.w_bound]
    for w in itertools.product(*levels):
        columns = [*xi.T, *(np.full(len(xi), v) for v in w)]
        with np.errstate(all="ignore"):
            f = np.asarray(rhs(*columns), dtype=float).reshape(n, -1).T
        # a NaN at any w (outside the loop's domain) makes the sample NaN: dropped below
        vdot = np.maximum(vdot, 2 * np.einsum("ki,ij,kj->k", xi, p, f))
    centre = np.array([float(c) for c in cert_loop.center])
    return [[*(row + centre), v] for row, v in zip(xi, vdot, strict=True) if np.isfinite(v)]


def bounding_box(cert_loop: CertLoop, P: exact.RationalMatrix, level: Fraction
              ) -> dict[str, list[float]]:
    """The bounding box of {V ≤ c}: x*_i ± sqrt(c (P⁻¹)_ii), rounded outward."""
    inverse = exact.inverse(P)
    out = {}
    for i, (name, c) in enumerate(zip(cert_loop.names, cert_loop.center, strict=True)):
        r = Fraction(exact.sqrt_up(level * inverse[i][i]))
        out[name] = [exact.down(c - r), exact.up(c + r)]
    return out


def output_bound(system: System, cert_loop: CertLoop, P: exact.RationalMatrix, level: Fraction
                 ) -> tuple[float, float] | None:
    """y's range over {V ≤ c} when y is linear in the states (exact, rounded outward)."""
    y = system.loop.signals.get("y")
    if not y:
        return None
    expr = exact_expr(as_expr(y[0]).xreplace({w: 0 for w in system.loop.w}))
    h = [sp.diff(expr, s) for s in cert_loop.states]
    centre = {s: sp.Rational(c.numerator, c.denominator)
              for s, c in zip(cert_loop.states, cert_loop.center, strict=True)}
    y_star = expr.xreplace(centre)
    if any(not c.is_Rational for c in h) or not y_star.is_Rational:
        return None
    hq = [Fraction(int(c.p), int(c.q)) for c in h]
    ys = Fraction(int(y_star.p), int(y_star.q))
    inverse = exact.inverse(P)
    r = Fraction(exact.sqrt_up(level * exact.quadratic_form(inverse, hq)))
    return exact.down(ys - r), exact.up(ys + r)
