"""The contraction certificate as a check result: a metric in which the loop contracts on
a region.

``proved`` only when the certificate passed the exact re-verification, ``falsified``
only with an instability proof, otherwise ``inconclusive`` with the reason.
"""

from __future__ import annotations

import numpy as np

from nlverify.certify.contraction import contraction as contraction_metric
from nlverify.certify.kinds.common import certificate, result
from nlverify.certify.loop import CertLoop
from nlverify.certify.options import LyapunovOptions
from nlverify.verdicts import CheckResult, Verdict


def contraction(cert_loop: CertLoop, options: LyapunovOptions) -> CheckResult:
    """The contraction certificate on the region (default: x* ± radius)."""
    region = {n: tuple(options.region.get(n, (float(c) - options.radius,
                                              float(c) + options.radius)))
              for n, c in zip(cert_loop.names, cert_loop.center, strict=True)}
    found = contraction_metric(cert_loop, region, options.max_boxes)  # type: ignore[arg-type]
    cert = found.certificate
    evidence = certificate(
        method="contraction", states=cert_loop.names,
        P=None if cert is None or cert.P is None else cert.P.tolist(),
        region=found.region, rate=None if cert is None else cert.rate,
        margins={"vertices": float(found.vertices), "boxes": float(found.boxes),
                 "rate_upper_bound": found.upper, "simplified_entries": float(found.simplified),
                 "parameters": float(found.parameters)},
        bounds={"incremental_gain": found.gain, "overshoot": found.overshoot},
        status="" if cert is None else cert.status,
        solve_time_s=0.0 if cert is None else cert.solve_time_s,
        rechecked={"slopes": {k: v for k, v in found.slopes.items()},
                   "simplification": "each Jacobian entry rewritten by sympy into equal "
                                     "forms (expand, trig expansion, cancel, trigsimp, "
                                     "factor): cancelled terms 0 and constants exact",
                   "enclosure": "each scalar function the varying entries are made of, "
                                "over every sub-box, arb ball arithmetic (its forms and its "
                                "mean-value form intersected; derivatives through kinks as "
                                "the hull of the pieces')",
                   "lmi": "every vertex matrix of the sub-boxes' Jacobian polytopes, in "
                          "exact rationals"})
    area = ", ".join(f"{n} in [{lo:g}, {hi:g}]" for n, (lo, hi) in found.region.items())
    if cert is None or not cert.proved:
        return result("contraction", Verdict.INCONCLUSIVE,
                       f"no contraction metric on {area}: {found.reason}",
                       {"vertices": found.vertices, "boxes": found.boxes}, evidence)
    gain = (f"; incremental gain |dx| <= {found.gain:.4g} sup|dw| ultimately"
            if np.isfinite(found.gain) else "")
    exact = (f" ({found.simplified} entr{'ies' if found.simplified > 1 else 'y'} shown "
             "constant)" if found.simplified else "")
    upper = (f"; no constant metric exceeds rate {found.upper:.6g} (the Jacobian's "
             "eigenvalues at sampled points)" if np.isfinite(found.upper) else "")
    return result("contraction", Verdict.PROVED,
                   f"contracting with rate {cert.rate:.6g} in the metric P for trajectories in "
                   f"{area} (the Jacobian simplified symbolically{exact}, enclosed by arb ball "
                   f"arithmetic over "
                   f"{found.boxes} sub-box{'es' if found.boxes > 1 else ''}, "
                   f"{found.vertices} vertex LMIs re-verified exactly): |dx(t)| <= "
                   f"{found.overshoot:.4g} e^(-"
                   f"{cert.rate:.4g} t) |dx(0)|{gain}{upper}",
                   {"rate": cert.rate, "rate_upper_bound": found.upper,
                    "incremental_gain": found.gain,
                    "overshoot": found.overshoot, "vertices": found.vertices,
                    "boxes": found.boxes,
                    "solve_time_s": cert.solve_time_s}, evidence)
