"""The ``lyapunov`` check: certificates that prove, solved with cvxpy and Clarabel.

Linearization (Lyapunov equation and decay-rate LMI), a common quadratic Lyapunov
function over a polytope, ultimate bounds of piecewise-polynomial loops under box-bounded
disturbances (SOS with S-procedure multipliers), regions of attraction, and contraction
metrics. Every certificate is re-verified in exact arithmetic before it is ``proved``.
"""

from __future__ import annotations

from pydantic import BaseModel

from nlverify.certify.loop import CertLoop, autonomy_reason, certification_loop
from nlverify.certify.options import Certificate, LyapunovOptions
from nlverify.checks.registry import RunContext, register
from nlverify.evidence import NoteEvidence
from nlverify.model.system import System
from nlverify.verdicts import CheckResult, Verdict

_ORDER: tuple[Certificate, ...] = ("linearization", "polytope", "ultimate_bound",
                                   "region_of_attraction", "contraction")


def _why_not(name: Certificate, cl: CertLoop, options: LyapunovOptions) -> str | None:
    """Why one certificate does not apply to this loop, or None."""
    if name == "linearization" and not cl.found:
        return ("the root finder found no equilibrium of the nominal loop (w = 0) from the "
                "spec's x(0)")
    if name == "linearization" and cl.switching:
        from nlverify.certify.kinds.linearization import not_applicable

        return not_applicable(cl)  # at a kink it looks at every piece; at a jump, none
    if name == "polytope" and options.polytope is None:
        return "no polytope given (options: polytope: {states: ..., parameters: ...})"
    if name in ("ultimate_bound", "region_of_attraction") and cl.pieces is None:
        return f"the SOS certificates need a (piecewise) polynomial loop; {cl.why_not_polynomial}"
    if name == "region_of_attraction" and not cl.equilibrium:
        return "no exact equilibrium of the nominal loop was found near the spec's x(0)"
    return None


def requested(cl: CertLoop, options: LyapunovOptions) -> tuple[list[Certificate], list[str]]:
    """The certificates to seek and the reasons of those that do not apply.

    By default: the linearization and the ultimate bound, plus the polytope and the
    contraction when their boxes are given, keeping those that apply; certificates listed
    explicitly are all sought (one that does not apply is inconclusive, with the reason).
    """
    if options.certificates is not None:
        names = list(options.certificates)
    else:
        names = ["linearization", "ultimate_bound"]
        if options.polytope is not None:
            names.append("polytope")
        if options.region:
            names.append("contraction")
    names = [n for n in _ORDER if n in names]
    reasons = [f"{n}: {r}" for n in names if (r := _why_not(n, cl, options))]
    if options.certificates is None and len(reasons) < len(names):
        names = [n for n in names if _why_not(n, cl, options) is None]
    return names, reasons


class LyapunovCheck:
    name = "lyapunov"
    description = ("Lyapunov, LMI and SOS certificates (cvxpy + Clarabel), re-verified "
                   "exactly: linearization, polytope, ultimate bound, region of "
                   "attraction, contraction")
    Options: type[BaseModel] = LyapunovOptions

    def accepts(self, system: System, options: LyapunovOptions) -> str | None:
        """None when at least one requested certificate applies, else why none does."""
        reason = autonomy_reason(system)
        if reason is not None:
            return reason
        cl = certification_loop(system)
        names, reasons = requested(cl, options)
        if any(_why_not(n, cl, options) is None for n in names):
            return None
        return "; ".join(reasons) or "no certificate requested"

    def run(self, system: System, options: LyapunovOptions, context: RunContext
            ) -> list[CheckResult]:
        from nlverify.certify.kinds import (
            contraction,
            linearization,
            polytope,
            region_of_attraction,
            ultimate_bound,
        )

        reason = autonomy_reason(system)
        if reason is not None:
            return [CheckResult(self.name, "loop", Verdict.INCONCLUSIVE, reason,
                                evidence=NoteEvidence(reason=reason))]
        cl = certification_loop(system)
        names, _ = requested(cl, options)
        out = []
        for k, name in enumerate(names):
            context.progress(f"lyapunov: {name}", k / len(names))
            why = _why_not(name, cl, options)
            if why is not None:
                out.append(CheckResult(self.name, name, Verdict.INCONCLUSIVE,
                                       f"not applicable: {why}",
                                       evidence=NoteEvidence(reason=why)))
            elif name == "linearization":
                out.append(linearization.linearization(cl))
            elif name == "polytope":
                out.append(polytope.polytope(system, options, context.rebuild))
            elif name == "ultimate_bound":
                out.append(ultimate_bound.ultimate_bound(system, cl, options))
            elif name == "region_of_attraction":
                out.append(region_of_attraction.region_of_attraction(cl, options))
            else:
                out.append(contraction.contraction(cl, options))
        context.progress("lyapunov", 1.0)
        return out


register(LyapunovCheck())
