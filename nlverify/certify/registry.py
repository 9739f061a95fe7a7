"""The certificate kinds of the ``lyapunov`` check, declared once.

Each :class:`CertificateKind` says what it proves, when it is sought by default, why it
does not apply to a loop, and how it is sought. Everything else is derived from
:data:`CERTIFICATES`: the option type (``checks.lyapunov.certificates``), the CLI's
``--certificate`` choice, the order results come in, the check's dispatch, and the table
of docs/certificates.md (a test holds it to this registry). Declarations stay light: a
kind's module, with cvxpy and sympy behind it, is imported only when it is sought.

Adding a certificate: one module ``nlverify/certify/kinds/<name>.py`` whose function
takes a :class:`Request` and returns a CheckResult, one entry below, one row in
docs/certificates.md.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING

from nlverify.evidence import CertificateEvidence, Evidence

if TYPE_CHECKING:
    from nlverify.certify.loop import CertLoop
    from nlverify.certify.options import LyapunovOptions
    from nlverify.model.system import System
    from nlverify.verdicts import CheckResult


@dataclasses.dataclass(frozen=True)
class Request:
    """What every certificate is sought with: the system, its certification loop, the
    check's options, and a rebuild of the system at other parameter values (or None)."""

    system: System
    loop: CertLoop
    options: LyapunovOptions
    rebuild: Callable[[Mapping[str, float]], System] | None


@dataclasses.dataclass(frozen=True)
class CertificateKind:
    """One certificate: its name (the result's target), what a ``proved`` result means,
    when it is sought without being asked for, why it does not apply, how it is sought,
    and the type of the evidence it stores."""

    name: str
    proves: str
    by_default: Callable[[LyapunovOptions], bool]
    why_not: Callable[[CertLoop, LyapunovOptions], str | None]
    seek: Callable[[Request], CheckResult]
    evidence: type[Evidence] = CertificateEvidence
    # by default, not sought once this certificate (reported before it) is proved
    unless_proved: str | None = None
    sampled: bool = False  # sought on a loop with a sampled controller too


def _linearization_why_not(cert_loop: CertLoop, options: LyapunovOptions) -> str | None:
    if not cert_loop.found:
        return ("the root finder found no equilibrium of the nominal loop (w = 0) from the "
                "spec's x(0)")
    if cert_loop.switching:
        from nlverify.certify.kinds.linearization import not_applicable

        return not_applicable(cert_loop)  # at a kink it looks at every piece; at a jump, none
    return None


def _polynomial_why_not(cert_loop: CertLoop, options: LyapunovOptions) -> str | None:
    if cert_loop.pieces is None:
        return ("the SOS certificates need a (piecewise) polynomial loop; "
                f"{cert_loop.why_not_polynomial}")
    return None


def _attraction_why_not(cert_loop: CertLoop, options: LyapunovOptions) -> str | None:
    if cert_loop.pieces is None and cert_loop.switching:  # smooth ones: a Taylor model
        return ("the SOS certificates need a piecewise polynomial loop, or a smooth one for "
                f"its Taylor model on the region; {cert_loop.why_not_polynomial}")
    if not cert_loop.equilibrium:
        return "no exact equilibrium of the nominal loop was found near the spec's x(0)"
    return None


def _robust_why_not(cert_loop: CertLoop, options: LyapunovOptions) -> str | None:
    if (reason := _polynomial_why_not(cert_loop, options)) is not None:
        return reason
    if not cert_loop.w:
        return ("no free disturbance (every bound is 0): the region_of_attraction "
                "certificate covers the nominal loop")
    return None


def _polytope_why_not(cert_loop: CertLoop, options: LyapunovOptions) -> str | None:
    if options.polytope is None:
        return "no polytope given (options: polytope: {states: ..., parameters: ...})"
    return None


def _linearization(request: Request) -> CheckResult:
    if request.loop.sampling is not None:
        from nlverify.certify.kinds.sampled_linearization import sampled_linearization

        return sampled_linearization(request.system, request.loop)
    from nlverify.certify.kinds.linearization import linearization

    return linearization(request.loop)


def _polytope(request: Request) -> CheckResult:
    from nlverify.certify.kinds.polytope import polytope

    return polytope(request.system, request.options, request.rebuild)


