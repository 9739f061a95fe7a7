"""Certificates as check results: what was proved, in words, with typed evidence.

Each function seeks one certificate and returns its CheckResult: ``proved`` only when
the certificate passed the exact re-verification, ``falsified`` only with an instability
proof, otherwise ``inconclusive`` with the solver's status and the reason.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from fractions import Fraction
from typing import Any

import numpy as np
import sympy as sp

from nlverify.certify import exact
from nlverify.certify.bounded import (
    LevelCertificate,
    normalized_lyapunov,
    region_of_attraction,
    ultimate_bound,
)
from nlverify.certify.contraction import contraction
from nlverify.certify.linear import decay_rate, lyapunov_equation
from nlverify.certify.loop import CertLoop, certification_loop, jacobian_at_center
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
from nlverify.evidence import CertificateEvidence
from nlverify.expr.compile import as_expr
from nlverify.model.system import System
from nlverify.verdicts import CheckResult, Verdict

CHECK = "lyapunov"


def _result(target: str, verdict: Verdict, summary: str, metrics: Mapping[str, float],
            evidence: CertificateEvidence) -> CheckResult:
    return CheckResult(CHECK, target, verdict, summary,
                       {k: float(v) for k, v in metrics.items()}, evidence)


def _cert(**fields: Any) -> CertificateEvidence:
    """Certificate evidence; every program here is solved by Clarabel through cvxpy."""
    return CertificateEvidence(solver="CLARABEL", **fields)


def _point(cl: CertLoop) -> str:
    return "(" + ", ".join(f"{n} = {float(c):.6g}" for n, c in
                           zip(cl.names, cl.center, strict=True)) + ")"


def _V(P: np.ndarray | exact.RationalMatrix, cl: CertLoop) -> str:
    """V as text, in the loop's own coordinates."""
    p = np.asarray(exact.to_float(P) if isinstance(P, list) else P)
    shifted = [sp.Symbol(n) - sp.Float(float(c), 8) if c else sp.Symbol(n)
               for n, c in zip(cl.names, cl.center, strict=True)]
    x = sp.Matrix(shifted)
    v = sp.expand((x.T * sp.Matrix(np.round(p, 8)) * x)[0]).evalf(6)
    # whole coefficients (to the 6 digits shown) without ".0": V = x**2, not 1.0*x**2
    return str(v.xreplace({f: sp.Integer(round(f)) for f in v.atoms(sp.Float)
                           if abs(f - round(f)) <= 1e-6 * max(1.0, abs(float(f)))}))


def linearization(cl: CertLoop) -> CheckResult:
    """Lyapunov's indirect method at x* for w = 0: Lyapunov equation and decay-rate LMI."""
    states = cl.names
    A = jacobian_at_center(cl)
    method = "lmi"
    if A is None or not np.isfinite(A).all():
        return _result("linearization", Verdict.INCONCLUSIVE,
                       "no linearization: no equilibrium found, or the loop is not "
                       "differentiable there", {}, _cert(method=method, states=states))
    eig = np.linalg.eigvals(A)
    abscissa = float(np.max(eig.real))
    where = _point(cl)
    exactness = "an exact equilibrium" if cl.equilibrium else "a numerical equilibrium"
    if abscissa > 1e-9 * max(1.0, float(np.max(np.abs(eig)))):
        worst = eig[int(np.argmax(eig.real))]
        return _result("linearization", Verdict.FALSIFIED,
                       f"unstable: the Jacobian at x* = {where} ({exactness}, w = 0) has the "
                       f"eigenvalue {worst.real:.6g}{worst.imag:+.6g}j in the right half-plane",
                       {"spectral_abscissa": abscissa},
                       _cert(method=method, states=states,
                                           center=[float(c) for c in cl.center],
                                           margins={"spectral_abscissa": abscissa}))
    equation = lyapunov_equation(A)
    lmi = decay_rate([A])
    linear = not any(e.free_symbols & set(cl.variables)
                     for e in sp.Matrix(cl.rhs).jacobian(sp.Matrix(cl.variables)))
    scope = ("globally: the loop is linear" if linear else
             "locally (Lyapunov's indirect method)")
    evidence = _cert(
        method=method, states=states, V=_V(lmi.P, cl) if lmi.P is not None else "",
        P=None if lmi.P is None else lmi.P.tolist(), center=[float(c) for c in cl.center],
        rate=lmi.rate, status=lmi.status, solve_time_s=lmi.solve_time_s + equation.solve_time_s,
        margins={"spectral_abscissa": abscissa, "lyapunov_equation_rate": equation.rate},
        rechecked={"P_positive_definite": "exact rational elimination",
                   "lmi": "-(A'P + PA) - 2 rate P >= 0 in exact rationals",
                   "A": "the Jacobian's binary values, exactly"})
    metrics = {"rate": lmi.rate, "spectral_abscissa": abscissa,
               "lyapunov_equation_rate": equation.rate,
               "solve_time_s": lmi.solve_time_s + equation.solve_time_s}
    if not (equation.verified and lmi.proved):
        return _result("linearization", Verdict.INCONCLUSIVE,
                       f"no verified quadratic Lyapunov function at x* = {where}: "
                       f"{lmi.reason or equation.reason or 'the LMI was not verified'} "
                       f"(spectral abscissa {abscissa:.4g}, solver status {lmi.status})",
                       metrics, evidence)
    return _result("linearization", Verdict.PROVED,
                   f"x* = {where} is exponentially stable for w = 0, {scope}: "
                   f"A'P + PA + I = 0 gives P > 0 (rate {equation.rate:.4g}); the LMI "
                   f"certifies the decay rate {lmi.rate:.6g} (the spectral abscissa is "
                   f"{abscissa:.6g}), re-verified in exact arithmetic", metrics, evidence)


