"""The linearization certificate of a sampled loop: Lyapunov's indirect method for maps.

The continuous loop's equilibrium z* is a fixed point of the sampled loop's one-step map
S (:mod:`nlverify.certify.sampled`), whose Jacobian is enclosed in arb balls. ``proved``:
V = ξᵀPξ with AᵀPA ⪯ ρ²P, ρ < 1, re-verified in exact rationals for every matrix of the
enclosure (:mod:`nlverify.certify.discrete`); ``falsified``: at an exact fixed point, a P
with AᵀPA − P ≻ 0 for the whole enclosure that is positive somewhere (Chetaev: an
eigenvalue outside the unit circle); otherwise ``inconclusive`` with the reason.
"""

from __future__ import annotations

import math

import numpy as np

from nlverify.certify import discrete
from nlverify.certify.kinds.common import certificate, point_text, quadratic_text, result
from nlverify.certify.kinds.linearization import local_pieces
from nlverify.certify.loop import CertLoop
from nlverify.certify.sampled import SampledJacobian, sampled_jacobian
from nlverify.model.system import System
from nlverify.verdicts import CheckResult, Verdict

TARGET = "linearization"


def sampled_linearization(system: System, cert_loop: CertLoop) -> CheckResult:
    """Lyapunov's indirect method at the sampled loop's fixed point z* (w = 0)."""
    if not cert_loop.found:
        return _undecided(cert_loop, "no linearization of the sampled loop: no equilibrium "
                                     "found")
    if cert_loop.switching:
        local = local_pieces(cert_loop)
        if not local.known or len(local.pieces) != 1:
            return _undecided(cert_loop, f"x* = {point_text(cert_loop)} lies on a kink "
                                         f"({local.reason or 'several pieces active'}): the "
                                         "sampled linearization needs the loop smooth at x*")
    jac = sampled_jacobian(system, cert_loop)
    if jac.mid is None or jac.radius is None:
        return _undecided(cert_loop, f"no linearization of the sampled loop ({jac.label}): "
                                     f"{jac.reason}")
    return _decide(cert_loop, jac, jac.mid, jac.radius)


def _undecided(cert_loop: CertLoop, why: str) -> CheckResult:
    return result(TARGET, Verdict.INCONCLUSIVE, why, {},
                  certificate(method="sampled_lmi", states=cert_loop.names))


def _decide(cert_loop: CertLoop, jac: SampledJacobian, mid: np.ndarray,
            radius: list[list]) -> CheckResult:
    where = point_text(cert_loop)
    fixed = ("an exact equilibrium, so an exact fixed point of the one-step map"
             if jac.exact_fixed_point else "a numerical equilibrium")
    spectral = float(np.max(np.abs(np.linalg.eigvals(mid))))
    widest = float(max((max(row, default=0) for row in radius), default=0))
    metrics: dict[str, float] = {"spectral_radius": spectral, "rate_hz": jac.rate_hz,
                                 "enclosure_radius": widest}
    head = f"the sampled loop ({jac.label}) at z* = {where} ({fixed}, w = 0)"
    unstable = discrete.instability(mid, radius)
    if unstable is not None and jac.exact_fixed_point:
        return result(TARGET, Verdict.FALSIFIED,
                      f"unstable: {head}: the one-step map's Jacobian has spectral radius "
                      f"{spectral:.6g} > 1; V = z'Pz with A'PA - P > 0 for every matrix of "
                      f"its arb enclosure and V > 0 along ({_vector(unstable)}), re-verified "
                      f"in exact arithmetic: orbits leave z* from arbitrarily close "
                      f"(Chetaev's theorem for maps)", metrics,
                      certificate(method="sampled_instability", states=list(jac.names),
                                  center=[float(c) for c in cert_loop.center],
                                  margins={"spectral_radius": spectral},
                                  rechecked={"instability": "A'PA - P - delta I > 0 and "
                                             "z'Pz > 0 in exact rationals, delta bounding "
                                             "the enclosure's radius"}))
    equation = discrete.lyapunov_equation(mid, radius)
    lmi = discrete.decay_rate(mid, radius) if spectral < 1 else equation
    best = min((c for c in (lmi, equation) if c.proved), key=lambda c: c.rho, default=None)
    solve_time = lmi.solve_time_s + (equation.solve_time_s if lmi is not equation else 0.0)
    metrics.update(lyapunov_equation_rho=equation.rho, rho=lmi.rho, solve_time_s=solve_time)
    if best is None or best.P is None:
        why = ("the spectral radius is not below 1, and no instability proof holds (an "
               "eigenvalue on or near the unit circle, or beyond the enclosure's margin)"
               if spectral >= 1 else
               (lmi.reason or equation.reason or "no P was verified"))
        if unstable is not None:
            why = ("unstable at a numerical equilibrium only (not a proof: the fixed point "
                   "is not exact)")
        return result(TARGET, Verdict.INCONCLUSIVE,
                      f"no verified quadratic Lyapunov function for {head}: {why} "
                      f"(spectral radius {spectral:.6g})", metrics,
                      certificate(method="sampled_lmi", states=list(jac.names),
                                  margins={"spectral_radius": spectral}, status=lmi.status))
    per_second = -math.log(best.rho) * jac.rate_hz
    scope = ("globally: the sampled loop is linear" if jac.linear
             else "locally (Lyapunov's indirect method for maps)")
    metrics.update(rate=per_second)
    same = list(jac.names) == cert_loop.names
    evidence = certificate(
        method="sampled_lmi", states=list(jac.names),
        V=quadratic_text(best.P, cert_loop) if same else "", P=best.P.tolist(),
        center=[float(c) for c in cert_loop.center], rate=per_second, status=lmi.status,
        solve_time_s=solve_time,
        margins={"spectral_radius": spectral, "rho": best.rho,
                 "lyapunov_equation_rho": equation.rho, "enclosure_radius": widest,
                 # near 1 at a high rate: the gaps are what a table can show
                 "spectral_gap": 1 - spectral, "contraction_gap": 1 - best.rho},
        rechecked={"P_positive_definite": "exact rational elimination",
                   "contraction": "rho^2 P - A_m'PA_m - delta I >= 0 in exact rationals, "
                                  "delta bounding every matrix of the enclosure",
                   "A": "arb enclosure of the one-step map's Jacobian (ZOH plant by "
                        "arb's matrix exponential, the controller's discretization)"})
    return result(TARGET, Verdict.PROVED,
                  f"{head} is exponentially stable, {scope}: V = z'Pz decreases by "
                  f"A'PA <= rho^2 P with rho = {best.rho:.8g} per period (decay rate "
                  f"{per_second:.6g}/s; the spectral radius is {spectral:.8g}), for every "
                  f"matrix of the Jacobian's arb enclosure, re-verified in exact arithmetic",
                  metrics, evidence)


def _vector(z: np.ndarray) -> str:
    return ", ".join(f"{v:.4g}" for v in z / np.max(np.abs(z)))
