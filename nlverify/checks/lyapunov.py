"""The ``lyapunov`` check: certificates that prove, solved with cvxpy and Clarabel.

Linearization (Lyapunov equation and decay-rate LMI), a common quadratic Lyapunov
function over a polytope, ultimate bounds of piecewise-polynomial loops under box-bounded
disturbances (SOS with S-procedure multipliers), regions of attraction, and contraction
metrics. Every certificate is re-verified in exact arithmetic before it is ``proved``.
Under a sampled controller only the linearization applies, as that of the sampled loop's
one-step map; a certificate sought by default that does not apply is listed as not
sought, with the reason, and counts toward no verdict.
"""

from __future__ import annotations

from pydantic import BaseModel

from nlverify.certify.loop import CertLoop, autonomy_reason, certification_loop, sampled_reason
from nlverify.certify.options import LyapunovOptions
from nlverify.certify.registry import CERTIFICATES, CertificateKind, Request
from nlverify.checks.registry import RunContext, register
from nlverify.evidence import NoteEvidence, NotSoughtEvidence
from nlverify.model.adaptive import NOT_CERTIFIED, AdaptiveLoop
from nlverify.model.system import System
from nlverify.verdicts import CheckResult, Verdict


def requested(cert_loop: CertLoop, options: LyapunovOptions) -> tuple[list[str], list[str]]:
    """The certificates to seek and the reasons of those that do not apply.

    By default: those the registry seeks by default (the linearization, the ultimate
    bound and the robust region, plus the polytope and the contraction when their boxes
    are given), keeping those that apply; certificates listed explicitly are all sought
    (one that does not apply is inconclusive, with the reason). A default one with
    ``unless_proved`` is dropped at run time once that certificate is proved. A default
    one that does not apply stays in the list: the check reports it as not sought, with
    the reason, a result that does not count toward any verdict (docs/verdicts.md §2).
    """
    listed = options.certificates
    kinds = [k for k in CERTIFICATES.values()
             if (k.name in listed if listed is not None else k.by_default(options))]
    reasons = [f"{k.name}: {r}" for k in kinds if (r := why_not(k, cert_loop, options))]
    return [k.name for k in kinds], reasons


def why_not(kind: CertificateKind, cert_loop: CertLoop, options: LyapunovOptions
            ) -> str | None:
    """Why the certificate does not apply to the loop: a sampled controller for a
    certificate of continuous loops, or the certificate's own reason; None if it does."""
    if not kind.sampled and (reason := sampled_reason(cert_loop)) is not None:
        return reason
    return kind.why_not(cert_loop, options)


class LyapunovCheck:
    name = "lyapunov"
    description = ("Lyapunov, LMI and SOS certificates (cvxpy + Clarabel), re-verified "
                   "exactly: " + ", ".join(n.replace("_", " ") for n in CERTIFICATES))
    Options: type[BaseModel] = LyapunovOptions

    def accepts(self, system: System, options: LyapunovOptions) -> str | None:
        """None when at least one requested certificate applies, else why none does."""
        if AdaptiveLoop.of(system) is not None:
            return NOT_CERTIFIED
        reason = autonomy_reason(system)
        if reason is not None:
            return reason
        cert_loop = certification_loop(system)
        names, reasons = requested(cert_loop, options)
        if any(why_not(CERTIFICATES[n], cert_loop, options) is None for n in names):
            return None
        return "; ".join(reasons) or "no certificate requested"

    def run(self, system: System, options: LyapunovOptions, context: RunContext
            ) -> list[CheckResult]:
        reason = autonomy_reason(system)
        if reason is not None:
            return [CheckResult(self.name, "loop", Verdict.INCONCLUSIVE, reason,
                                evidence=NoteEvidence(reason=reason))]
        cert_loop = certification_loop(system)
        names, _ = requested(cert_loop, options)
        out: list[CheckResult] = []
        request = Request(system, cert_loop, options, context.rebuild)
        for k, name in enumerate(names):
            context.progress(f"lyapunov: {name}", k / len(names))
            kind = CERTIFICATES[name]
            if options.certificates is None and any(
                    r.target == kind.unless_proved and r.verdict is Verdict.PROVED for r in out):
                continue  # by default a global result makes this one moot
            why = why_not(kind, cert_loop, options)
            if why is not None and options.certificates is None:
                out.append(CheckResult(self.name, name, Verdict.INCONCLUSIVE,
                                       f"not sought (sought by default where it applies): "
                                       f"{why}", evidence=NotSoughtEvidence(reason=why)))
            elif why is not None:
                out.append(CheckResult(self.name, name, Verdict.INCONCLUSIVE,
                                       f"not applicable: {why}",
                                       evidence=NoteEvidence(reason=why)))
            else:
                out.append(kind.seek(request))
        context.progress("lyapunov", 1.0)
        return out


register(LyapunovCheck())
