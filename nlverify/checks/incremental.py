"""The ``incremental`` check: incremental stability of the design's maps, unimodularity of
M, and the Lemma 10 / Theorem 13 / Fact 12 verdict for undo designs
(docs/mathematics.md §10.2-10.3)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import sympy as sp
from pydantic import BaseModel, Field, ValidationInfo, field_validator

from nlverify.analysis.dynamic import DynamicPlan, StiffError, paired_simulation
from nlverify.analysis.dynamic_verdict import METHOD, judge_dynamic, linear_verdict
from nlverify.analysis.growth_table import DEFAULT_DELTAS, DEFAULT_RADII, SamplingPlan
from nlverify.analysis.linear_gain import linear_block
from nlverify.analysis.map_verdict import analyse_map
from nlverify.analysis.theory import undo_theory
from nlverify.analysis.unimodular import check_unimodular
from nlverify.checks.registry import RunContext, register
from nlverify.errors import UsageError
from nlverify.evidence import GrowthEvidence
from nlverify.model.adaptive import NOT_INCREMENTAL, AdaptiveLoop
from nlverify.model.system import AlgebraicMap, R, System, T
from nlverify.spec.options import CheckOptions
from nlverify.verdicts import CheckResult, Finding, Verdict

CONTROLLER = "controller"
UNIMODULAR = "unimodular(M)"
THEORY = "theory"
IDENTITY = Finding(Verdict.PROVED, "identity")


class IncrementalOptions(CheckOptions):
    """Radii R and deviations δ of the ω(δ, R) table, sampling effort, maps to analyse.

    ``maps``: names of maps to analyse (default: all of M, M_inverse, F, C_P, controller
    maps, user functions, and the controller when it has states). ``horizon``: how long the
    paired simulations of a dynamic controller run, and the range [0, horizon] of t over
    which a time-varying algebraic map (one with t or r(t)) is sampled. The radii bound
    only the sampled table: an algebraic map's verdict rests on sympy proofs valid for
    every radius, and a table growing up to its largest radius without one is
    inconclusive (docs/mathematics.md §10.2).
    """

    radii: list[float] = Field(default_factory=lambda: list(DEFAULT_RADII), min_length=2)
    deltas: list[float] = Field(default_factory=lambda: list(DEFAULT_DELTAS), min_length=1)
    samples: int = Field(4000, ge=16, le=1_000_000)
    refine: int = Field(6, ge=0, le=100)
    maps: list[str] | None = None
    horizon: float = Field(20.0, gt=0)
    steps: int = Field(2000, ge=10, le=1_000_000)
    unimodular_samples: int = Field(2000, ge=10)
    unimodular_radius: float = Field(100.0, gt=0)

    @field_validator("radii", "deltas")
    @classmethod
    def _positive(cls, values: list[float], info: ValidationInfo) -> list[float]:
        if any(not v > 0 for v in values):
            raise ValueError("every value must be a positive number")
        # the growth fit reads the radii in increasing order, and a repeated radius has
        # no slope to give (R = 5, 5 made the identity look like R^0.72)
        distinct = sorted(set(values))
        if info.field_name == "radii" and len(distinct) < 2:
            raise ValueError("give at least two different radii")
        return distinct


def _fixed_values(system: System, m: AlgebraicMap) -> dict[sp.Symbol, sp.Expr]:
    """Values for the symbols of a map that are not its inputs: r is the reference r(t)
    (which may leave the time t in the map), any other symbol 0."""
    free = set().union(*(o.free_symbols for o in m.outputs)) - set(m.inputs) - {T}
    return {s: system.reference if s == R else sp.Integer(0) for s in free}


def analysable_maps(system: System) -> list[AlgebraicMap]:
    """The algebraic maps of the design, without M⁻¹ when M is the identity."""
    s = system.structure
    skip = {"M_inverse"} if s is not None and s.M_is_identity else set()
    return [m for m in system.maps if m.name not in skip]


def available_targets(system: System) -> list[str]:
    names = [m.name for m in analysable_maps(system)]
    if system.controller.states:
        names.append(CONTROLLER)
    return names


class IncrementalCheck:
    name = "incremental"
    description = ("incremental stability of M, F, C_P and the controller (ω(δ, R) growth), "
                   "unimodularity of M, Lemma 10 / Theorem 13 verdict")
    Options: type[BaseModel] = IncrementalOptions

    def accepts(self, system: System, options: IncrementalOptions) -> str | None:
        if AdaptiveLoop.of(system) is not None:
            return NOT_INCREMENTAL
        targets = available_targets(system)
        unknown = [n for n in options.maps or () if n not in targets]
        if unknown:
            raise UsageError(f"no map named '{unknown[0]}' in this design (maps: "
                             f"{', '.join(targets) or 'none'})")
        if not system.maps and not system.controller.states:
            return "this design has no algebraic map and no controller states"
        return None

    def run(self, system: System, options: IncrementalOptions, context: RunContext
            ) -> list[CheckResult]:
        targets = available_targets(system)
        wanted = options.maps if options.maps is not None else targets
        plan = SamplingPlan(tuple(options.radii), tuple(options.deltas), options.samples,
                            options.refine, context.seed)
        steps = len(wanted) + 1
        findings: dict[str, Finding] = {}
        for k, m in enumerate(m for m in analysable_maps(system) if m.name in wanted):
            fixed = _fixed_values(system, m)
            outputs = tuple(o.xreplace(fixed) for o in m.outputs)
            # A map that varies with t (directly or through r(t)) is judged over the
            # horizon of the analysis: ω is the sup over t in [0, horizon] too.
            varying = ((T, 0.0, options.horizon),) if any(o.has(T) for o in outputs) else ()
            analysis = analyse_map(m.name, m.inputs, outputs, plan,
                                   _scaled(context.progress, k, steps, m.name),
                                   parameters=varying)
            finding = analysis.finding
            if fixed:
                finding = _with_evidence(finding, fixed={s.name: str(v)
                                                         for s, v in fixed.items()})
            findings[m.name] = finding
        if CONTROLLER in wanted and system.controller.states:
            findings[CONTROLLER] = self._controller(system, options, context, steps)
        out = [f.result(self.name, target) for target, f in findings.items()]
        s = system.structure
        unimodular = None
        if options.maps is None and s is not None and not s.M_is_identity:
            unimodular = check_unimodular(s.M, s.M_inverse, samples=options.unimodular_samples,
                                          radius=options.unimodular_radius, seed=context.seed)
            out.append(unimodular.result(self.name, UNIMODULAR))
        if (s is not None and s.C_P is not None and "F" in findings
                and (s.M_is_identity or "M" in findings)):
            theory = undo_theory(system, findings.get("M", IDENTITY), findings["F"], unimodular)
            out.append(theory.result(self.name, THEORY))
        context.progress("incremental done", 1.0)
        return out

    def _controller(self, system: System, options: IncrementalOptions, context: RunContext,
                    steps: int) -> Finding:
        c = system.controller
        reference = {R: system.reference}
        dynamics = [d.xreplace(reference) for d in c.dynamics]
        outputs = [o.xreplace(reference) for o in c.outputs]
        block = linear_block(c.states, dynamics, outputs, system.yhat)
        plan = DynamicPlan(tuple(options.radii), tuple(options.deltas), options.horizon,
                           options.steps, context.seed)
        try:
            table = paired_simulation(c.states, c.x0, dynamics, outputs, system.yhat, plan,
                                      _scaled(context.progress, steps - 2, steps, CONTROLLER))
        except StiffError as exc:
            stiff = Finding(Verdict.INCONCLUSIVE,
                            f"cannot tell: {exc}; shorten the incremental option 'horizon'",
                            {"horizon": options.horizon},
                            GrowthEvidence(inputs=[s.name for s in system.yhat],
                                           method=METHOD, reason=str(exc)))
            # a stiff linear block needs no simulation: A Hurwitz decides, γ = ‖h‖₁
            return stiff if block is None or not block.hurwitz else linear_verdict(
                stiff, block, None)
        result = judge_dynamic(CONTROLLER, system.yhat, table)
        if block is not None and block.hurwitz:
            result = linear_verdict(result, block, table)
        if system.sampling is not None:
            result = _with_evidence(result, note="the controller's continuous-time dynamics "
                                    "were simulated; its sampling is not part of this analysis")
        return result


def _with_evidence(finding: Finding, **fields: object) -> Finding:
    """``finding`` with more fields of its growth evidence set."""
    return dataclasses.replace(finding, evidence=finding.evidence.model_copy(update=fields))


def _scaled(progress: Callable[[str, float], None], k: int, steps: int, name: str
            ) -> Callable[[str, float], None]:
    def report(message: str, fraction: float) -> None:
        progress(f"{name}: {message}", (k + fraction) / steps)

    return report


register(IncrementalCheck())
