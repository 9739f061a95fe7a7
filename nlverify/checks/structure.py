"""The ``structure`` check: well-posedness, the inverse of M, and the closed-loop poles.

Poles are those of S(P, C_P) for an undo design with an LTI C_P, and otherwise those of
the whole loop when it is linear time-invariant (a linear plant under an LTI controller).
"""

from __future__ import annotations

import numpy as np
import sympy as sp
from pydantic import BaseModel

from nlverify.analysis.sampled_loop import sampled_loop_or_error
from nlverify.checks.registry import RunContext, register
from nlverify.evidence import InverseEvidence, LoopEvidence, PolesEvidence
from nlverify.expr.compile import compile_vector
from nlverify.expr.functions import kinks
from nlverify.model.lti import StateSpaceMatrices, feedback_matrix
from nlverify.model.newton import numeric_inverses
from nlverify.model.stability import Stability, stability
from nlverify.model.system import System, T
from nlverify.spec.options import CheckOptions
from nlverify.verdicts import CheckResult, Verdict


class StructureOptions(CheckOptions):
    """``samples``: random points for the M(M⁻¹(z)) = z test; ``radius``: their box."""

    samples: int = 2000
    radius: float = 100.0
    tolerance: float = 1e-9


class StructureCheck:
    name = "structure"
    description = ("well-posedness, M(M^-1(z)) = z on samples, closed-loop poles of "
                   "S(P, C_P) or of a linear loop")
    Options: type[BaseModel] = StructureOptions

    def accepts(self, system: System, options: StructureOptions) -> str | None:
        return None

    def run(self, system: System, options: StructureOptions, context: RunContext
            ) -> list[CheckResult]:
        loop = system.loop
        # absent channels are signals of bound 0: say how many the spec admits
        admitted = int(np.count_nonzero(loop.w_bound) +
                       np.count_nonzero(loop.generated_initial_bound))
        poles: list[CheckResult] = []
        s = system.structure
        if s is not None and isinstance(s.C_P, StateSpaceMatrices):
            poles.append(_poles_result("S(P, C_P)", stability(feedback_matrix(s.P, s.C_P))))
        skipped = ""
        if system.sampling is not None:
            rate, method = float(system.sampling.rate_hz), str(system.sampling.method)
            sampled = sampled_loop_or_error(system, rate, method)
            if sampled.matrix is None:
                skipped = (f"sampled-loop poles not computed ({rate:g} Hz, {method}): "
                           f"{sampled.reason}")
            else:
                poles.append(_poles_result("sampled loop poles",
                                           stability(sampled.matrix, "discrete"),
                                           {"rate_hz": rate, "method": method}))
        elif not poles:
            A = _linear_loop_matrix(system)
            if A is None:
                skipped = ("closed-loop poles not computed: the loop is not linear "
                           "time-invariant")
            else:
                poles.append(_poles_result("loop poles", stability(A)))
        results = [CheckResult(
            "structure", "loop", Verdict.PROVED,
            f"well posed: {len(loop.states)} states, {len(loop.w)} disturbance signals "
            f"({admitted} admitted by the spec's bounds), no algebraic loop"
            + (f"; {skipped}" if skipped else ""),
            metrics={"n_states": len(loop.states), "n_disturbances": len(loop.w),
                     "n_admitted": admitted},
            evidence=LoopEvidence(states=list(loop.state_names),
                                  disturbances=list(loop.w_names),
                                  controller=system.controller_form,
                                  poles_not_computed=skipped),
        )]
        if s is not None and not s.M_is_identity:
            results.append(_inverse_residual(system, options, context.seed))
        return results + poles


def _linear_loop_matrix(system: System) -> sp.Matrix | None:
    """A of x' = A x + B w + b(t) when the continuous loop is LTI in its own states, else None
    (exact: the loop's coefficients are rationals).

    Generated disturbance states (d' = -d) are inputs to the loop, not part of it.
    """
    loop = system.loop
    own = [i for i in range(len(loop.states)) if i not in loop.generated_states]
    if not own:
        return None
    x = sp.Matrix([loop.states[i] for i in own])
    varying = {*loop.states, *loop.w, T}
    # a kink in the states (max, sat, abs, ...) is no linear term, whatever its derivative
    if any(k.free_symbols & set(loop.states) for i in own for k in kinks(loop.rhs[i])):
        return None
    jacobian = sp.Matrix([loop.rhs[i] for i in own]).jacobian(x)
    if any(entry.free_symbols & varying for entry in jacobian):
        return None
    return jacobian


