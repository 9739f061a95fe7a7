"""The linearization certificate: Lyapunov's indirect method at the nominal equilibrium.

``proved`` only when the certificate passed the exact re-verification, ``falsified``
only with an instability proof, otherwise ``inconclusive`` with the reason.

Where x* lies on a kink (:mod:`nlverify.certify.pieces`), the loop near x* is switched
between the pieces active there, and no single Jacobian describes it: ``proved`` needs
one quadratic V that decreases along every piece's Jacobian (a common quadratic
Lyapunov function, re-verified exactly for the exact piece Jacobians), ``falsified`` a
piece whose dominant unstable eigenvector points into the piece itself; Hurwitz pieces
alone prove nothing, and an unstable piece alone neither.
"""

from __future__ import annotations

import numpy as np
import sympy as sp

from nlverify.certify.kinds.common import certificate, point_text, quadratic_text, result
from nlverify.certify.linear import decay_rate, lyapunov_equation
from nlverify.certify.loop import CertLoop
from nlverify.certify.pieces import (
    LocalPiece,
    LocalPieces,
    active_pieces,
    exact_sign,
    holds_for,
    invariant_instability,
    jacobian_at,
    near_sign,
    rational_matrix,
    unstable_eigenvalues,
)
from nlverify.certify.polynomial import is_polynomial
from nlverify.expr.compile import as_expr
from nlverify.model.stability import stability
from nlverify.verdicts import CheckResult, Verdict

_NEAR_KINK = 1e-6  # a numerical x* this close (relative) to a kink is taken to be on it


def linearization(cert_loop: CertLoop) -> CheckResult:
    """Lyapunov's indirect method at x* for w = 0: Lyapunov equation and decay-rate LMI,
    on the one Jacobian of a smooth loop or on every piece active at a kink."""
    states = cert_loop.names
    method = "lmi"
    if not cert_loop.found:
        return result("linearization", Verdict.INCONCLUSIVE,
                      "no linearization: no equilibrium found", {},
                      certificate(method=method, states=states))
    local = local_pieces(cert_loop)
    if not local.known:
        why = (" (at a jump no Jacobian, of any piece, describes the loop near x*)"
               if local.jump else "")
        return result("linearization", Verdict.INCONCLUSIVE,
                      f"no linearization at x* = {point_text(cert_loop)}: {local.reason}{why}",
                      {}, certificate(method=method, states=states))
    origin = {s: sp.S.Zero for s in cert_loop.states}
    jacobians = [jacobian_at(p, cert_loop.states, origin) for p in local.pieces]
    matrices = [np.array(a.evalf(), dtype=float) for a in jacobians]
    if not all(np.isfinite(a).all() for a in matrices):
        return result("linearization", Verdict.INCONCLUSIVE,
                      "no linearization: the loop is not differentiable at x*", {},
                      certificate(method=method, states=states))
    if len(local.pieces) == 1:
        return _smooth(cert_loop, jacobians[0], matrices[0])
    return _kink(cert_loop, local, jacobians, matrices)


def not_applicable(cert_loop: CertLoop) -> str | None:
    """Why the linearization cannot apply at all: x* on a jump (sign(g), g(x*) = 0)."""
    local = local_pieces(cert_loop)
    return f"{local.reason}: no linearization applies" if local.jump else None


def local_pieces(cert_loop: CertLoop) -> LocalPieces:
    """The pieces of the nominal loop (w = 0) active at x* (one for a smooth loop).

    Which pieces are active is decided exactly at an exact equilibrium; at a numerical
    one, a kink within 10⁻⁶·(1 + |x*|) of x* is taken as active.
    """
    rhs = tuple(e.xreplace({w: 0 for w in cert_loop.w}) for e in cert_loop.rhs)
    origin = {s: sp.Integer(0) for s in cert_loop.states}
    size = 1 + max((abs(float(c)) for c in cert_loop.center), default=0.0)
    decide = (exact_sign(origin) if cert_loop.equilibrium
              else near_sign(origin, _NEAR_KINK * size))
    back = {s: s - sp.Rational(c.numerator, c.denominator)
            for s, c in zip(cert_loop.states, cert_loop.center, strict=True) if c != 0}
    return active_pieces(rhs, decide, words=lambda c: str(sp.expand(c.xreplace(back))))


