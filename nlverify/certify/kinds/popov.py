"""The Popov certificate: the Lur'e–Postnikov function
V = ξᵀPξ + 2 Σ qᵢ ∫₀^{cᵢᵀξ} (φ̃ᵢ(s) − αᵢ s) ds, qᵢ ≥ 0, for time-invariant continuous φ in
the sectors; q = 0 is the circle certificate, so Popov proves at least what it proves.

``proved`` only after the exact re-check of the LMIs (:mod:`nlverify.certify.absolute`);
otherwise ``inconclusive`` with the reason.
"""

from __future__ import annotations

from nlverify.certify.kinds.absolute import absolute
from nlverify.certify.loop import CertLoop
from nlverify.verdicts import CheckResult


def popov(cert_loop: CertLoop) -> CheckResult:
    return absolute(cert_loop, popov=True)
