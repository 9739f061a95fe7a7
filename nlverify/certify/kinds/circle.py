"""The circle certificate: V = ξᵀPξ with the S-procedure on each nonlinearity's sector
(one multiplier per channel), for every φ in the sectors, time-varying ones included.

``proved`` only after the exact re-check of the LMIs (:mod:`nlverify.certify.absolute`);
otherwise ``inconclusive`` with the reason.
"""

from __future__ import annotations

from nlverify.certify.kinds.absolute import absolute
from nlverify.certify.loop import CertLoop
from nlverify.verdicts import CheckResult


def circle(cert_loop: CertLoop) -> CheckResult:
    return absolute(cert_loop, popov=False)
