"""The ``lyapunov`` check: certificates that prove, solved with cvxpy and Clarabel.

Linearization (Lyapunov equation and decay-rate LMI), a common quadratic Lyapunov
function over a polytope, ultimate bounds of piecewise-polynomial loops under box-bounded
disturbances (SOS with S-procedure multipliers), regions of attraction, and contraction
metrics. Every certificate is re-verified in exact arithmetic before it is ``proved``.
"""

from __future__ import annotations

from pydantic import BaseModel

from nlverify.certify.loop import CertLoop, autonomy_reason, certification_loop
from nlverify.certify.options import LyapunovOptions
from nlverify.certify.registry import CERTIFICATES, Request
from nlverify.checks.registry import RunContext, register
from nlverify.evidence import NoteEvidence
from nlverify.model.system import System
from nlverify.verdicts import CheckResult, Verdict


def requested(cert_loop: CertLoop, options: LyapunovOptions) -> tuple[list[str], list[str]]:
    """The certificates to seek and the reasons of those that do not apply.

    By default: those the registry seeks by default (the linearization, the ultimate
    bound and the robust region, plus the polytope and the contraction when their boxes
    are given), keeping those that apply; certificates listed explicitly are all sought
    (one that does not apply is inconclusive, with the reason). A default one with
    ``unless_proved`` is dropped at run time once that certificate is proved.
    """
    listed = options.certificates
    kinds = [k for k in CERTIFICATES.values()
             if (k.name in listed if listed is not None else k.by_default(options))]
    reasons = [f"{k.name}: {r}" for k in kinds if (r := k.why_not(cert_loop, options))]
    if listed is None and len(reasons) < len(kinds):
        kinds = [k for k in kinds if k.why_not(cert_loop, options) is None]
    return [k.name for k in kinds], reasons


class LyapunovCheck:
    name = "lyapunov"
    description = ("Lyapunov, LMI and SOS certificates (cvxpy + Clarabel), re-verified "
                   "exactly: " + ", ".join(n.replace("_", " ") for n in CERTIFICATES))
    Options: type[BaseModel] = LyapunovOptions

    def accepts(self, system: System, options: LyapunovOptions) -> str | None:
        """None when at least one requested certificate applies, else why none does."""
        reason = autonomy_reason(system)
        if reason is not None:
            return reason
        cert_loop = certification_loop(system)
        names, reasons = requested(cert_loop, options)
        if any(CERTIFICATES[n].why_not(cert_loop, options) is None for n in names):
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
            why = kind.why_not(cert_loop, options)
            if why is not None:
                out.append(CheckResult(self.name, name, Verdict.INCONCLUSIVE,
                                       f"not applicable: {why}",
                                       evidence=NoteEvidence(reason=why)))
            else:
                out.append(kind.seek(request))
        context.progress("lyapunov", 1.0)
        return out


register(LyapunovCheck())