def _ultimate_bound(request: Request) -> CheckResult:
    from nlverify.certify.kinds.ultimate_bound import ultimate_bound

    return ultimate_bound(request.system, request.loop, request.options)


def _region_of_attraction(request: Request) -> CheckResult:
    from nlverify.certify.kinds.region_of_attraction import region_of_attraction

    return region_of_attraction(request.loop, request.options)


def _robust_region(request: Request) -> CheckResult:
    from nlverify.certify.kinds.robust_region import robust_region

    return robust_region(request.system, request.loop, request.options)


def _lure_why_not(cert_loop: CertLoop, options: LyapunovOptions) -> str | None:
    from nlverify.certify.lure import lure_form

    form = lure_form(cert_loop)
    return f"no Lur'e form x' = Ax + B phi(Cx + Dw) + Ew: {form}" if isinstance(form, str) else None


def _circle(request: Request) -> CheckResult:
    from nlverify.certify.kinds.circle import circle

    return circle(request.loop)


def _popov(request: Request) -> CheckResult:
    from nlverify.certify.kinds.popov import popov

    return popov(request.loop)


def _contraction(request: Request) -> CheckResult:
    from nlverify.certify.kinds.contraction import contraction

    return contraction(request.loop, request.options)


CERTIFICATES: dict[str, CertificateKind] = {kind.name: kind for kind in (
    CertificateKind(
        "linearization",
        "the nominal equilibrium x* is exponentially stable (w = 0): Lyapunov equation and "
        "decay-rate LMI of the Jacobian, or one quadratic V for every piece at a kink; "
        "for a sampled controller, x* is an exponentially stable fixed point of the "
        "one-step map (discrete Lyapunov equation and decay-rate LMI over an arb "
        "enclosure of its Jacobian)",
        by_default=lambda options: True, why_not=_linearization_why_not,
        seek=_linearization, sampled=True),
    CertificateKind(
        "polytope",
        "one quadratic V decreases for every Jacobian of a box of states and parameters",
        by_default=lambda options: options.polytope is not None, why_not=_polytope_why_not,
        seek=_polytope),
    CertificateKind(
        "ultimate_bound",
        "every trajectory enters and stays in {V <= c} under every admissible disturbance "
        "(SOS, quadratic or polynomial V)",
        by_default=lambda options: True, why_not=_polynomial_why_not, seek=_ultimate_bound),
    CertificateKind(
        "region_of_attraction",
        "every trajectory starting in {V <= c} converges to x* (w = 0; SOS; a smooth "
        "non-polynomial loop through its Taylor model on the region, which holds the set)",
        by_default=lambda options: False, why_not=_attraction_why_not,
        seek=_region_of_attraction),
    CertificateKind(
        "robust_region",
        "{V <= c_out} is invariant under every admissible disturbance and every trajectory "
        "starting in it enters {V <= c_in} and stays (SOS on the shell c_in <= V <= c_out; "
        "for locally stable loops)",
        by_default=lambda options: True, why_not=_robust_why_not, seek=_robust_region,
        unless_proved="ultimate_bound"),
    CertificateKind(
        "contraction",
        "trajectories in a box approach each other exponentially in a metric P",
        by_default=lambda options: bool(options.region), why_not=lambda cert_loop, options: None,
        seek=_contraction),
    CertificateKind(
        "circle",
        "x* is globally asymptotically stable (w = 0) for every nonlinearity in the sectors "
        "of the loop's Lur'e form, and every trajectory enters and stays in {V <= c} under "
        "every admissible disturbance, with an L2 gain from w (V = x'Px, S-procedure LMI)",
        by_default=lambda options: True, why_not=_lure_why_not, seek=_circle),
    CertificateKind(
        "popov",
        "as circle, for the loop's own time-invariant nonlinearities, with the Lur'e-Postnikov "
        "function V = x'Px + 2 sum q_i int_0^(c_i'x) phi_i (Popov LMI, q >= 0)",
        by_default=lambda options: True, why_not=_lure_why_not, seek=_popov),
)}
"""Every certificate kind, in the order the check reports them."""

CERTIFICATE_NAMES: tuple[str, ...] = tuple(CERTIFICATES)