def polytope(system: System, options: LyapunovOptions,
             rebuild: Callable[[Mapping[str, float]], System] | None) -> CheckResult:
    """A common quadratic Lyapunov function for the Jacobians at the box's vertices."""
    assert options.polytope is not None
    box = options.polytope
    states = [s.name for s in system.loop.states]
    evidence_region = {**box.states, **box.parameters}
    if box.parameters and rebuild is None:
        return _result("polytope", Verdict.INCONCLUSIVE,
                       "a parameter polytope needs the spec to rebuild the loop", {},
                       _cert(method="common_quadratic", states=states))
    names = list(box.parameters)
    systems: list[System] = []
    for values in _corners([box.parameters[n] for n in names]):
        systems.append(rebuild(dict(zip(names, values, strict=True))) if rebuild and names
                       else system)
    matrices, note = [], ""
    for s in systems:
        cl = certification_loop(s)
        J = sp.Matrix(cl.rhs).jacobian(sp.Matrix(cl.states)).xreplace({w: 0 for w in cl.w})
        symbols = {sym.name: sym for sym in cl.states}
        unknown = [n for n in box.states if n not in symbols]
        if unknown:
            return _result("polytope", Verdict.INCONCLUSIVE,
                           f"polytope.states: no state {unknown[0]} (states: "
                           f"{', '.join(symbols)})", {},
                           _cert(method="common_quadratic", states=states))
        varying = [symbols[n] for n in box.states]
        if any(sp.degree(sp.expand(e), v) > 1 for e in J for v in varying if e.has(v)):
            note = ("the Jacobian is not multi-affine in the state box, so its vertices do "
                    "not bound it")
        centre = {v: float(c) for v, c in zip(cl.states, cl.center, strict=True)}
        for corner in _corners([box.states[n] for n in box.states]):
            point = {v: val - centre[v] for v, val in zip(varying, corner, strict=True)}
            Jv = J.xreplace(point).xreplace({v: 0 for v in cl.states})
            matrices.append(np.array(Jv.evalf(), dtype=float))
    if len(names) == 1 and not box.states and rebuild is not None:
        # one parameter: its vertices bound the interval when J is affine in it
        middle = jacobian_at_center(certification_loop(
            rebuild({names[0]: sum(box.parameters[names[0]]) / 2})))
        average = (matrices[0] + matrices[1]) / 2
        if middle is None or not np.allclose(middle, average, rtol=1e-9, atol=1e-12):
            note = ("the Jacobian at the parameter's midpoint is not the average of the "
                    "vertex Jacobians: it is not affine in the parameter, so the vertices "
                    "do not bound the interval")
    cert = decay_rate(matrices)
    region = ", ".join(f"{n} in [{lo:g}, {hi:g}]" for n, (lo, hi) in evidence_region.items())
    evidence = _cert(
        method="common_quadratic", states=states, P=None if cert.P is None else cert.P.tolist(),
        region={k: list(v) for k, v in evidence_region.items()}, rate=cert.rate,
        status=cert.status, solve_time_s=cert.solve_time_s,
        margins={"vertices": float(len(matrices))},
        rechecked={"lmi": "every vertex in exact rationals"})
    metrics = {"rate": cert.rate, "vertices": len(matrices), "solve_time_s": cert.solve_time_s}
    if not cert.proved:
        return _result("polytope", Verdict.INCONCLUSIVE,
                       f"no common quadratic Lyapunov function for the {len(matrices)} vertex "
                       f"Jacobians ({region}): {cert.reason}", metrics, evidence)
    if note:
        return _result("polytope", Verdict.INCONCLUSIVE,
                       f"a common quadratic Lyapunov function of the {len(matrices)} vertex "
                       f"Jacobians exists (rate {cert.rate:.4g}), but {note}", metrics,
                       evidence)
    return _result("polytope", Verdict.PROVED,
                   f"common quadratic Lyapunov function V = x'Px for every Jacobian in the "
                   f"polytope spanned by the {len(matrices)} vertices ({region}), decay rate "
                   f"{cert.rate:.6g}, re-verified in exact arithmetic at every vertex",
                   metrics, evidence)


