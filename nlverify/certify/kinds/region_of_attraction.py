"""The region-of-attraction certificate: a sublevel set of V inside the basin of x*.

``proved`` only when the certificate passed the exact re-verification, ``falsified``
only with an instability proof, otherwise ``inconclusive`` with the reason.
"""

from __future__ import annotations

from fractions import Fraction

from nlverify.certify import bounded, exact
from nlverify.certify.kinds.common import point_text, result
from nlverify.certify.kinds.levels import level_evidence, quadratic_P
from nlverify.certify.loop import CertLoop
from nlverify.certify.options import LyapunovOptions
from nlverify.verdicts import CheckResult, Verdict


def region_of_attraction(cert_loop: CertLoop, options: LyapunovOptions) -> CheckResult:
    """The largest certified sublevel set inside the region of attraction of x*."""
    P = quadratic_P(cert_loop)
    cert = bounded.region_of_attraction(cert_loop, P, epsilon=options.epsilon,
                                max_level=options.max_level, tolerance=options.tolerance)
    metrics: dict[str, float] = {"solve_time_s": cert.solve_time_s, "programs": cert.steps}
    if cert.level is None:
        evidence = level_evidence("region_of_attraction", cert_loop, cert, {}, {}, options.epsilon)
        return result("region_of_attraction", Verdict.INCONCLUSIVE,
                       f"no sublevel set of V = {evidence.V} is certified inside the region "
                       f"of attraction ({cert.reason})", metrics, evidence)
    # The certified initial states along each axis through the spec's x(0): inner bounds.
    region: dict[str, list[float]] = {}
    x0 = [c0 - c for c0, c in zip(cert_loop.x0, cert_loop.center, strict=True)]
    k = exact.quadratic_form(P, x0)
    for i, name in enumerate(cert_loop.names):
        a = P[i][i]
        b = sum((P[i][j] * x0[j] for j in range(len(x0))), Fraction(0))
        disc = b * b - a * (k - cert.level)
        if disc < 0:
            continue
        root = Fraction(exact.sqrt_down(disc))
        lo, hi = (-b - root) / a, (-b + root) / a
        region[name] = [exact.up(cert_loop.x0[i] + lo), exact.down(cert_loop.x0[i] + hi)]
    metrics["level"] = exact.down(cert.level)
    evidence = level_evidence("region_of_attraction", cert_loop, cert, region, {}, options.epsilon)
    along = "; ".join(f"{n}(0) in [{lo:.6g}, {hi:.6g}]" for n, (lo, hi) in region.items())
    generated = [cert_loop.names[i] for i in cert_loop.generated]
    for name in generated:
        if name in region:
            metrics[f"{name}0_max"] = region[name][1]
            metrics[f"{name}0_min"] = region[name][0]
    return result("region_of_attraction", Verdict.PROVED,
                   f"V = {evidence.V}: V' < 0 on V <= c = {float(cert.level):.6g} but at x* "
                   f"(w = 0), so that set lies in the region of attraction of x* = "
                   f"{point_text(cert_loop)}; with the other states at the spec's x(0): {along} "
                   "(SOS identity re-verified exactly)", metrics, evidence)
