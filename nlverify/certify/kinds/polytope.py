"""The polytope certificate: a common quadratic Lyapunov function of a box of Jacobians.

The box: ranges of states (absolute values; the other states sit at the equilibrium x*)
and of the spec's parameters; the disturbances are 0. ``proved`` means that
JᵀP + PJ ⪯ −2αP, re-verified in exact rationals, holds for every Jacobian J(x, p) with
(x, p) in the box, by one of two arguments:

- the Jacobian is multi-affine in the box's variables, shown symbolically (smooth, and
  every second derivative with respect to one variable identically zero): then
  vᵀ(JᵀP + PJ + 2αP)v is multi-affine too and takes its largest value over the box at a
  vertex, so the LMI at the vertices' Jacobians bounds the box;
- otherwise each entry of J is enclosed over the box, and over sub-boxes of it, with arb
  ball arithmetic (a derivative through a kink as the hull of the pieces', a jump on the
  box refused), and the LMI holds at every vertex of every sub-box's interval matrix
  (:func:`nlverify.certify.contraction.box_rate`).

The parameters enter symbolically: the spec's System is rebuilt with them as symbols
(``rebuild.symbolic``). Where a state is not in the box, x* must be an equilibrium for
every parameter value in the box (shown exactly), or the Jacobian at x* says nothing of
the loop there. No ``falsified``: where nothing is proved the result is ``inconclusive``
with the reason.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Mapping, Sequence
from fractions import Fraction

import numpy as np
import sympy as sp

from nlverify.certify.contraction import MAX_MATRICES, box_rate, entry_name, jump_on, written
from nlverify.certify.kinds.common import certificate, result
from nlverify.certify.linear import decay_rate
from nlverify.certify.loop import CertLoop, certification_loop
from nlverify.certify.options import LyapunovOptions
from nlverify.certify.polynomial import exact_expr
from nlverify.expr.compile import as_expr
from nlverify.expr.functions import is_smooth, kinks
from nlverify.model.system import System
from nlverify.verdicts import CheckResult, Verdict

_SIMPLIFY_OPS = 400  # sp.simplify is tried on second derivatives up to this size


def polytope(system: System, options: LyapunovOptions,
             rebuild: Callable[[Mapping[str, float]], System] | None) -> CheckResult:
    """A common quadratic Lyapunov function for every Jacobian in the box (see above).

    ``rebuild(values)`` is the spec's System with parameter values; its ``symbolic(names)``
    (:class:`nlverify.units.Rebuild`) the System with those parameters as symbols.
    """
    assert options.polytope is not None
    box = options.polytope
    states = [s.name for s in system.loop.states]
    shown = {**box.states, **box.parameters}
    region = ", ".join(f"{n} in [{lo:g}, {hi:g}]" for n, (lo, hi) in shown.items())

    def inconclusive(why: str) -> CheckResult:
        return result("polytope", Verdict.INCONCLUSIVE, why, {},
                      certificate(method="common_quadratic", states=states,
                                  region={k: list(v) for k, v in shown.items()}))

    unknown = [n for n in box.states if n not in states]
    if unknown:
        return inconclusive(f"polytope.states: no state {unknown[0]} (states: "
                            f"{', '.join(states)})")
    names = list(box.parameters)
    symbolic = getattr(rebuild, "symbolic", None)
    if names and (rebuild is None or symbolic is None):
        return inconclusive("a parameter polytope needs the spec to rebuild the loop with "
                            "the parameters as symbols")
    middle = {n: (lo + hi) / 2 for n, (lo, hi) in box.parameters.items()}
    cert_loop = certification_loop(rebuild(middle) if names and rebuild is not None else system)
    loop = symbolic(names) if names and symbolic is not None else system
    rhs = _centred_rhs(loop, cert_loop)
    symbols = {s.name: s for e in rhs for s in e.free_symbols}
    variables: dict[sp.Symbol, tuple[Fraction, Fraction]] = {}
    for s, c in zip(cert_loop.states, cert_loop.center, strict=True):
        if s.name in box.states:
            lo, hi = box.states[s.name]
            variables[s] = (written(lo) - c, written(hi) - c)
    for n, (lo, hi) in box.parameters.items():
        if n in symbols:  # a parameter the loop does not read leaves J as it is
            variables[symbols[n]] = (written(lo), written(hi))
    fixed = [s for s in cert_loop.states if s.name not in box.states]
    if fixed:
        moving = _moving_equilibrium(rhs, cert_loop, bool(names))
        if moving:
            return inconclusive(moving)
    whole = {**variables, **{s: (Fraction(0), Fraction(0)) for s in fixed}}
    jump = jump_on(rhs, whole)
    if jump:
        return inconclusive(f"no certificate on the box ({region}): {jump}")
    J = sp.Matrix(rhs).jacobian(sp.Matrix(cert_loop.states))
    why_not = _not_multi_affine(J, fixed, list(variables), cert_loop.names)
    if not why_not:
        return _at_vertices(J.xreplace({s: sp.S.Zero for s in fixed}), variables, cert_loop, states,
                            region, shown)
    found = box_rate(J, whole, cert_loop.names, options.max_boxes)
    cert = found.certificate
    evidence = certificate(
        method="common_quadratic", states=states,
        P=None if cert is None or cert.P is None else cert.P.tolist(),
        region={k: list(v) for k, v in shown.items()},
        rate=None if cert is None else cert.rate,
        status="" if cert is None else cert.status,
        solve_time_s=0.0 if cert is None else cert.solve_time_s,
        margins={"vertices": float(found.vertices), "boxes": float(found.boxes)},
        rechecked={"slopes": {entry_name(cert_loop.names, i, j): list(r)
                              for (i, j), r in found.slopes.items()},
                   "enclosure": "each Jacobian entry over every sub-box, arb ball "
                                "arithmetic (derivatives through kinks as the hull of the "
                                "pieces')",
                   "lmi": "every vertex of the sub-boxes' interval Jacobians in exact "
                          "rationals"})
    metrics = {"vertices": found.vertices, "boxes": found.boxes}
    if cert is None or not found.proved:
        return result("polytope", Verdict.INCONCLUSIVE,
                      f"no common quadratic Lyapunov function shown for the Jacobians on "
                      f"the box ({region}); they were enclosed, not taken at the vertices, "
                      f"since {why_not}: {found.reason}", metrics, evidence)
    return result("polytope", Verdict.PROVED,
                  f"common quadratic Lyapunov function V = x'Px for every Jacobian on the "
                  f"box ({region}), decay rate {cert.rate:.6g}: the Jacobian is not "
                  f"multi-affine there ({why_not}), so each entry was enclosed by arb ball "
                  f"arithmetic over {found.boxes} sub-box{'es' if found.boxes > 1 else ''}"
                  f", and the LMI re-verified in exact arithmetic at all {found.vertices} "
                  "vertex matrices of their interval matrices",
                  {**metrics, "rate": cert.rate, "solve_time_s": cert.solve_time_s},
                  evidence)


def _centred_rhs(loop: System, cert_loop: CertLoop) -> list[sp.Expr]:
    """The loop's right-hand side with the disturbances at 0, in ξ = x − x* (x* of the
    loop at the box's centre), exact rationals for its floats."""
    zero = {w: sp.Integer(0) for w in loop.loop.w}
    shift = {s: s + sp.Rational(c.numerator, c.denominator)
             for s, c in zip(cert_loop.states, cert_loop.center, strict=True) if c != 0}
    return [exact_expr(as_expr(e).xreplace(zero)).xreplace(shift) for e in loop.loop.rhs]


