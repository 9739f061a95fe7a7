"""The ultimate-bound certificate: {V <= c} invariant and attracting under every admissible
disturbance (quadratic V, or a polynomial V of a chosen degree).

``proved`` only when the certificate passed the exact re-verification, ``falsified``
only with an instability proof, otherwise ``inconclusive`` with the reason.
"""

from __future__ import annotations

from collections.abc import Sequence
from fractions import Fraction

import sympy as sp

from nlverify.certify import bounded, exact
from nlverify.certify.kinds.common import box_text, certificate, point_text, result
from nlverify.certify.kinds.levels import (
    bounding_box,
    level_evidence,
    output_bound,
    quadratic_P,
)
from nlverify.certify.loop import CertLoop
from nlverify.certify.options import LyapunovOptions
from nlverify.certify.polylyap import output_range, polynomial_bound
from nlverify.certify.polynomial import (
    Poly,
    combine,
    exact_expr,
    is_polynomial,
    multiply,
    to_poly,
    variable,
)
from nlverify.expr.compile import as_expr
from nlverify.model.system import System
from nlverify.verdicts import CheckResult, Verdict


def ultimate_bound(system: System, cert_loop: CertLoop, options: LyapunovOptions) -> CheckResult:
    """The ultimate bound of the loop under every admissible disturbance."""
    if options.degree > 2:
        return _polynomial_ultimate(system, cert_loop, options)
    P = quadratic_P(cert_loop)
    cert = bounded.ultimate_bound(cert_loop, P, epsilon=options.epsilon,
                                  max_level=options.max_level, tolerance=options.tolerance)
    box = box_text(cert_loop)
    metrics: dict[str, float] = {"solve_time_s": cert.solve_time_s, "programs": cert.steps}
    if cert.level is None:
        evidence = level_evidence("ultimate_bound", cert_loop, cert, {}, {}, options.epsilon)
        return result("ultimate_bound", Verdict.INCONCLUSIVE,
                       f"no certificate of ultimate boundedness with V = {evidence.V} for "
                       f"{box}: no level c <= {options.max_level:g} passes "
                       f"(V' <= -{options.epsilon:g} (V - c) outside V <= c; {cert.reason}). "
                       "This is no proof of instability: the montecarlo check searches for "
                       "the counterexample (constant disturbances at the box's vertices)",
                       metrics, evidence)
    region = bounding_box(cert_loop, P, cert.level)
    bounds: dict[str, float] = {}
    output = output_bound(system, cert_loop, P, cert.level)
    if output is not None:
        bounds = {"y_min": output[0], "y_max": output[1],
                  "sup_abs_y": max(abs(output[0]), abs(output[1]))}
    x0 = [c0 - c for c0, c in zip(cert_loop.x0, cert_loop.center, strict=True)]
    inside = exact.quadratic_form(P, x0) <= cert.level
    metrics.update({"level": exact.up(cert.level), **bounds})
    evidence = level_evidence("ultimate_bound", cert_loop, cert, region, bounds, options.epsilon)
    if cert.level == 0:
        summary = (f"V = {evidence.V}: V' <= -{options.epsilon:g} V for every {box}, so "
                   f"x* = {point_text(cert_loop)} attracts every trajectory exponentially "
                   "whatever the "
                   f"disturbance, V(t) <= V(0) e^(-{options.epsilon:g} t) "
                   "(SOS identity re-verified exactly"
                   + (", on each vertex of the box where V' is concave in the disturbance)"
                      if any(p["variables"] != [v.name for v in cert_loop.variables]
                             for p in cert.programs) else ")"))
    else:
        y_text = (f"; y in [{output[0]:.6g}, {output[1]:.6g}]" if output is not None else "")
        summary = (f"V = {evidence.V}: V' <= -{options.epsilon:g} (V - c) wherever "
                   f"V >= c = {float(cert.level):.6g}, for every {box}: every trajectory "
                   f"enters V <= c and stays{y_text} ultimately"
                   + (", and for all t from the spec's x(0), which lies inside"
                      if inside else "")
                   + " (SOS identity re-verified exactly)")
    return result("ultimate_bound", Verdict.PROVED, summary, metrics, evidence)


def _centred_output(system: System, cert_loop: CertLoop) -> tuple[Poly, Fraction] | None:
    """h = y − y* over ξ and y* = y(x*), when y is polynomial in the states."""
    y = system.loop.signals.get("y")
    if not y:
        return None
    expr = exact_expr(as_expr(y[0]).xreplace({w: 0 for w in system.loop.w}))
    if not is_polynomial(expr, cert_loop.states):
        return None
    shift = {s: s + sp.Rational(c.numerator, c.denominator)
             for s, c in zip(cert_loop.states, cert_loop.center, strict=True)}
    h = to_poly(expr.xreplace(shift), cert_loop.states)
    y_star = h.pop((0,) * len(cert_loop.states), Fraction(0))
    return h, y_star