def _smooth(cert_loop: CertLoop, jacobian: sp.Matrix, A: np.ndarray) -> CheckResult:
    """One piece active at x*: Lyapunov's indirect method on its Jacobian."""
    states = cert_loop.names
    method = "lmi"
    eig = np.linalg.eigvals(A)
    abscissa = float(np.max(eig.real))
    where = point_text(cert_loop)
    exactness = "an exact equilibrium" if cert_loop.equilibrium else "a numerical equilibrium"
    exact_jacobian = rational_matrix(jacobian) is not None
    # an eigenvalue in Re s > 0, by the exact Routh array where the Jacobian is rational
    unstable = (unstable_eigenvalues(jacobian) > 0 if exact_jacobian
                else abscissa > 1e-9 * max(1.0, float(np.max(np.abs(eig)))))
    if unstable:
        worst = eig[int(np.argmax(eig.real))]
        return result("linearization", Verdict.FALSIFIED,
                      f"unstable: the Jacobian at x* = {where} ({exactness}, w = 0) has the "
                      f"eigenvalue {worst.real:.6g}{worst.imag:+.6g}j in the right half-plane"
                      + (" (exact Routh array)" if exact_jacobian else ""),
                      {"spectral_abscissa": abscissa},
                      certificate(method=method, states=states,
                                  center=[float(c) for c in cert_loop.center],
                                  margins={"spectral_abscissa": abscissa}))
    equation = lyapunov_equation(A)
    lmi = decay_rate([A])
    linear = not cert_loop.switching and not any(
        e.free_symbols & set(cert_loop.variables)
        for e in sp.Matrix(cert_loop.rhs).jacobian(sp.Matrix(cert_loop.variables)))
    scope = ("globally: the loop is linear" if linear else
             "locally (Lyapunov's indirect method)"
             + (": no kink is active at x*, so the loop is smooth near it"
                if cert_loop.switching else ""))
    evidence = certificate(
        method=method, states=states,
        V=quadratic_text(lmi.P, cert_loop) if lmi.P is not None else "",
        P=None if lmi.P is None else lmi.P.tolist(), center=[float(c) for c in cert_loop.center],
        rate=lmi.rate, status=lmi.status, solve_time_s=lmi.solve_time_s + equation.solve_time_s,
        margins={"spectral_abscissa": abscissa, "lyapunov_equation_rate": equation.rate},
        rechecked={"P_positive_definite": "exact rational elimination",
                   "lmi": "-(A'P + PA) - 2 rate P >= 0 in exact rationals",
                   "A": "the Jacobian's binary values, exactly"})
    metrics = {"rate": lmi.rate, "spectral_abscissa": abscissa,
               "lyapunov_equation_rate": equation.rate,
               "solve_time_s": lmi.solve_time_s + equation.solve_time_s}
    if not (equation.verified and lmi.proved):
        return result("linearization", Verdict.INCONCLUSIVE,
                      f"no verified quadratic Lyapunov function at x* = {where}: "
                      f"{lmi.reason or equation.reason or 'the LMI was not verified'} "
                      f"(spectral abscissa {abscissa:.4g}, solver status {lmi.status})",
                      metrics, evidence)
    return result("linearization", Verdict.PROVED,
                  f"x* = {where} is exponentially stable for w = 0, {scope}: "
                  f"A'P + PA + I = 0 gives P > 0 (rate {equation.rate:.4g}); the LMI "
                  f"certifies the decay rate {lmi.rate:.6g} (the spectral abscissa is "
                  f"{abscissa:.6g}), re-verified in exact arithmetic", metrics, evidence)


