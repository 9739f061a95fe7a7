"""The region-of-attraction certificate: a sublevel set of V inside the basin of x*.

A (piecewise) polynomial loop is certified as it is; any other smooth loop on a box R
(``region``, else x* ± ``radius``) through its Taylor model there
(:mod:`nlverify.certify.regional`), and the set then also lies inside R.

``proved`` only when the certificate passed the exact re-verification, ``falsified``
only with an instability proof, otherwise ``inconclusive`` with the reason.
"""

from __future__ import annotations

from fractions import Fraction

from nlverify.certify import bounded, exact
from nlverify.certify.bounded import LevelCertificate
from nlverify.certify.kinds.common import point_text, result
from nlverify.certify.kinds.levels import level_evidence, quadratic_P
from nlverify.certify.loop import CertLoop
from nlverify.certify.options import LyapunovOptions
from nlverify.certify.regional import RegionalCertificate, region_box, regional_attraction
from nlverify.verdicts import CheckResult, Verdict


def region_of_attraction(cert_loop: CertLoop, options: LyapunovOptions) -> CheckResult:
    """The largest certified sublevel set inside the region of attraction of x*."""
    P = quadratic_P(cert_loop)
    regional: RegionalCertificate | None = None
    if cert_loop.pieces is None:
        regional = regional_attraction(
            cert_loop, P, region_box(cert_loop, options.region, options.radius),
            degree=options.taylor_degree, epsilon=options.epsilon, tolerance=options.tolerance)
        cert = regional.cert or LevelCertificate(
            P, None, "not_solved", "; ".join(regional.reasons), regional.steps,
            regional.solve_time_s, {}, 0)
    else:
        cert = bounded.region_of_attraction(cert_loop, P, epsilon=options.epsilon,
                                            max_level=options.max_level,
                                            tolerance=options.tolerance)
    P = cert.P  # the regional certificate scales V to its region
    metrics: dict[str, float] = {"solve_time_s": cert.solve_time_s, "programs": cert.steps}
    if regional is not None:
        metrics.update({"solve_time_s": regional.solve_time_s, "programs": regional.steps})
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
    model = ""
    if regional is not None and regional.model is not None:
        evidence = evidence.model_copy(update={"rechecked": {
            **evidence.rechecked, "taylor_region": {n: [exact.down(lo), exact.up(hi)]
                                                    for n, (lo, hi) in regional.region.items()},
            "taylor_degree": options.taylor_degree,
            "remainders": list(regional.model.remainders)}})
        inside = ", ".join(f"{n} in [{float(lo):.6g}, {float(hi):.6g}]"
                           for n, (lo, hi) in regional.region.items())
        model = (f" for every loop of its Taylor model of degree {options.taylor_degree} on "
                 f"{inside} ({len(regional.model.coefficients)} remainder coefficients "
                 "enclosed with arb, checked at every vertex of their box), a box that holds "
                 "the set")
    along = "; ".join(f"{n}(0) in [{lo:.6g}, {hi:.6g}]" for n, (lo, hi) in region.items())
    generated = [cert_loop.names[i] for i in cert_loop.generated]
    for name in generated:
        if name in region:
            metrics[f"{name}0_max"] = region[name][1]
            metrics[f"{name}0_min"] = region[name][0]
    return result("region_of_attraction", Verdict.PROVED,
                   f"V = {evidence.V}: V' < 0 on V <= c = {float(cert.level):.6g} but at x* "
                   f"(w = 0){model}, so that set lies in the region of attraction of x* = "
                   f"{point_text(cert_loop)}; with the other states at the spec's x(0): {along} "
                   "(SOS identity re-verified exactly)", metrics, evidence)