def _inverse_residual(system: System, options: StructureOptions, seed: int) -> CheckResult:
    s = system.structure
    assert s is not None
    z = s.M_inverse.inputs
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x5EED]))
    points = rng.uniform(-options.radius, options.radius, size=(options.samples, len(z)))
    inverse = compile_vector(s.M_inverse.outputs, z)
    forward = compile_vector(s.M.outputs, s.M.inputs)
    with np.errstate(all="ignore"):
        y = inverse(*points.T)
        back = forward(*y).T
    scale = 1.0 + np.abs(points)
    residual = np.abs(back - points) / scale
    finite = np.isfinite(residual).all(axis=1)
    worst = float(np.max(residual[finite])) if finite.any() else float("inf")
    metrics = {"max_relative_residual": worst, "samples": options.samples,
               "non_finite": int((~finite).sum())}
    # a numeric M^-1 on a jumping M: Newton's method does not apply, the samples decide
    caveat = "".join(f"; {inv.caveat}" for inv in numeric_inverses(s.M_inverse.outputs)
                     if inv.caveat)
    if finite.all() and worst <= options.tolerance:
        return CheckResult("structure", "M", Verdict.PROVED,
                           f"M(M^-1(z)) = z on {options.samples} samples in "
                           f"|z| <= {options.radius:g} (max relative residual {worst:.1e})"
                           f"{caveat}", metrics=metrics, evidence=InverseEvidence())
    if not finite.all():  # no real preimage there (exp: z <= 0), or the inverse overflowed
        k = int(np.flatnonzero(~finite)[0])
        return CheckResult("structure", "M", Verdict.FALSIFIED,
                           f"M^-1(z) is not finite (no real preimage) at "
                           f"z = {np.round(points[k], 6).tolist()}: {int((~finite).sum())} "
                           f"of {options.samples} samples in |z| <= {options.radius:g}, so "
                           f"M is not onto (not unimodular){caveat}",
                           metrics=metrics, evidence=InverseEvidence(z=points[k].tolist()))
    k = int(np.argmax(residual.max(axis=1)))
    return CheckResult("structure", "M", Verdict.FALSIFIED,
                       f"M(M^-1(z)) != z: relative residual {residual[k].max():.2e} at "
                       f"z = {np.round(points[k], 6).tolist()}{caveat}",
                       metrics=metrics, evidence=InverseEvidence(z=points[k].tolist()))


def _poles_result(target: str, verdict: Stability, setting: dict[str, float | str] | None = None
                  ) -> CheckResult:
    """``proved`` when the exact Routh–Hurwitz (or, sampled, Schur) test passes; else
    ``falsified``: not asymptotically stable is then exact too, with no margin to tune."""
    poles = verdict.poles
    evidence = PolesEvidence(
        poles=[[float(p.real), float(p.imag)] for p in poles], domain=verdict.domain,
        test="Routh-Hurwitz on the exact characteristic polynomial" + (
            " after z = (1 + s)/(1 - s)" if verdict.domain == "discrete" else ""),
        rate_hz=None if setting is None else float(setting["rate_hz"]),
        method=None if setting is None else str(setting["method"]))
    key = "spectral_abscissa" if verdict.domain == "continuous" else "spectral_radius"
    metrics = {key: verdict.abscissa, "relative_margin": verdict.margin,
               "n_poles": int(poles.size)}
    if verdict.unstable is not None:
        metrics["n_unstable"] = verdict.unstable
    # the poles themselves in full precision, also where --json leaves the evidence out
    for k, p in enumerate(poles, start=1):
        metrics[f"pole{k}_re"], metrics[f"pole{k}_im"] = float(p.real), float(p.imag)
    listed = ", ".join(f"{p.real:.4g}{p.imag:+.4g}j" if abs(p.imag) > 1e-12 * abs(p)
                       else f"{p.real:.4g}" for p in poles)
    where = ("" if setting is None else
             f" at {setting['rate_hz']:g} Hz ({setting['method']}), |z| up to "
             f"{verdict.abscissa:.6g}")
    if verdict.stable:
        return CheckResult("structure", target, Verdict.PROVED,
                           f"stable{where}: closed-loop poles {listed}", metrics, evidence)
    region = "in |z| > 1" if verdict.domain == "discrete" else "in Re s > 0"
    why = (f"{verdict.unstable} pole(s) {region}" if verdict.unstable else
           f"a pole on the {'unit circle' if verdict.domain == 'discrete' else 'imaginary axis'}"
           " or beyond it (not asymptotically stable)")
    return CheckResult("structure", target, Verdict.FALSIFIED,
                       f"not stable{where}: {why}; closed-loop poles {listed}", metrics,
                       evidence)


register(StructureCheck())
