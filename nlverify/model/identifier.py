"""The identifier block: Fourier coefficients of a measured periodic signal, estimated
on line as controller states.

The regressor of k harmonics of ω = 2π f0 is φ(t) = [1,] cos ωt, sin ωt, …, cos kωt,
sin kωt; the estimate is ŝ = φᵀc with c(0) = 0 and the fit error ε = s − φᵀc. The
gradient law c' = γ φ ε averages to c̃' = −(γ/2) c̃ (the mean of φφᵀ over a period is
I/2 for the harmonics): the coefficients converge at the rate γ/2 for γ small against ω.
Since φ(t)ᵀφ(τ) = [1 +] Σ cos kω(t − τ), the gradient estimate is w filtered by an LTI
system: the error is ε = s / (1 + γ [1/s +] Σ s/(s² + k²ω²)), notches at the harmonics,
so components of s at other frequencies do not leak into the fitted harmonics.
Recursive least squares c' = P φ ε, P' = λP − P φ φᵀ P gives, for λ = 0, the regularized
least-squares fit c(t) = (P(0)⁻¹ + ∫φφᵀ)⁻¹ ∫φ s. Being states of the controller, every
engine simulates the block and a sampled controller's RK4 step advances it.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import sympy as sp

from nlverify.expr.parse import Namespace, exact
from nlverify.model.system import T
from nlverify.spec.models import Identifier, Sampling
from nlverify.spec.yamlsafe import Path

if TYPE_CHECKING:
    from nlverify.model.build import SpecContext


@dataclasses.dataclass(frozen=True)
class BuiltIdentifier:
    """The estimate φ(t)ᵀc and the states (c, then P's upper triangle for rls)."""

    estimate: sp.Expr
    states: tuple[sp.Symbol, ...]
    dynamics: tuple[sp.Expr, ...]
    x0: tuple[float, ...]


def regressor(spec: Identifier) -> tuple[list[sp.Expr], list[str]]:
    """φ(t) and the names of its coefficients (c0, a1, b1, …, ak, bk)."""
    omega = 2 * sp.pi * exact(spec.fundamental_hz)
    phi: list[sp.Expr] = [sp.Integer(1)] if spec.dc else []
    names = ["c0"] if spec.dc else []
    for k in range(1, spec.harmonics + 1):
        phi += [sp.cos(k * omega * T), sp.sin(k * omega * T)]
        names += [f"a{k}", f"b{k}"]
    return phi, names


def build_identifier(ctx: SpecContext, name: str, spec: Identifier, namespace: Namespace,
                     sampling: Sampling | None, path: Path) -> BuiltIdentifier:
    """The identifier ``name`` as controller states; its signal read in ``namespace``.

    Raises
    ------
    SpecError
        When its highest harmonic reaches the Nyquist frequency of the sampled controller
        (the samples cannot tell it from a lower one), or the signal does not parse.
    """
    if sampling is not None:
        top = spec.harmonics * float(spec.fundamental_hz)
        nyquist = float(sampling.rate_hz) / 2
        if top >= nyquist:
            raise ctx.fail(
                f"harmonic {spec.harmonics} of {spec.fundamental_hz:g} Hz is at {top:g} Hz, "
                f"not below the Nyquist frequency {nyquist:g} Hz of the {sampling.rate_hz:g} "
                "Hz controller; identify fewer harmonics or sample faster",
                (*path, "harmonics"))
    signal = ctx.expr(spec.signal, (*path, "signal"), namespace)
    phi, names = regressor(spec)
    c = [ctx.fresh(f"{name}_{n}") for n in names]
    estimate = sp.Add(*(p * ci for p, ci in zip(phi, c, strict=True)))
    error = signal - estimate
    gain = exact(spec.gain)
    if spec.method == "gradient":
        return BuiltIdentifier(estimate, tuple(c), tuple(gain * p * error for p in phi),
                               (0.0,) * len(c))
    m = len(phi)
    upper = {(i, j): ctx.fresh(f"{name}_P{i + 1}_{j + 1}") for i in range(m)
             for j in range(i, m)}
    P = sp.Matrix(m, m, lambda i, j: upper[(min(i, j), max(i, j))])
    P_phi = P @ sp.Matrix(phi)
    forgetting = exact(spec.forgetting)
    c_dot = [P_phi[i] * error for i in range(m)]
    P_dot = [forgetting * upper[(i, j)] - P_phi[i] * P_phi[j] for (i, j) in upper]
    P0 = [float(spec.gain) if i == j else 0.0 for (i, j) in upper]
    return BuiltIdentifier(estimate, (*c, *upper.values()), (*c_dot, *P_dot),
                           ((0.0,) * m + tuple(P0)))


def build_identifiers(ctx: SpecContext, table: dict[str, Identifier], namespace: Namespace,
                      sampling: Sampling | None, path: Path, taken: dict[str, Path]
                      ) -> tuple[dict[str, sp.Expr], list[BuiltIdentifier]]:
    """Every identifier of a controller: their estimates by name, and the blocks."""
    estimates: dict[str, sp.Expr] = {}
    blocks: list[BuiltIdentifier] = []
    for name, spec in table.items():
        where: Path = (*path, "identifiers", name)
        ctx.name(name, where, taken)
        built = build_identifier(ctx, name, spec, namespace, sampling, where)
        estimates[name] = built.estimate
        blocks.append(built)
    return estimates, blocks
