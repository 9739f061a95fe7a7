"""The spec's ``lambda_program`` block, checked and prepared when the system is built:
factors, basis norms, data log or simulation settings, checkpoints and horizon."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING

from nlverify.errors import ModelError, SolverError
from nlverify.model.lti import StateSpaceMatrices
from nlverify.spec.models import LambdaProgram, LambdaSimulation
from nlverify.youla.factors import CoprimeFactors, coprime_factors
from nlverify.youla.hinf import HinfNorm, hinf_norm
from nlverify.youla.signals import DataLog, read_csv
from nlverify.youla.transfer import Rational

if TYPE_CHECKING:
    from nlverify.model.build import SpecContext

NORM_ROUNDING = 1e-9  # a basis norm may exceed 1 by this much (rounding), no more


@dataclasses.dataclass(frozen=True, eq=False)
class LambdaSetup:
    """Everything the λ program needs besides the closed loop of the spec's plant."""

    factors: CoprimeFactors
    basis: tuple[Rational, ...]
    basis_norms: tuple[HinfNorm, ...]
    gamma: float
    data: DataLog | LambdaSimulation
    checkpoints: tuple[float, ...]
    horizon: float

    @property
    def budget(self) -> float:
        """The ℓ₁ bound the solver enforces: 1/γ, shrunk where a certified basis norm
        rounds above 1, so that γ Σ |λᵢ| ‖Q_ci‖∞ ≤ 1 holds with the upper bounds."""
        worst = max(1.0, *(n.upper for n in self.basis_norms))
        return (1.0 / self.gamma) / worst * (1 - 1e-9)


def build_setup(ctx: SpecContext, block: LambdaProgram, controller: StateSpaceMatrices | None,
                n_inputs: int, n_outputs: int, channels: tuple[str, ...]) -> LambdaSetup:
    """Check the block and prepare it; every problem is a located spec error.

    ``channels`` are the loop's free disturbance signals (those a simulation may set).
    """
    path = ("lambda_program",)
    if n_inputs != 1 or n_outputs != 1:
        raise ctx.fail(f"the λ program is for SISO loops; this plant has {n_inputs} input(s) "
                       f"and {n_outputs} output(s)", path)
    P0 = Rational.from_state_space(ctx.realize(block.P0, (*path, "P0")))
    if block.C0 is not None:
        C0 = Rational.from_state_space(ctx.realize(block.C0, (*path, "C0")))
    elif controller is not None:
        C0 = Rational.from_state_space(controller)
    else:
        raise ctx.fail("give C0: the spec's controller is not LTI", path,
                       "C0 defaults to the spec's controller only when that is gain, tf, "
                       "zpk or ss")
    try:
        factors = coprime_factors(P0, C0, block.m)
    except ModelError as exc:
        field = exc.field.split(".") if exc.field else list(path)
        if block.C0 is None and field[-1] == "C0":
            field = ["controller"]
        raise ctx.fail(exc.message, tuple(field)) from None
    basis, norms = [], []
    for i, lti in enumerate(block.basis):
        q = Rational.from_state_space(ctx.realize(lti, (*path, "basis", i)))
        try:
            norm = hinf_norm(q)
        except SolverError:
            raise ctx.fail(f"Q_c{i + 1} is not stable (poles "
                           f"{[complex(p) for p in q.poles]}); the basis must be stable",
                           (*path, "basis", i)) from None
        if norm.upper > 1 + NORM_ROUNDING:
            raise ctx.fail(f"‖Q_c{i + 1}‖∞ = {norm.lower:.6g} > 1", (*path, "basis", i),
                           f"divide it by {norm.upper:.6g}")
        basis.append(q)
        norms.append(norm)
    data: DataLog | LambdaSimulation
    if block.data.csv is not None:
        file = Path(ctx.loaded.file).parent / block.data.csv
        data = read_csv(file, str(file))
        start, end = float(data.t[0]), float(data.t[-1])
        if abs(start) > 1e-12 * max(1.0, end):
            raise ctx.fail(f"the log starts at t = {start:g}; it must start at t = 0 (from "
                           "rest)", (*path, "data", "csv"))
    else:
        assert block.data.simulate is not None
        data, end = block.data.simulate, block.data.simulate.horizon
        for name in data.disturbance:
            if name not in channels:
                raise ctx.fail(f"'{name}' is not a free disturbance signal of the loop "
                               f"(those are: {', '.join(channels) or 'none'})",
                               (*path, "data", "simulate", "disturbance", name))
    horizon = block.horizon if block.horizon is not None else end
    if horizon > end * (1 + 1e-12):
        raise ctx.fail(f"the horizon {horizon:g} lies beyond the end of the data ({end:g})",
                       (*path, "horizon"))
    points = (tuple(block.checkpoints) if block.checkpoints is not None else
              tuple(end * q for q in (0.25, 0.5, 0.75, 1.0)))
    for i, t in enumerate(points):
        if t > end * (1 + 1e-12):
            raise ctx.fail(f"the checkpoint t = {t:g} lies beyond the end of the data "
                           f"({end:g})", (*path, "checkpoints", i))
    return LambdaSetup(factors, tuple(basis), tuple(norms), block.gamma, data,
                       tuple(sorted(points)), horizon)
