"""The theory verdict for an undo design C = C_P M + F (docs/mathematics.md §6-§9, §10.3).

Lemma 10: M, F incrementally stable and S(P, C_P) stable ⇒ S(𝒫, C_P M + F) stable.
Theorem 13: with M incrementally stable, the undo design is stable for every C_P that
stabilizes P iff F is incrementally stable. Fact 12: with u₂ ≡ 0, S(P, C_P) stable ⇔
S(𝒫, C_P M + F) stable, so a campaign without sensor noise can never reveal the failure.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import sympy as sp

from nlverify.analysis.symbolic_bounds import polynomial_degree
from nlverify.errors import ModelError
from nlverify.evidence import TheoryEvidence
from nlverify.model.lti import StateSpaceMatrices, feedback_matrix
from nlverify.model.stability import stability
from nlverify.model.system import AlgebraicMap, LStructure, System
from nlverify.verdicts import Finding, Verdict

_CHECK_DIRECTLY = "this design must be checked directly, with sensor noise u2"


def _as_gain(C_P: AlgebraicMap) -> StateSpaceMatrices | None:
    """A linear algebraic C_P (degree <= 1, no offset) as a static gain, else None."""
    e = C_P.inputs
    if any(polynomial_degree(o, e) not in (0, 1) for o in C_P.outputs):
        return None
    if any(o.xreplace(dict.fromkeys(e, 0)) != 0 for o in C_P.outputs):
        return None
    K = np.array(sp.Matrix(C_P.outputs).jacobian(e), dtype=float)
    return StateSpaceMatrices(np.zeros((0, 0)), np.zeros((0, K.shape[1])),
                              np.zeros((K.shape[0], 0)), K)


def loop_stability(s: LStructure) -> tuple[bool | None, dict[str, Any]]:
    """Whether S(P, C_P) is stable (None: C_P is nonlinear), with the closed-loop poles."""
    cp = s.C_P
    if isinstance(cp, AlgebraicMap):
        cp = _as_gain(cp)
    if cp is None:
        return None, {"S(P, C_P)": "C_P is a nonlinear map; its loop with P is not decided here"}
    try:
        verdict = stability(feedback_matrix(s.P, cp))
    except ModelError as exc:
        return False, {"S(P, C_P)": exc.message}
    return verdict.stable, {"poles": [[float(p.real), float(p.imag)] for p in verdict.poles],
                            "spectral_abscissa": verdict.abscissa}


def sensor_warning(system: System) -> str | None:
    """Fact 12: a warning when the spec has no (or a zero) sensor disturbance u2."""
    u2 = system.channel("u2")
    if u2 is None or u2.absent:
        return ("the spec has no sensor disturbance u2, and with u2 ≡ 0 the undo design is "
                "stable exactly when S(P, C_P) is: a campaign without u2 proves nothing here")
    return None


def _growth(result: Finding) -> str:
    order = result.metrics.get("growth_order")
    if order is not None:
        return f"growth order {int(order)}"
    if result.metrics.get("superpolynomial"):
        return "ω(δ, R) grows faster than any power of R"
    return f"growth exponent p = {result.metrics.get('p', float('nan')):.2f}"


def undo_theory(system: System, M: Finding, F: Finding,
                unimodular: Finding | None = None) -> Finding:
    """Combine the verdicts on M and F with S(P, C_P) into the Lemma 10 / Theorem 13 verdict.

    Parameters
    ----------
    system
        An undo design on an 𝓛(M, P, F) plant (``system.structure.C_P`` set).
    M, F
        The incremental-stability results of M and F.
    unimodular
        The unimodularity result of M (None: M is the identity, or it was not checked).
        The lemmas are about the class 𝓛(M, P, F), which needs M unimodular: ``proved``
        needs that proved too.
    """
    s = system.structure
    assert s is not None and s.C_P is not None
    stable, loop = loop_stability(s)
    warning = sensor_warning(system)
    evidence: dict[str, Any] = {"M": str(M.verdict), "F": str(F.verdict), "loop": loop,
                                "warnings": [warning] if warning else []}
    identity = s.M_is_identity
    verdict, sentence, reasoning, extra = _premises(M, F, unimodular, stable, identity)
    evidence["reasoning"] = reasoning
    evidence.update(extra)
    summary = sentence + (f". Warning (Fact 12): {warning}" if warning else "")
    metrics = {} if "spectral_abscissa" not in loop else {
        "spectral_abscissa": loop["spectral_abscissa"]}
    return Finding(verdict, summary, metrics, TheoryEvidence(**evidence))


def _premises(M: Finding, F: Finding, unimodular: Finding | None, stable: bool | None,
              identity: bool) -> tuple[Verdict, str, str, dict[str, str]]:
    """The verdict, its sentence and the reasoning from the premises of Fact 12, Lemma 10
    and Theorem 13 (and what the evidence adds about M's unimodularity)."""
    if stable is False:
        return (Verdict.FALSIFIED, "S(P, C_P) is not stable, so by Fact 12 the undo design "
                "is unstable even without disturbances", "Fact 12 with u2 = 0", {})
    if M.verdict == Verdict.FALSIFIED:
        return (Verdict.INCONCLUSIVE, f"M is not incrementally stable ({_growth(M)}): "
                f"neither Lemma 10 nor Theorem 13 applies; {_CHECK_DIRECTLY}",
                "Lemma 10 and Theorem 13 both assume M incrementally stable", {})
    if F.verdict == Verdict.FALSIFIED and M.verdict.passed:
        return (Verdict.INCONCLUSIVE, f"F is not incrementally stable ({_growth(F)}): Lemma 10 "
                "does not apply, and by Theorem 13 some C_P that stabilizes P makes the undo "
                f"design unstable; {_CHECK_DIRECTLY}",
                "Theorem 13: with M incrementally stable, stability for all stabilizing C_P "
                "holds iff F is incrementally stable", {})
    if unimodular is not None and not unimodular.verdict.passed:
        return (Verdict.INCONCLUSIVE, f"M is not shown unimodular ({unimodular.verdict}), so "
                "the plant is not shown to be in the class 𝓛(M, P, F) that Lemma 10 and "
                f"Theorem 13 are about; {_CHECK_DIRECTLY}", "the lemmas assume M unimodular",
                {})
    if M.verdict.passed and F.verdict.passed and stable:
        unimodular_proved = identity or (unimodular is not None
                                         and unimodular.verdict == Verdict.PROVED)
        proved = M.verdict == F.verdict == Verdict.PROVED and unimodular_proved
        shown = "identity" if identity else (
            str(unimodular.verdict) if unimodular is not None else "not checked")
        return (Verdict.PROVED if proved else Verdict.NO_COUNTEREXAMPLE,
                "Lemma 10 applies: M and F are incrementally stable"
                + ("" if proved else " (on numerical evidence)")
                + " and S(P, C_P) is stable, so the undo design is stable", "Lemma 10",
                {"unimodular": shown})
    if M.verdict.passed and F.verdict.passed:
        return (Verdict.INCONCLUSIVE, "M and F are incrementally stable, but the stability of "
                "S(P, C_P) with this nonlinear C_P is not established here, and Lemma 10 "
                "needs it", "Lemma 10 needs S(P, C_P) stable", {})
    if F.verdict == Verdict.FALSIFIED:
        return (Verdict.INCONCLUSIVE, f"F is not incrementally stable ({_growth(F)}): Lemma 10 "
                "does not apply, and Theorem 13 needs M incrementally stable, which is "
                f"undecided; {_CHECK_DIRECTLY}",
                "Lemma 10 fails on F; Theorem 13's premise on M is undecided", {})
    undecided = [n for n, r in (("M", M), ("F", F)) if r.verdict == Verdict.INCONCLUSIVE]
    return (Verdict.INCONCLUSIVE, f"the incremental stability of {' and '.join(undecided)} is "
            f"undecided, so Lemma 10 cannot be applied; {_CHECK_DIRECTLY}",
            "undecided premises", {})
