"""The spec's ``lambda_program`` block, checked and prepared when the system is built:
factors, basis norms, data log or simulation settings, checkpoints and horizon."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

from nlverify.errors import ModelError, SolverError
from nlverify.model.build import field_path
from nlverify.model.lti import realize
from nlverify.model.system import System
from nlverify.spec.models import LTI, LambdaSimulation
from nlverify.spec.yamlsafe import Path as FieldPath
from nlverify.youla.factors import CoprimeFactors, coprime_factors
from nlverify.youla.hinf import HinfNorm, hinf_norm
from nlverify.youla.signals import DataLog, read_csv
from nlverify.youla.transfer import Rational

Fail = Callable[[str, FieldPath, str], Exception]
"""Makes the error for a message at a field path with a hint (``LoadedSpec.error``)."""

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


def _unlocated(message: str, path: FieldPath, hint: str = "") -> Exception:
    return ModelError(message + (f" ({hint})" if hint else ""),
                      field=".".join(str(p) for p in path))


def lambda_setup(system: System, fail: Fail = _unlocated) -> LambdaSetup:
    """Check the system's ``lambda_program`` block and prepare it.

    Raises
    ------
    Exception
        What ``fail`` makes (a located SpecError when building from a spec file).
    """
    block = system.lambda_program
    assert block is not None
    path: FieldPath = ("lambda_program",)
    if len(system.u) != 1 or len(system.yhat) != 1:
        raise fail(f"the λ program is for SISO loops; this plant has {len(system.u)} "
                   f"input(s) and {len(system.yhat)} output(s)", path, "")

    def rational(lti: LTI, where: FieldPath) -> Rational:
        try:
            return Rational.from_state_space(realize(lti, ".".join(map(str, where))))
        except ModelError as exc:
            raise fail(exc.message, field_path(exc.field) or where, "") from None

    P0 = rational(block.P0, (*path, "P0"))
    if block.C0 is not None:
        C0 = rational(block.C0, (*path, "C0"))
    elif system.controller_lti is not None:
        C0 = Rational.from_state_space(system.controller_lti)
    else:
        raise fail("give C0: the spec's controller is not LTI", path,
                   "C0 defaults to the spec's controller only when that is gain, tf, "
                   "zpk or ss")
    try:
        factors = coprime_factors(P0, C0, block.m)
    except ModelError as exc:
        field = exc.field.split(".") if exc.field else list(path)
        if block.C0 is None and field[-1] == "C0":
            field = ["controller"]
        raise fail(exc.message, tuple(field), "") from None
    basis, norms = [], []
    for i, lti in enumerate(block.basis):
        q = rational(lti, (*path, "basis", i))
        try:
            norm = hinf_norm(q)
        except SolverError:
            raise fail(f"Q_c{i + 1} is not stable (poles "
                       f"{[complex(p) for p in q.poles]}); the basis must be stable",
                       (*path, "basis", i), "") from None
        if norm.upper > 1 + NORM_ROUNDING:
            raise fail(f"‖Q_c{i + 1}‖∞ = {norm.lower:.6g} > 1", (*path, "basis", i),
                       f"divide it by {norm.upper:.6g}")
        basis.append(q)
        norms.append(norm)
    data: DataLog | LambdaSimulation
    if block.data.csv is not None:
        file = Path(system.spec_file).parent / block.data.csv
        data = read_csv(file, str(file))
        start, end = float(data.t[0]), float(data.t[-1])
        if abs(start) > 1e-12 * max(1.0, end):
            raise fail(f"the log starts at t = {start:g}; it must start at t = 0 (from "
                       "rest)", (*path, "data", "csv"), "")
    else:
        assert block.data.simulate is not None
        data, end = block.data.simulate, block.data.simulate.horizon
        channels = system.loop.w_names
        for name in data.disturbance:
            if name not in channels:
                raise fail(f"'{name}' is not a free disturbance signal of the loop "
                           f"(those are: {', '.join(channels) or 'none'})",
                           (*path, "data", "simulate", "disturbance", name), "")
    horizon = block.horizon if block.horizon is not None else end
    if horizon > end * (1 + 1e-12):
        raise fail(f"the horizon {horizon:g} lies beyond the end of the data ({end:g})",
                   (*path, "horizon"), "")
    points = (tuple(block.checkpoints) if block.checkpoints is not None else
              tuple(end * q for q in (0.25, 0.5, 0.75, 1.0)))
    for i, t in enumerate(points):
        if t > end * (1 + 1e-12):
            raise fail(f"the checkpoint t = {t:g} lies beyond the end of the data "
                       f"({end:g})", (*path, "checkpoints", i), "")
    return LambdaSetup(factors, tuple(basis), tuple(norms), block.gamma, data,
                       tuple(sorted(points)), horizon)