def _vanishes(e: sp.Expr) -> bool:
    """True only when e is shown identically zero (expansion, then simplification)."""
    if e == 0 or sp.expand(e) == 0:
        return True
    return sp.count_ops(e) <= _SIMPLIFY_OPS and sp.simplify(e) == 0


def _moving_equilibrium(rhs: Sequence[sp.Expr], cert_loop: CertLoop, parameters: bool) -> str:
    """Why x* is not the equilibrium of every loop of the box (the states outside the
    box stay there), or ""."""
    if not cert_loop.equilibrium:
        return ("x* is an equilibrium only to the root finder's tolerance, not exactly, so "
                "the Jacobian there is not shown to be the loop's at its equilibrium; give "
                "every state a range in polytope.states")
    if not parameters:
        return ""
    at = {s: sp.Integer(0) for s in cert_loop.states}
    for name, e in zip(cert_loop.names, rhs, strict=True):
        residual = e.xreplace(at)
        if not _vanishes(residual):
            point = ", ".join(f"{n} = {float(c):.6g}" for n, c in
                              zip(cert_loop.names, cert_loop.center, strict=True))
            return (f"the equilibrium moves with the parameters: at x* = ({point}), the "
                    f"equilibrium at the box's centre, {name}' = {_short(residual)}, not 0 "
                    "for every parameter in the box; give the states that move a range in "
                    "polytope.states")
    return ""


