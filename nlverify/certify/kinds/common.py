"""Shared pieces of the certificate kinds: the check result, its evidence, V, x* and the
disturbance box as text."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import sympy as sp

from nlverify.certify import exact
from nlverify.certify.loop import CertLoop
from nlverify.evidence import CertificateEvidence
from nlverify.verdicts import CheckResult, Verdict

CHECK = "lyapunov"


def result(target: str, verdict: Verdict, summary: str, metrics: Mapping[str, float],
            evidence: CertificateEvidence) -> CheckResult:
    return CheckResult(CHECK, target, verdict, summary,
                       {k: float(v) for k, v in metrics.items()}, evidence)


def certificate(**fields: Any) -> CertificateEvidence:
    """Certificate evidence; every program here is solved by Clarabel through cvxpy."""
    return CertificateEvidence(solver="CLARABEL", **fields)


def box_text(cert_loop: CertLoop) -> str:
    """The disturbance box in words (|u1| <= 1, ...)."""
    box = ", ".join(f"|{w.name}| <= {float(b):g}"
                    for w, b in zip(cert_loop.w, cert_loop.w_bound, strict=True))
    return box or "initial state (no free disturbance)"


def point_text(cert_loop: CertLoop) -> str:
    return "(" + ", ".join(f"{n} = {float(c):.6g}" for n, c in
                           zip(cert_loop.names, cert_loop.center, strict=True)) + ")"


def quadratic_text(P: np.ndarray | exact.RationalMatrix, cert_loop: CertLoop) -> str:
    """V as text, in the loop's own coordinates."""
    p = np.asarray(exact.to_float(P) if isinstance(P, list) else P)
    shifted = [sp.Symbol(n) - sp.Float(float(c), 8) if c else sp.Symbol(n)
               for n, c in zip(cert_loop.names, cert_loop.center, strict=True)]
    x = sp.Matrix(shifted)
    v = sp.expand((x.T * sp.Matrix(np.round(p, 8)) * x)[0]).evalf(6)
    # whole coefficients (to the 6 digits shown) without ".0": V = x**2, not 1.0*x**2
    return str(v.xreplace({f: sp.Integer(round(f)) for f in v.atoms(sp.Float)
                           if abs(f - round(f)) <= 1e-6 * max(1.0, abs(float(f)))}))
