"""The polytope certificate: a common quadratic Lyapunov function of a box of Jacobians.

``proved`` only when the certificate passed the exact re-verification, ``falsified``
only with an instability proof, otherwise ``inconclusive`` with the reason.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np
import sympy as sp

from nlverify.certify.kinds.common import certificate, result
from nlverify.certify.linear import decay_rate
from nlverify.certify.loop import certification_loop, jacobian_at_center
from nlverify.certify.options import LyapunovOptions
from nlverify.model.system import System
from nlverify.verdicts import CheckResult, Verdict


def polytope(system: System, options: LyapunovOptions,
             rebuild: Callable[[Mapping[str, float]], System] | None) -> CheckResult:
    """A common quadratic Lyapunov function for the Jacobians at the box's vertices."""
    assert options.polytope is not None
    box = options.polytope
    states = [s.name for s in system.loop.states]
    evidence_region = {**box.states, **box.parameters}
    if box.parameters and rebuild is None:
        return result("polytope", Verdict.INCONCLUSIVE,
                       "a parameter polytope needs the spec to rebuild the loop", {},
                       certificate(method="common_quadratic", states=states))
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
            return result("polytope", Verdict.INCONCLUSIVE,
                           f"polytope.states: no state {unknown[0]} (states: "
                           f"{', '.join(symbols)})", {},
                           certificate(method="common_quadratic", states=states))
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
    evidence = certificate(
        method="common_quadratic", states=states, P=None if cert.P is None else cert.P.tolist(),
        region={k: list(v) for k, v in evidence_region.items()}, rate=cert.rate,
        status=cert.status, solve_time_s=cert.solve_time_s,
        margins={"vertices": float(len(matrices))},
        rechecked={"lmi": "every vertex in exact rationals"})
    metrics = {"rate": cert.rate, "vertices": len(matrices), "solve_time_s": cert.solve_time_s}
    if not cert.proved:
        return result("polytope", Verdict.INCONCLUSIVE,
                       f"no common quadratic Lyapunov function for the {len(matrices)} vertex "
                       f"Jacobians ({region}): {cert.reason}", metrics, evidence)
    if note:
        return result("polytope", Verdict.INCONCLUSIVE,
                       f"a common quadratic Lyapunov function of the {len(matrices)} vertex "
                       f"Jacobians exists (rate {cert.rate:.4g}), but {note}", metrics,
                       evidence)
    return result("polytope", Verdict.PROVED,
                   f"common quadratic Lyapunov function V = x'Px for every Jacobian in the "
                   f"polytope spanned by the {len(matrices)} vertices ({region}), decay rate "
                   f"{cert.rate:.6g}, re-verified in exact arithmetic at every vertex",
                   metrics, evidence)


def _corners(intervals: Sequence[Sequence[float]]) -> list[tuple[float, ...]]:
    import itertools

    return list(itertools.product(*intervals)) if intervals else [()]