def _not_multi_affine(J: sp.Matrix, fixed: Sequence[sp.Symbol],
                      variables: Sequence[sp.Symbol], names: Sequence[str]) -> str:
    """Why J is not shown multi-affine in the variables, or "" when it is."""
    kinked = sorted({k for e in J for k in kinks(e)}, key=sp.default_sort_key)
    if kinked:
        return f"it has a kink, {_short(kinked[0])} (nlverify.expr.functions)"
    at = {s: sp.Integer(0) for s in fixed}
    n = J.rows
    for i, j in itertools.product(range(n), repeat=2):
        entry = J[i, j].xreplace(at)
        for v in variables:
            if entry.has(v):
                second = sp.diff(entry, v, 2)
                if not _vanishes(second):
                    return (f"the second derivative of {entry_name(names, i, j)} = "
                            f"{_short(entry)} in {v} is not identically 0")
    return ""


def _short(e: object, limit: int = 80) -> str:
    text = str(e)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _at_vertices(J: sp.Matrix, variables: Mapping[sp.Symbol, tuple[Fraction, Fraction]],
                 cert_loop: CertLoop, states: list[str], region: str,
                 shown: Mapping[str, Sequence[float]]) -> CheckResult:
    """The LMI at the Jacobians of the box's vertices (J multi-affine in the variables)."""
    evidence_region = {k: list(v) for k, v in shown.items()}
    if 2 ** len(variables) > MAX_MATRICES:
        return result("polytope", Verdict.INCONCLUSIVE,
                      f"the box has {2 ** len(variables)} vertices; at most {MAX_MATRICES} "
                      "go into one LMI", {},
                      certificate(method="common_quadratic", states=states,
                                  region=evidence_region))
    assert is_smooth(J)
    matrices = []
    for corner in itertools.product(*variables.values()):
        point = {v: sp.Rational(c.numerator, c.denominator)
                 for v, c in zip(variables, corner, strict=True)}
        try:
            matrix = np.array(J.xreplace(point).evalf(), dtype=float)
        except TypeError:
            matrix = np.full(J.shape, np.nan)
        if not np.isfinite(matrix).all():
            return result("polytope", Verdict.INCONCLUSIVE,
                          f"the Jacobian is not finite at the vertex {point} of the box "
                          f"({region})", {},
                          certificate(method="common_quadratic", states=states,
                                      region=evidence_region))
        matrices.append(matrix)
    cert = decay_rate(matrices)
    evidence = certificate(
        method="common_quadratic", states=states, P=None if cert.P is None else cert.P.tolist(),
        region=evidence_region, rate=cert.rate, status=cert.status,
        solve_time_s=cert.solve_time_s,
        margins={"vertices": float(len(matrices)), "boxes": 1.0},
        rechecked={"multi_affine": "every second derivative of the Jacobian in each of "
                                   f"{', '.join(map(str, variables)) or 'no variable'} "
                                   "identically 0 (sympy)",
                   "lmi": "every vertex in exact rationals"})
    metrics = {"rate": cert.rate, "vertices": len(matrices), "boxes": 1,
               "solve_time_s": cert.solve_time_s}
    if not cert.proved:
        return result("polytope", Verdict.INCONCLUSIVE,
                      f"no common quadratic Lyapunov function for the {len(matrices)} vertex "
                      f"Jacobians ({region}): {cert.reason}", metrics, evidence)
    return result("polytope", Verdict.PROVED,
                  f"common quadratic Lyapunov function V = x'Px for every Jacobian in the "
                  f"polytope spanned by the {len(matrices)} vertices ({region}; the Jacobian "
                  f"is multi-affine in the box's variables, shown symbolically), decay rate "
                  f"{cert.rate:.6g}, re-verified in exact arithmetic at every vertex",
                  metrics, evidence)