def _corners(intervals: Sequence[Sequence[float]]) -> list[tuple[float, ...]]:
    import itertools

    return list(itertools.product(*intervals)) if intervals else [()]


def _quadratic_P(cl: CertLoop) -> exact.RationalMatrix:
    return normalized_lyapunov(jacobian_at_center(cl), len(cl.states))


def _level_evidence(method: str, cl: CertLoop, cert: LevelCertificate,
                    region: dict[str, list[float]], bounds: dict[str, float],
                    epsilon: float) -> CertificateEvidence:
    return _cert(
        method=method, states=cl.names, V=_V(cert.P, cl), P=exact.to_float(cert.P).tolist(),
        center=[float(c) for c in cl.center],
        # outward for a bound, inward for a set of initial states
        level=None if cert.level is None else (
            exact.down(cert.level) if method == "region_of_attraction" else exact.up(cert.level)),
        region=region,
        margins={"epsilon": epsilon, **cert.margins}, bounds=bounds, status=cert.status,
        solve_time_s=cert.solve_time_s,
        rechecked={"identity": "SOS identity of every piece in exact rationals",
                   "programs": cert.programs_count, "programs_solved": cert.steps,
                   "program_pieces": cert.programs,
                   "variables": [v.name for v in cl.variables],
                   "multipliers": cert.multipliers},
        samples=_samples(cl, cert.P, cert.level))


def _samples(cl: CertLoop, P: exact.RationalMatrix, level: Fraction | None
             ) -> list[list[float]]:
    """V' of the nominal loop (w = 0) on a 9-point-per-axis grid of 1.5 times the box of
    V <= level, rows (x_1, ..., x_n, V'), for plots of loops with at most 3 states."""
    n = len(cl.states)
    if level is None or level <= 0 or n > 3:
        return []
    from nlverify.expr.compile import compile_vector

    rhs = compile_vector([as_expr(e).xreplace({w: 0 for w in cl.w}) for e in cl.rhs],
                         list(cl.states))
    p = exact.to_float(P)
    half = 1.5 * np.sqrt(float(level) * np.diag(np.linalg.inv(p)))
    axes = [np.linspace(-h, h, 9) for h in half]
    xi = np.array(np.meshgrid(*axes, indexing="ij")).reshape(n, -1).T
    with np.errstate(all="ignore"):
        f = np.asarray(rhs(*xi.T), dtype=float).reshape(n, -1).T
    vdot = 2 * np.einsum("ki,ij,kj->k", xi, p, f)
    centre = np.array([float(c) for c in cl.center])
    return [[*(row + centre), v] for row, v in zip(xi, vdot, strict=True) if np.isfinite(v)]


