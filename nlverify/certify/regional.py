"""Regions of attraction of non-polynomial loops, on a box R where a Taylor model holds.

On R the loop (w = 0) is the Taylor model of :mod:`nlverify.certify.taylor`: a polynomial
f(ξ, δ) affine in the remainder coefficients δ, which lie in a box. The SOS condition of
:func:`nlverify.certify.bounded.region_of_attraction`, −V' − ε|ξ|² ≥ 0 on {V ≤ c}, is affine
in δ too, so it holds for every δ of the box when it holds at each vertex: the vertices
are the pieces of one polynomial loop, and one level c must pass on all of them. V is
scaled so that {V ≤ L} is the largest ellipsoid in R (its bounding box x*_i ±
sqrt(c (P⁻¹)_ii) inside R, exactly) and the bisection's levels stay ≤ L: every certified
set lies in R, where the model holds (checked again exactly). L = 16 + 1/64 puts the
bisection's bracket 1, 4, 16 just below it, so that a set limited by R itself is found
within 0.1 % (the bisection does not split a bracket that ends at its largest level).
Boxes R shrunk about x* (halves) are tried too: a smaller R encloses tighter remainders,
and the largest certified set is kept.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from fractions import Fraction

import sympy as sp

from nlverify.certify import bounded, exact
from nlverify.certify.bounded import LevelCertificate
from nlverify.certify.loop import CertLoop, Piece
from nlverify.certify.taylor import NoModel, TaylorModel, taylor_model
from nlverify.expr.compile import as_expr

_SHRINKS = 4  # R, R/2, R/4, R/8 about x*
_CAP = Fraction(16) + Fraction(1, 64)  # the level of the largest ellipsoid in R


@dataclasses.dataclass(frozen=True)
class RegionalCertificate:
    """The best certificate found (``cert.level`` None: none), the box R it holds on
    (absolute, per state), the Taylor model there, and why the other boxes failed."""

    cert: LevelCertificate | None
    region: dict[str, tuple[Fraction, Fraction]]
    model: TaylorModel | None
    reasons: tuple[str, ...]
    solve_time_s: float
    steps: int


def region_box(cert_loop: CertLoop, region: Mapping[str, list[float]], radius: float
               ) -> dict[str, tuple[Fraction, Fraction]]:
    """The box R per state: ``region``'s range, else x*_i ± radius (exact)."""
    out = {}
    for name, c in zip(cert_loop.names, cert_loop.center, strict=True):
        lo, hi = region.get(name, (float(c) - radius, float(c) + radius))
        out[name] = (exact.exact(lo), exact.exact(hi))
    return out


def regional_attraction(cert_loop: CertLoop, P: exact.RationalMatrix,
                        region: Mapping[str, tuple[Fraction, Fraction]], *, degree: int,
                        epsilon: float, tolerance: float) -> RegionalCertificate:
    """The largest certified {V ≤ c} in the region of attraction of x* inside R or one of
    its halvings about x* (see the module docstring)."""
    names = cert_loop.names
    outside = [n for n, c in zip(names, cert_loop.center, strict=True)
               if not region[n][0] < c < region[n][1]]
    if outside:
        return RegionalCertificate(None, dict(region), None,
                                   (f"x* lies outside the region along {', '.join(outside)}",),
                                   0.0, 0)
    nominal = {w: 0 for w in cert_loop.w}
    rhs = [as_expr(e).xreplace(nominal) for e in cert_loop.rhs]
    inverse = exact.inverse(P)
    best: tuple[Fraction, RegionalCertificate] | None = None
    reasons: list[str] = []
    seconds, steps = 0.0, 0
    for k in range(_SHRINKS):
        scale = Fraction(1, 2 ** k)
        centred = {s: ((region[n][0] - c) * scale, (region[n][1] - c) * scale)
                   for s, n, c in zip(cert_loop.states, names, cert_loop.center, strict=True)}
        absolute = {n: (c + centred[s][0], c + centred[s][1])
                    for s, n, c in zip(cert_loop.states, names, cert_loop.center, strict=True)}
        try:
            model = taylor_model(rhs, cert_loop.states, centred, degree, names)
        except NoModel as exc:
            reasons.append(f"on {_text(absolute)}: {exc}")
            continue
        # the largest c with x*_i ± sqrt(c (P⁻¹)_ii) inside R along every axis
        cap = min(min(-lo, hi) ** 2 / inverse[i][i]
                  for i, (lo, hi) in enumerate(centred.values()))
        scaled = [[p * _CAP / cap for p in row] for row in P]
        pieces = tuple(Piece(f, (), label) for label, f in model.vertices())
        vertex_loop = dataclasses.replace(cert_loop, w=(), w_bound=(), pieces=pieces,
                                          switching=False)
        cert = bounded.region_of_attraction(vertex_loop, scaled, epsilon=epsilon,
                                            max_level=float(_CAP), tolerance=tolerance)
        seconds += cert.solve_time_s
        steps += cert.steps
        if cert.level is None or not _inside(scaled, cert.level, centred):
            reasons.append(f"on {_text(absolute)}: {cert.reason or 'not inside the region'}")
            continue
        size = cert.level * cap / _CAP  # the level in V = ξᵀPξ: comparable across boxes
        if best is None or size > best[0]:
            best = (size, RegionalCertificate(cert, absolute, model, (), 0.0, 0))
        elif size < best[0]:
            break  # a smaller box gave a smaller set: the remainders no longer bind
    if best is None:
        return RegionalCertificate(None, dict(region), None, tuple(reasons), seconds, steps)
    return dataclasses.replace(best[1], reasons=tuple(reasons), solve_time_s=seconds,
                               steps=steps)


def _inside(P: exact.RationalMatrix, level: Fraction,
            box: Mapping[sp.Symbol, tuple[Fraction, Fraction]]) -> bool:
    """{ξᵀPξ ≤ c} inside the centred box (exact): c (P⁻¹)_ii ≤ min(−lo_i, hi_i)²."""
    inverse = exact.inverse(P)
    return all(level * inverse[i][i] <= min(-lo, hi) ** 2
               for i, (lo, hi) in enumerate(box.values()))


def _text(box: Mapping[str, tuple[Fraction, Fraction]]) -> str:
    return ", ".join(f"{n} in [{float(lo):.6g}, {float(hi):.6g}]" for n, (lo, hi) in box.items())