def _kink(cert_loop: CertLoop, local: LocalPieces, jacobians: list[sp.Matrix],
          matrices: list[np.ndarray]) -> CheckResult:
    """Several pieces active at x*: a common quadratic V of all of them, an instability
    proof from one of them, or neither (inconclusive, naming the pieces)."""
    states = cert_loop.names
    where = point_text(cert_loop)
    k = len(local.pieces)
    labels = "; ".join(f"[{p.label}]" for p in local.pieces)
    abscissae = [float(np.max(np.linalg.eigvals(a).real)) for a in matrices]
    rationals = [rational_matrix(a) for a in jacobians]
    lmi = decay_rate(matrices)
    # decay_rate re-checks the floats it was given; the claim is re-checked for the exact
    # piece Jacobians themselves
    exact_ok = (lmi.proved and lmi.P is not None and all(r is not None for r in rationals)
                and holds_for([r for r in rationals if r is not None], lmi.P, lmi.rate))
    metrics = {"pieces": float(k), "rate": lmi.rate, "solve_time_s": lmi.solve_time_s,
               **{f"piece{i + 1}_spectral_abscissa": v for i, v in enumerate(abscissae)}}
    evidence = certificate(
        method="common_quadratic", states=states,
        V=quadratic_text(lmi.P, cert_loop) if lmi.P is not None else "",
        P=None if lmi.P is None else lmi.P.tolist(), center=[float(c) for c in cert_loop.center],
        rate=lmi.rate, status=lmi.status, solve_time_s=lmi.solve_time_s,
        margins={"pieces": float(k)},
        rechecked={"P_positive_definite": "exact rational elimination",
                   "lmi": "-(A_i'P + PA_i) - 2 rate P >= 0 in exact rationals for the "
                          "exact Jacobian A_i of every piece active at x*",
                   "pieces": labels})
    if exact_ok:
        return result("linearization", Verdict.PROVED,
                      f"x* = {where} is exponentially stable for w = 0, "
                      f"{_scope(cert_loop, local)}: "
                      f"x* lies on a kink where {k} pieces are active ({labels}), and "
                      f"V = x'Px is a common quadratic Lyapunov function of the {k} pieces: "
                      f"A_i'P + PA_i <= -2 rate P for every piece Jacobian A_i, decay rate "
                      f"{lmi.rate:.6g}, re-verified in exact arithmetic at every piece",
                      metrics, evidence)
    if cert_loop.equilibrium:  # the cone argument needs x* exactly on the kink
        for piece, a in zip(local.pieces, jacobians, strict=True):
            found = invariant_instability(piece, a, cert_loop.states)
            if found is not None:
                direction = ", ".join(f"{v:.4g}" for v in found.direction)
                return result(
                    "linearization", Verdict.FALSIFIED,
                    f"unstable: x* = {where} (an exact equilibrium, w = 0) lies on a kink "
                    f"where {k} pieces are active ({labels}); on the piece [{piece.label}] "
                    f"the Jacobian has the real, simple eigenvalue {found.value:.6g} > 0, "
                    f"right of every other (exact), whose eigenvector ({direction}) points "
                    f"strictly into that piece: the piece's strong unstable manifold along "
                    f"it lies where the loop is that piece, an orbit of the loop leaving x* "
                    f"from arbitrarily close", {**metrics, "eigenvalue": found.value},
                    evidence)
    return result("linearization", Verdict.INCONCLUSIVE,
                  f"x* = {where} lies on a kink where {k} pieces are active ({labels}): "
                  f"{_why_undecided(local.pieces, jacobians, lmi.reason, exact_ok)}",
                  metrics, evidence)


def _why_undecided(pieces: tuple[LocalPiece, ...], jacobians: list[sp.Matrix],
                   lmi_reason: str, exact_ok: bool) -> str:
    """Why neither a common V nor an instability proof was found, in words."""
    hurwitz = [stability(a).stable if rational_matrix(a) is not None else None
               for a in jacobians]
    unstable = [p.label for p, a in zip(pieces, jacobians, strict=True)
                if rational_matrix(a) is not None and unstable_eigenvalues(a) > 0]
    lmi = lmi_reason or ("the LMI solution does not hold exactly for the exact piece "
                         "Jacobians" if not exact_ok else "")
    if all(hurwitz):
        return (f"every piece's Jacobian is Hurwitz, but no common quadratic Lyapunov "
                f"function was found ({lmi}); Hurwitz pieces do not imply stability of "
                f"the switched loop")
    if unstable:
        return (f"the piece(s) [{'; '.join(unstable)}] have an eigenvalue in Re s > 0, but "
                f"no instability proof holds for the switched loop (no real, dominant "
                f"unstable eigenvalue whose eigenvector points into its own piece), and no "
                f"common quadratic Lyapunov function exists for an unstable piece")
    return (f"no common quadratic Lyapunov function was found ({lmi}), and not every "
            f"piece is decided Hurwitz")


def _scope(cert_loop: CertLoop, local: LocalPieces) -> str:
    """Globally when the loop is piecewise linear with every kink at x*: every piece and
    every condition linear and homogeneous in ξ = x − x*, every kink active at x*; then
    each piece is the loop on a whole cone, and V decreases on all of them."""
    origin = {s: sp.S.Zero for s in cert_loop.states}

    def homogeneous_linear(e: sp.Expr) -> bool:
        return (is_polynomial(e, cert_loop.states)
                and sp.Poly(e, *cert_loop.states).total_degree() <= 1
                and as_expr(e).xreplace(origin) == 0)

    if (cert_loop.equilibrium and local.all_active
            and all(homogeneous_linear(e) for p in local.pieces for e in (*p.rhs,
                                                                        *p.conditions))):
        return "globally: the loop is piecewise linear, with every kink at x*"
    return "locally (every piece's Jacobian, at the kink x*)"