def _boxes_of(cl: CertLoop, P: exact.RationalMatrix, level: Fraction
              ) -> dict[str, list[float]]:
    """The bounding box of {V ≤ c}: x*_i ± sqrt(c (P⁻¹)_ii), rounded outward."""
    inverse = exact.inverse(P)
    out = {}
    for i, (name, c) in enumerate(zip(cl.names, cl.center, strict=True)):
        r = Fraction(exact.sqrt_up(level * inverse[i][i]))
        out[name] = [exact.down(c - r), exact.up(c + r)]
    return out


def _output_bound(system: System, cl: CertLoop, P: exact.RationalMatrix, level: Fraction
                  ) -> tuple[float, float] | None:
    """y's range over {V ≤ c} when y is linear in the states (exact, rounded outward)."""
    y = system.loop.signals.get("y")
    if not y:
        return None
    expr = exact_expr(as_expr(y[0]).xreplace({w: 0 for w in system.loop.w}))
    h = [sp.diff(expr, s) for s in cl.states]
    centre = {s: sp.Rational(c.numerator, c.denominator)
              for s, c in zip(cl.states, cl.center, strict=True)}
    y_star = expr.xreplace(centre)
    if any(not c.is_Rational for c in h) or not y_star.is_Rational:
        return None
    hq = [Fraction(int(c.p), int(c.q)) for c in h]
    ys = Fraction(int(y_star.p), int(y_star.q))
    inverse = exact.inverse(P)
    r = Fraction(exact.sqrt_up(level * exact.quadratic_form(inverse, hq)))
    return exact.down(ys - r), exact.up(ys + r)


def ultimate(system: System, cl: CertLoop, options: LyapunovOptions) -> CheckResult:
    """The ultimate bound of the loop under every admissible disturbance."""
    if options.degree > 2:
        return _polynomial_ultimate(system, cl, options)
    P = _quadratic_P(cl)
    cert = ultimate_bound(cl, P, epsilon=options.epsilon, max_level=options.max_level,
                          tolerance=options.tolerance)
    box = ", ".join(f"|{w.name}| <= {float(b):g}" for w, b in zip(cl.w, cl.w_bound, strict=True))
    box = box or "initial state (no free disturbance)"
    metrics: dict[str, float] = {"solve_time_s": cert.solve_time_s, "programs": cert.steps}
    if cert.level is None:
        evidence = _level_evidence("ultimate_bound", cl, cert, {}, {}, options.epsilon)
        return _result("ultimate_bound", Verdict.INCONCLUSIVE,
                       f"no certificate of ultimate boundedness with V = {evidence.V} for "
                       f"{box}: no level c <= {options.max_level:g} passes "
                       f"(V' <= -{options.epsilon:g} (V - c) outside V <= c; {cert.reason}). "
                       "This is no proof of instability: the montecarlo check searches for "
                       "the counterexample (constant disturbances at the box's vertices)",
                       metrics, evidence)
    region = _boxes_of(cl, P, cert.level)
    bounds: dict[str, float] = {}
    output = _output_bound(system, cl, P, cert.level)
    if output is not None:
        bounds = {"y_min": output[0], "y_max": output[1],
                  "sup_abs_y": max(abs(output[0]), abs(output[1]))}
    x0 = [c0 - c for c0, c in zip(cl.x0, cl.center, strict=True)]
    inside = exact.quadratic_form(P, x0) <= cert.level
    metrics.update({"level": exact.up(cert.level), **bounds})
    evidence = _level_evidence("ultimate_bound", cl, cert, region, bounds, options.epsilon)
    if cert.level == 0:
        summary = (f"V = {evidence.V}: V' <= -{options.epsilon:g} V for every {box}, so "
                   f"x* = {_point(cl)} attracts every trajectory exponentially whatever the "
                   f"disturbance, V(t) <= V(0) e^(-{options.epsilon:g} t) "
                   "(SOS identity re-verified exactly"
                   + (", on each vertex of the box where V' is concave in the disturbance)"
                      if any(p["variables"] != [v.name for v in cl.variables]
                             for p in cert.programs) else ")"))
    else:
        y_text = (f"; y in [{output[0]:.6g}, {output[1]:.6g}]" if output is not None else "")
        summary = (f"V = {evidence.V}: V' <= -{options.epsilon:g} (V - c) wherever "
                   f"V >= c = {float(cert.level):.6g}, for every {box}: every trajectory "
                   f"enters V <= c and stays{y_text} ultimately"
                   + (", and for all t from the spec's x(0), which lies inside"
                      if inside else "")
                   + " (SOS identity re-verified exactly)")
    return _result("ultimate_bound", Verdict.PROVED, summary, metrics, evidence)


