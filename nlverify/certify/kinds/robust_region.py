"""The robust-region certificate: a shell c_in ≤ V ≤ c_out on which V decreases for every
admissible disturbance, for loops that are only locally stable.

``proved`` only when the certificate passed the exact re-verification, ``falsified``
only with an instability proof, otherwise ``inconclusive`` with the reason.
"""

from __future__ import annotations

import numpy as np
import sympy as sp

from nlverify.certify import exact, robust
from nlverify.certify.bounded import normalized_lyapunov
from nlverify.certify.kinds.common import box_text, result
from nlverify.certify.kinds.levels import bounding_box, level_evidence, output_bound, quadratic_P
from nlverify.certify.kinds.linearization import local_pieces
from nlverify.certify.linear import decay_rate
from nlverify.certify.loop import CertLoop
from nlverify.certify.options import LyapunovOptions
from nlverify.certify.pieces import jacobian_at
from nlverify.model.system import System
from nlverify.verdicts import CheckResult, Verdict


def robust_region(system: System, cert_loop: CertLoop, options: LyapunovOptions
                  ) -> CheckResult:
    """The largest certified robustly invariant {V ≤ c_out} and the smallest {V ≤ c_in}
    that every trajectory from it enters."""
    P = shell_P(cert_loop)
    cert = robust.robust_levels(cert_loop, P, epsilon=options.epsilon,
                                max_level=options.max_level, tolerance=options.tolerance)
    outer, c_in = cert.outer, cert.inner
    box = box_text(cert_loop)
    metrics: dict[str, float] = {"solve_time_s": outer.solve_time_s, "programs": outer.steps}
    if outer.level is None or c_in is None:
        evidence = level_evidence("robust_region", cert_loop, outer, {}, {}, options.epsilon)
        return result("robust_region", Verdict.INCONCLUSIVE,
                       f"no robust region with V = {evidence.V} for {box}: no shell "
                       f"c_in <= V <= c_out with V' <= -{options.epsilon:g} V passes "
                       f"({outer.reason}). This is no proof of instability: the "
                       "montecarlo check searches for the counterexample", metrics, evidence)
    c_out = outer.level
    sets = {"out": bounding_box(cert_loop, P, c_out), "in": bounding_box(cert_loop, P, c_in)}
    bounds: dict[str, float] = {"level_in": exact.up(c_in)}
    for which, region in sets.items():
        for name, (lo, hi) in region.items():
            bounds[f"{name}_{which}_min"], bounds[f"{name}_{which}_max"] = lo, hi
    outputs = {which: output_bound(system, cert_loop, P, level)
               for which, level in (("out", c_out), ("in", c_in))}
    for which, y in outputs.items():
        if y is not None:
            bounds[f"y_{which}_min"], bounds[f"y_{which}_max"] = y
    metrics.update({"level_out": exact.down(c_out), **bounds})
    evidence = level_evidence("robust_region", cert_loop, outer, sets["out"], bounds,
                              options.epsilon)
    quadratic = (" (V quadratic: the degree option is the ultimate bound's)"
                 if options.degree > 2 else "")
    return result(
        "robust_region", Verdict.PROVED,
        f"V = {evidence.V}{quadratic}: V' <= -{options.epsilon:g} V wherever "
        f"{float(c_in):.6g} <= V <= {float(c_out):.6g}, for every {box}: V <= c_out "
        f"({_text(sets['out'], outputs['out'])}) is invariant, and every trajectory "
        f"starting in it enters V <= c_in ({_text(sets['in'], outputs['in'])}) and stays "
        f"(SOS identity re-verified exactly)", metrics, evidence)


def shell_P(cert_loop: CertLoop) -> exact.RationalMatrix:
    """P of V = ξᵀPξ (λ_max(P) = 1): the Lyapunov equation's of the Jacobian at x*, and at
    a kink one P for the Jacobians of every piece active there (the decay-rate LMI), so
    that V decreases near x* on every side. Any P gives a sound certificate; this one gives
    a shell where the linearization holds."""
    if not (cert_loop.switching and cert_loop.found):
        return quadratic_P(cert_loop)
    local = local_pieces(cert_loop)
    if not local.known:
        return quadratic_P(cert_loop)
    origin = {s: sp.Integer(0) for s in cert_loop.states}
    matrices = [np.array(jacobian_at(piece, cert_loop.states, origin).evalf(), dtype=float)
                for piece in local.pieces]
    n = len(cert_loop.states)
    if len(matrices) == 1:
        return normalized_lyapunov(matrices[0], n)
    lmi = decay_rate(matrices)
    if lmi.P is None or not lmi.proved:
        return quadratic_P(cert_loop)
    return exact.rational_matrix(lmi.P / np.max(np.linalg.eigvalsh(lmi.P)), symmetric=True)


def _text(region: dict[str, list[float]], y: tuple[float, float] | None) -> str:
    """'x1 in [-0.9, 0.9], x2 in [...]; y in [...]'."""
    states = ", ".join(f"{name} in [{lo:.6g}, {hi:.6g}]" for name, (lo, hi) in region.items())
    return states + (f"; y in [{y[0]:.6g}, {y[1]:.6g}]" if y is not None else "")