def _polynomial_ultimate(system: System, cert_loop: CertLoop, options: LyapunovOptions
                         ) -> CheckResult:
    """The ultimate bound with a polynomial V of the chosen degree, searched by SOS."""
    output = _centred_output(system, cert_loop)
    ns = len(cert_loop.states)
    if output is not None:
        size, measured = multiply(output[0], output[0]), "|y - y*|"
    else:
        size = combine(*[(Fraction(1), multiply(variable(i, ns), variable(i, ns)))
                         for i in range(ns)])
        measured = "|x - x*|"
    cert = polynomial_bound(cert_loop, size, options.degree, options.tolerance)
    box = box_text(cert_loop)
    metrics: dict[str, float] = {"solve_time_s": cert.solve_time_s, "programs": cert.steps}
    V_text = "" if cert.V is None else _polynomial_text(cert.V, cert_loop)
    evidence = certificate(
        method="ultimate_bound", states=cert_loop.names, V=V_text,
        center=[float(c) for c in cert_loop.center],
        level=None if cert.V is None else 1.0, status=cert.status,
        solve_time_s=cert.solve_time_s,
        margins={"sos_margin": cert.margin, "degree": float(options.degree),
                 **({} if cert.epsilon is None else {"epsilon": float(cert.epsilon)}),
                 **({} if cert.s is None else {"s": exact.down(cert.s)})},
        rechecked={"identity": "V >= s h^2 and the SOS identity of every piece in exact "
                               "rationals (V rounded, Gram matrices projected)",
                   "programs_solved": cert.steps, "program_pieces": cert.programs,
                   "variables": [v.name for v in cert_loop.variables],
                   "V_coefficients": {",".join(map(str, m)): float(c)
                                      for m, c in (cert.V or {}).items()},
                   "multipliers": cert.multipliers})
    if cert.V is None or cert.s is None or cert.epsilon is None:
        return result("ultimate_bound", Verdict.INCONCLUSIVE,
                       f"no polynomial V of degree {options.degree} certifies ultimate "
                       f"boundedness for {box}: {cert.reason}. This is no proof of "
                       "instability: the montecarlo check searches for the counterexample",
                       metrics, evidence)
    radius = Fraction(exact.sqrt_up(1 / cert.s))
    bounds: dict[str, float]
    if output is not None:
        # each side: the tighter of 1/sqrt(s) and the range of h over V <= 1 (both proved)
        above, below, seconds, programs = output_range(cert.V, output[0], ns,
                                                       options.tolerance)
        metrics["solve_time_s"] += seconds
        metrics["programs"] += programs
        evidence = evidence.model_copy(update={
            "solve_time_s": metrics["solve_time_s"],
            "rechecked": {**evidence.rechecked, "programs_solved": metrics["programs"],
                          "output_range": "beta -+ (y - y*) = s0 + s1 (1 - V), exact"}})
        y_star = output[1]
        bounds = {"y_min": exact.down(y_star - min(radius, below or radius)),
                  "y_max": exact.up(y_star + min(radius, above or radius))}
        bounds["sup_abs_y"] = max(abs(bounds["y_min"]), abs(bounds["y_max"]))
        claim = f"y in [{bounds['y_min']:.6g}, {bounds['y_max']:.6g}]"
    else:
        bounds = {"norm_x": exact.up(radius)}
        claim = f"|x - x*| <= {bounds['norm_x']:.6g}"
    evidence = evidence.model_copy(update={"bounds": bounds})
    metrics.update({"level": 1.0, **bounds})
    start = [c0 - c for c0, c in zip(cert_loop.x0, cert_loop.center, strict=True)]
    inside = sum((c * _monomial_at(m, start) for m, c in cert.V.items()), Fraction(0)) <= 1
    return result("ultimate_bound", Verdict.PROVED,
                   f"V = {V_text} (degree {options.degree}, searched by SOS): V' <= "
                   f"-{float(cert.epsilon):.4g} (V - 1) for every {box}, and V >= s {measured}^2 "
                   f"with s = {float(cert.s):.6g}: every trajectory enters V <= 1 and stays; "
                   f"{claim} ultimately"
                   + (", and for all t from the spec's x(0), which lies inside"
                      if inside else "")
                   + " (SOS identities re-verified exactly)", metrics, evidence)


def _monomial_at(m: tuple[int, ...], point: Sequence[Fraction]) -> Fraction:
    out = Fraction(1)
    for k, x in zip(m, point, strict=True):
        out *= x ** k
    return out


def _polynomial_text(V: Poly, cert_loop: CertLoop) -> str:
    """V as text in the loop's own coordinates, 6 digits."""
    shifted = [sp.Symbol(n) - sp.Float(float(c), 8) if c else sp.Symbol(n)
               for n, c in zip(cert_loop.names, cert_loop.center, strict=True)]
    expr = sum((sp.Float(float(c), 8) * sp.Mul(*[x ** k for x, k in zip(shifted, m, strict=True)])
                for m, c in V.items()), sp.Integer(0))
    return str(sp.expand(expr).evalf(6))