def _centred_output(system: System, cl: CertLoop) -> tuple[Poly, Fraction] | None:
    """h = y − y* over ξ and y* = y(x*), when y is polynomial in the states."""
    y = system.loop.signals.get("y")
    if not y:
        return None
    expr = exact_expr(as_expr(y[0]).xreplace({w: 0 for w in system.loop.w}))
    if not is_polynomial(expr, cl.states):
        return None
    shift = {s: s + sp.Rational(c.numerator, c.denominator)
             for s, c in zip(cl.states, cl.center, strict=True)}
    h = to_poly(expr.xreplace(shift), cl.states)
    y_star = h.pop((0,) * len(cl.states), Fraction(0))
    return h, y_star


def _polynomial_ultimate(system: System, cl: CertLoop, options: LyapunovOptions
                         ) -> CheckResult:
    """The ultimate bound with a polynomial V of the chosen degree, searched by SOS."""
    output = _centred_output(system, cl)
    ns = len(cl.states)
    if output is not None:
        size, measured = multiply(output[0], output[0]), "|y - y*|"
    else:
        size = combine(*[(Fraction(1), multiply(variable(i, ns), variable(i, ns)))
                         for i in range(ns)])
        measured = "|x - x*|"
    cert = polynomial_bound(cl, size, options.degree, options.tolerance)
    box = ", ".join(f"|{w.name}| <= {float(b):g}" for w, b in zip(cl.w, cl.w_bound, strict=True))
    box = box or "initial state (no free disturbance)"
    metrics: dict[str, float] = {"solve_time_s": cert.solve_time_s, "programs": cert.steps}
    V_text = "" if cert.V is None else _polynomial_text(cert.V, cl)
    evidence = _cert(
        method="ultimate_bound", states=cl.names, V=V_text, center=[float(c) for c in cl.center],
        level=None if cert.V is None else 1.0, status=cert.status,
        solve_time_s=cert.solve_time_s,
        margins={"sos_margin": cert.margin, "degree": float(options.degree),
                 **({} if cert.epsilon is None else {"epsilon": float(cert.epsilon)}),
                 **({} if cert.s is None else {"s": exact.down(cert.s)})},
        rechecked={"identity": "V >= s h^2 and the SOS identity of every piece in exact "
                               "rationals (V rounded, Gram matrices projected)",
                   "programs_solved": cert.steps, "program_pieces": cert.programs,
                   "variables": [v.name for v in cl.variables],
                   "V_coefficients": {",".join(map(str, m)): float(c)
                                      for m, c in (cert.V or {}).items()},
                   "multipliers": cert.multipliers})
    if cert.V is None or cert.s is None or cert.epsilon is None:
        return _result("ultimate_bound", Verdict.INCONCLUSIVE,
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
    start = [c0 - c for c0, c in zip(cl.x0, cl.center, strict=True)]
    inside = sum((c * _monomial_at(m, start) for m, c in cert.V.items()), Fraction(0)) <= 1
    return _result("ultimate_bound", Verdict.PROVED,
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


def _polynomial_text(V: Poly, cl: CertLoop) -> str:
    """V as text in the loop's own coordinates, 6 digits."""
    shifted = [sp.Symbol(n) - sp.Float(float(c), 8) if c else sp.Symbol(n)
               for n, c in zip(cl.names, cl.center, strict=True)]
    expr = sum((sp.Float(float(c), 8) * sp.Mul(*[x ** k for x, k in zip(shifted, m, strict=True)])
                for m, c in V.items()), sp.Integer(0))
    return str(sp.expand(expr).evalf(6))


def attraction(cl: CertLoop, options: LyapunovOptions) -> CheckResult:
    """The largest certified sublevel set inside the region of attraction of x*."""
    P = _quadratic_P(cl)
    cert = region_of_attraction(cl, P, epsilon=options.epsilon,
                                max_level=options.max_level, tolerance=options.tolerance)
    metrics: dict[str, float] = {"solve_time_s": cert.solve_time_s, "programs": cert.steps}
    if cert.level is None:
        evidence = _level_evidence("region_of_attraction", cl, cert, {}, {}, options.epsilon)
        return _result("region_of_attraction", Verdict.INCONCLUSIVE,
                       f"no sublevel set of V = {evidence.V} is certified inside the region "
                       f"of attraction ({cert.reason})", metrics, evidence)
    # The certified initial states along each axis through the spec's x(0): inner bounds.
    region: dict[str, list[float]] = {}
    x0 = [c0 - c for c0, c in zip(cl.x0, cl.center, strict=True)]
    k = exact.quadratic_form(P, x0)
    for i, name in enumerate(cl.names):
        a = P[i][i]
        b = sum((P[i][j] * x0[j] for j in range(len(x0))), Fraction(0))
        disc = b * b - a * (k - cert.level)
        if disc < 0:
            continue
        root = Fraction(exact.sqrt_down(disc))
        lo, hi = (-b - root) / a, (-b + root) / a
        region[name] = [exact.up(cl.x0[i] + lo), exact.down(cl.x0[i] + hi)]
    metrics["level"] = exact.down(cert.level)
    evidence = _level_evidence("region_of_attraction", cl, cert, region, {}, options.epsilon)
    along = "; ".join(f"{n}(0) in [{lo:.6g}, {hi:.6g}]" for n, (lo, hi) in region.items())
    generated = [cl.names[i] for i in cl.generated]
    for name in generated:
        if name in region:
            metrics[f"{name}0_max"] = region[name][1]
            metrics[f"{name}0_min"] = region[name][0]
    return _result("region_of_attraction", Verdict.PROVED,
                   f"V = {evidence.V}: V' < 0 on V <= c = {float(cert.level):.6g} but at x* "
                   f"(w = 0), so that set lies in the region of attraction of x* = "
                   f"{_point(cl)}; with the other states at the spec's x(0): {along} "
                   "(SOS identity re-verified exactly)", metrics, evidence)


def incremental(cl: CertLoop, options: LyapunovOptions) -> CheckResult:
    """The contraction certificate on the region (default: x* ± radius)."""
    region = {n: tuple(options.region.get(n, (float(c) - options.radius,
                                              float(c) + options.radius)))
              for n, c in zip(cl.names, cl.center, strict=True)}
    found = contraction(cl, region)  # type: ignore[arg-type]
    cert = found.certificate
    evidence = _cert(
        method="contraction", states=cl.names,
        P=None if cert is None or cert.P is None else cert.P.tolist(),
        region=found.region, rate=None if cert is None else cert.rate,
        margins={"vertices": float(found.vertices)},
        bounds={"incremental_gain": found.gain, "overshoot": found.overshoot},
        status="" if cert is None else cert.status,
        solve_time_s=0.0 if cert is None else cert.solve_time_s,
        rechecked={"slopes": {k: v for k, v in found.slopes.items()},
                   "lmi": "every vertex of the interval Jacobian in exact rationals"})
    area = ", ".join(f"{n} in [{lo:g}, {hi:g}]" for n, (lo, hi) in found.region.items())
    if cert is None or not cert.proved:
        return _result("contraction", Verdict.INCONCLUSIVE,
                       f"no contraction metric on {area}: {found.reason}",
                       {"vertices": found.vertices}, evidence)
    gain = (f"; incremental gain |dx| <= {found.gain:.4g} sup|dw| ultimately"
            if np.isfinite(found.gain) else "")
    return _result("contraction", Verdict.PROVED,
                   f"contracting with rate {cert.rate:.6g} in the metric P for trajectories in "
                   f"{area} (slopes bounded by interval arithmetic, {found.vertices} vertex "
                   f"LMIs re-verified exactly): |dx(t)| <= {found.overshoot:.4g} e^(-"
                   f"{cert.rate:.4g} t) |dx(0)|{gain}",
                   {"rate": cert.rate, "incremental_gain": found.gain,
                    "overshoot": found.overshoot, "vertices": found.vertices,
                    "solve_time_s": cert.solve_time_s}, evidence)
