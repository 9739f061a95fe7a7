"""The linearization certificate: Lyapunov's indirect method at the nominal equilibrium.

``proved`` only when the certificate passed the exact re-verification, ``falsified``
only with an instability proof, otherwise ``inconclusive`` with the reason.
"""

from __future__ import annotations

import numpy as np
import sympy as sp

from nlverify.certify.kinds.common import certificate, point_text, quadratic_text, result
from nlverify.certify.linear import decay_rate, lyapunov_equation
from nlverify.certify.loop import CertLoop, jacobian_at_center
from nlverify.verdicts import CheckResult, Verdict


def linearization(cl: CertLoop) -> CheckResult:
    """Lyapunov's indirect method at x* for w = 0: Lyapunov equation and decay-rate LMI."""
    states = cl.names
    A = jacobian_at_center(cl)
    method = "lmi"
    if A is None or not np.isfinite(A).all():
        return result("linearization", Verdict.INCONCLUSIVE,
                       "no linearization: no equilibrium found, or the loop is not "
                       "differentiable there", {}, certificate(method=method, states=states))
    eig = np.linalg.eigvals(A)
    abscissa = float(np.max(eig.real))
    where = point_text(cl)
    exactness = "an exact equilibrium" if cl.equilibrium else "a numerical equilibrium"
    if abscissa > 1e-9 * max(1.0, float(np.max(np.abs(eig)))):
        worst = eig[int(np.argmax(eig.real))]
        return result("linearization", Verdict.FALSIFIED,
                       f"unstable: the Jacobian at x* = {where} ({exactness}, w = 0) has the "
                       f"eigenvalue {worst.real:.6g}{worst.imag:+.6g}j in the right half-plane",
                       {"spectral_abscissa": abscissa},
                       certificate(method=method, states=states,
                                           center=[float(c) for c in cl.center],
                                           margins={"spectral_abscissa": abscissa}))
    equation = lyapunov_equation(A)
    lmi = decay_rate([A])
    linear = not any(e.free_symbols & set(cl.variables)
                     for e in sp.Matrix(cl.rhs).jacobian(sp.Matrix(cl.variables)))
    scope = ("globally: the loop is linear" if linear else
             "locally (Lyapunov's indirect method)")
    evidence = certificate(
        method=method, states=states, V=quadratic_text(lmi.P, cl) if lmi.P is not None else "",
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
        return result("linearization", Verdict.INCONCLUSIVE,
                       f"no verified quadratic Lyapunov function at x* = {where}: "
                       f"{lmi.reason or equation.reason or 'the LMI was not verified'} "
                       f"(spectral abscissa {abscissa:.4g}, solver status {lmi.status})",
                       metrics, evidence)
    return result("linearization", Verdict.PROVED,
                   f"x* = {where} is exponentially stable for w = 0, {scope}: "
                   f"A'P + PA + I = 0 gives P > 0 (rate {equation.rate:.4g}); the LMI "
                   f"certifies the decay rate {lmi.rate:.6g} (the spectral abscissa is "
                   f"{abscissa:.6g}), re-verified in exact arithmetic", metrics, evidence)
