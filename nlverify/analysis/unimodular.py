"""Unimodularity of M: stable, bijective, with a stable inverse (docs/mathematics.md §3).

Bijectivity: M⁻¹(M(y)) = y and M(M⁻¹(z)) = z, symbolically where sympy can simplify the
compositions, and on samples (relative residuals). Stability of an algebraic map: a map
continuous on all of Rⁿ sends bounded sets to bounded sets, so M and M⁻¹ are stable when
sympy finds no point where they are undefined or discontinuous.
"""

from __future__ import annotations

from collections.abc import Sequence

import mpmath
import numpy as np
import sympy as sp

from nlverify.analysis.symbolic_bounds import singularities
from nlverify.evidence import UnimodularEvidence
from nlverify.expr.compile import compile_vector
from nlverify.model.system import AlgebraicMap
from nlverify.verdicts import Finding, Verdict

_SIMPLIFY_LIMIT = 150  # count_ops above which simplify() is not attempted (too slow)
_DIGITS = 50  # precision of the re-check of residuals above the tolerance
_RECHECK_LIMIT = 4000  # at most this many points re-evaluated at that precision


def _is_identity(composed: Sequence[sp.Expr], symbols: Sequence[sp.Symbol]) -> bool:
    for expr, s in zip(composed, symbols, strict=True):
        difference = expr - s
        if sp.count_ops(difference) > _SIMPLIFY_LIMIT or sp.simplify(difference) != 0:
            return False
    return True


def _points(rng: np.random.Generator, n: int, samples: int, radius: float) -> np.ndarray:
    uniform = rng.uniform(-radius, radius, size=(samples // 2, n))
    small = 10.0 ** rng.uniform(-3, np.log10(radius), size=(samples - samples // 2, n))
    return np.vstack([uniform, small * rng.choice([-1.0, 1.0], size=small.shape)])


def _residual(first: AlgebraicMap, second: AlgebraicMap, points: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
    """Relative residual |second(first(p)) − p| / (1 + |p|) per point (inf if not finite)."""
    a = compile_vector(first.outputs, first.inputs)
    b = compile_vector(second.outputs, second.inputs)
    with np.errstate(all="ignore"):
        back = b(*a(*points.T)).T
        residual = np.max(np.abs(back - points) / (1.0 + np.abs(points)), axis=1)
    return np.where(np.isfinite(residual), residual, np.inf), back


def _precise_residual(first: AlgebraicMap, second: AlgebraicMap, points: np.ndarray
                      ) -> np.ndarray:
    """The residual of :func:`_residual` at 50 significant digits (mpmath), to tell a wrong
    inverse from rounding: Cardano's formula for y + y³ cancels catastrophically in double
    precision at large negative z although it is exact."""
    a = sp.lambdify(list(first.inputs), list(first.outputs), modules="mpmath")
    b = sp.lambdify(list(second.inputs), list(second.outputs), modules="mpmath")
    out = np.full(len(points), np.inf)
    with mpmath.workdps(_DIGITS):
        for k, point in enumerate(points):
            try:
                p = [mpmath.mpf(float(x)) for x in point]
                back = b(*a(*p))
                if any(isinstance(q, mpmath.mpc) and q.imag != 0 for q in back):
                    continue  # complex: not a real inverse there
                out[k] = max(float(abs(q - x) / (1 + abs(x))) for q, x in zip(back, p,
                                                                             strict=True))
            except (TypeError, ValueError, ZeroDivisionError, ArithmeticError):
                continue  # not evaluable at high precision: the double-precision value stands
    return out


def _recheck(first: AlgebraicMap, second: AlgebraicMap, points: np.ndarray,
             residual: np.ndarray, tolerance: float) -> int:
    """Replace (in place) the residuals above ``tolerance`` by their 50-digit values where
    those are smaller; returns how many points were re-evaluated."""
    # only finite residuals: a NaN in double precision is a point outside the real domain
    bad = np.flatnonzero(np.isfinite(residual) & (residual > tolerance))[:_RECHECK_LIMIT]
    if bad.size:
        precise = _precise_residual(first, second, points[bad])
        residual[bad] = np.minimum(residual[bad], precise)
    return int(bad.size)


def check_unimodular(M: AlgebraicMap, M_inverse: AlgebraicMap, *, samples: int = 2000,
                     radius: float = 100.0, tolerance: float = 1e-8, seed: int = 0
                     ) -> Finding:
    """The unimodularity verdict of M with its (given or computed) inverse.

    Example
    -------
    >>> y, z = sp.Symbol("y", real=True), sp.Symbol("z", real=True)
    >>> M = AlgebraicMap("M", (y,), (y + sp.tanh(y),))
    >>> str(check_unimodular(M, AlgebraicMap("M_inverse", (z,), (z,))).verdict)
    'falsified'
    """
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x0DD]))
    n = len(M.inputs)
    ys, zs = _points(rng, n, samples, radius), _points(rng, n, samples, radius)
    left, _ = _residual(M, M_inverse, ys)  # M⁻¹(M(y)) − y
    right, _ = _residual(M_inverse, M, zs)  # M(M⁻¹(z)) − z
    rechecked = (_recheck(M, M_inverse, ys, left, tolerance)
                 + _recheck(M_inverse, M, zs, right, tolerance))
    sing = [f"M: {s}" for e in M.outputs for s in singularities(e, M.inputs)]
    sing += [f"M⁻¹: {s}" for e in M_inverse.outputs for s in singularities(e, M_inverse.inputs)]
    worst = float(max(left.max(), right.max()))
    metrics = {"max_relative_residual": worst, "samples": float(2 * samples), "radius": radius}
    evidence = UnimodularEvidence(singularities=sing, rechecked=rechecked,
                                  rechecked_digits=_DIGITS)
    if sing or not np.isfinite(worst):
        reason = sing[0] if sing else "M or M⁻¹ is not finite at some sample"
        return Finding(Verdict.INCONCLUSIVE, f"cannot tell whether M is unimodular: {reason}",
                       metrics, evidence.model_copy(update={"reason": reason}))
    if worst > tolerance:
        side, res, pts = ("M⁻¹(M(y)) != y", left, ys) if left.max() >= right.max() else \
            ("M(M⁻¹(z)) != z", right, zs)
        k = int(np.argmax(res))
        return Finding(Verdict.FALSIFIED,
                       f"M is not bijective with this inverse: {side} at "
                       f"{np.round(pts[k], 6).tolist()} (relative residual {res[k]:.2e})",
                       metrics, evidence.model_copy(update={"witness": pts[k].tolist()}))
    exact = _is_identity([e.xreplace(dict(zip(M.inputs, M_inverse.outputs, strict=True)))
                          for e in M.outputs], M_inverse.inputs) and _is_identity(
        [e.xreplace(dict(zip(M_inverse.inputs, M.outputs, strict=True)))
         for e in M_inverse.outputs], M.inputs)
    evidence = evidence.model_copy(update={"symbolic_inverse": exact})
    if exact:
        return Finding(Verdict.PROVED,
                       "M is unimodular: M⁻¹(M(y)) = y and M(M⁻¹(z)) = z symbolically, and "
                       "both are continuous on all of Rⁿ, hence stable", metrics, evidence)
    metrics["rule_of_three"] = 3.0 / (2 * samples)
    return Finding(Verdict.NO_COUNTEREXAMPLE,
                       f"M is unimodular on the evidence: both compositions are the identity on "
                       f"{2 * samples} samples in |y| <= {radius:g} (max relative residual "
                       f"{worst:.1e}); M and M⁻¹ are continuous", metrics, evidence)
