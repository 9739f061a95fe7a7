"""Controller forms of the spec as symbolic blocks over the measured signals ŷ and r.

LTI forms and ``map`` act on e = r − ŷ (r on the first measured signal); ``undo`` is
C = C_P M + F; the feedback-linearization structures are derived from the plant itself,
with the parameters the controller assumes (``estimate``) substituted into its copy.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import sympy as sp

from nlverify.errors import ModelError
from nlverify.expr.parse import Namespace, exact
from nlverify.model.linearize import Linearization, linearize
from nlverify.model.lti import StateSpaceMatrices, rational_matrix
from nlverify.model.system import AlgebraicMap, Block, LStructure, R, T
from nlverify.spec.models import (
    LINEARIZING_FORMS,
    LTI,
    LTI_FORMS,
    Controller,
    Linearizing,
    ModelFollower,
    Observer,
    Operator,
    StateFeedback,
)
from nlverify.spec.yamlsafe import Path

if TYPE_CHECKING:
    from nlverify.model.build import SpecContext


@dataclasses.dataclass(frozen=True)
class BuiltController:
    """A controller block plus what the rest of the system needs to know of it."""

    block: Block
    yhat: tuple[sp.Symbol, ...]
    measured: tuple[sp.Expr, ...]
    lti: StateSpaceMatrices | None
    maps: tuple[AlgebraicMap, ...]
    C_P: StateSpaceMatrices | AlgebraicMap | None = None


@dataclasses.dataclass
class _Parts:
    """Accumulates controller states, initial values and dynamics as sub-blocks are added."""

    states: list[sp.Symbol] = dataclasses.field(default_factory=list)
    x0: list[float] = dataclasses.field(default_factory=list)
    dynamics: list[sp.Expr] = dataclasses.field(default_factory=list)

    def add_lti(self, ctx: SpecContext, m: StateSpaceMatrices, inputs: list[sp.Expr],
                prefix: str) -> list[sp.Expr]:
        """Append x' = A x + B in; return the outputs C x + D in."""
        xs = list(ctx.fresh_series(prefix, m.n_states))
        X, U = sp.Matrix(xs), sp.Matrix(inputs)
        if m.n_states:
            xdot = rational_matrix(m.A) @ X + rational_matrix(m.B) @ U
            self.states += xs
            self.x0 += [0.0] * m.n_states
            self.dynamics += list(xdot)
            out = rational_matrix(m.C) @ X + rational_matrix(m.D) @ U
        else:
            out = rational_matrix(m.D) @ U
        return [sp.expand(e) for e in out]

    def block(self, outputs: list[sp.Expr]) -> Block:
        return Block(tuple(self.states), tuple(self.x0), tuple(self.dynamics), tuple(outputs))


def _meas_symbols(ctx: SpecContext, names: tuple[str, ...]) -> tuple[sp.Symbol, ...]:
    return tuple(ctx.fresh(f"{n}_meas") for n in names)


def build_controller(ctx: SpecContext, spec: Controller, plant: Block,
                     u: tuple[sp.Symbol, ...], output_names: tuple[str, ...],
                     structure: LStructure | None, base: Namespace,
                     taken: dict[str, Path]) -> BuiltController:
    """Build the controller block of the spec's controller form."""
    path: Path = ("controller", spec.form)
    form = spec.form
    if form in LINEARIZING_FORMS:
        return _linearizing(ctx, getattr(spec, form), form, plant, u, base, path)
    yhat = _meas_symbols(ctx, output_names)
    measured = plant.outputs
    names = {n: s for n, s in zip(output_names, yhat, strict=True)}
    e = [R - yhat[0], *(-s for s in yhat[1:])]
    ns = base.with_names({**names, "r": R, "t": T, "e": e[0]})
    parts = _Parts()
    if form in LTI_FORMS:
        m = ctx.realize(spec, ("controller",), n_channels=len(yhat))
        _check_io(ctx, m, len(yhat), len(u), ("controller",))
        out = parts.add_lti(ctx, m, e, "xc")
        return BuiltController(parts.block(out), yhat, measured, m, ())
    if form == "map":
        out = list(ctx.exprs(spec.map, path, ns))  # type: ignore[arg-type]
        _count(ctx, out, len(u), path)
        return BuiltController(parts.block(out), yhat, measured, None,
                               (AlgebraicMap("controller", yhat, tuple(out), "the control law"),))
    if form == "ode":
        ode = spec.ode
        assert ode is not None
        xc = {n: ctx.name(n, (*path, "states", n), taken) for n in ode.states}
        ns_c = ns.with_names(xc)
        if set(ode.dynamics) != set(ode.states):
            raise ctx.fail("give one dynamics entry per controller state", (*path, "dynamics"))
        parts.states = list(xc.values())
        parts.x0 = list(ode.states.values())
        parts.dynamics = [ctx.expr(ode.dynamics[n], (*path, "dynamics", n), ns_c) for n in xc]
        out = list(ctx.exprs(ode.output, (*path, "output"), ns_c))
        _count(ctx, out, len(u), (*path, "output"))
        return BuiltController(parts.block(out), yhat, measured, None, ())
    assert form == "undo" and spec.undo is not None
    if structure is None:
        raise ctx.fail("the undo design C = C_P M + F needs a plant of class L(M, P, F)", path)
    return _undo(ctx, spec.undo.C_P, structure, yhat, measured, base, path, parts)


def _check_io(ctx: SpecContext, m: StateSpaceMatrices, n_in: int, n_out: int, path: Path
              ) -> None:
    if m.n_inputs != n_in or m.n_outputs != n_out:
        raise ctx.fail(f"the controller must map {n_in} measured signal(s) to {n_out} "
                       f"input(s); it is {m.n_outputs}x{m.n_inputs}", path)


def _count(ctx: SpecContext, out: list[sp.Expr], n: int, path: Path) -> None:
    if len(out) != n:
        raise ctx.fail(f"the controller must give {n} output(s), one per plant input, got "
                       f"{len(out)}", path)


def _undo(ctx: SpecContext, C_P: Operator, s: LStructure, yhat: tuple[sp.Symbol, ...],
          measured: tuple[sp.Expr, ...], base: Namespace, path: Path, parts: _Parts
          ) -> BuiltController:
    y = s.M.inputs
    at_yhat = dict(zip(y, yhat, strict=True))
    r_vec = [R, *([sp.Integer(0)] * (len(y) - 1))]
    M_r = [m.xreplace(dict(zip(y, r_vec, strict=True))) for m in s.M.outputs]
    e = [mr - m.xreplace(at_yhat) for mr, m in zip(M_r, s.M.outputs, strict=True)]
    F = [f.xreplace(at_yhat) for f in s.F.outputs]
    cp_path: Path = (*path, "C_P")
    cp: StateSpaceMatrices | AlgebraicMap
    if C_P.map is not None:
        e_syms = ((sp.Symbol("e", real=True),) if len(e) == 1 else
                  tuple(sp.Symbol(f"e{i + 1}", real=True) for i in range(len(e))))
        clash = next((v.name for v in e_syms if v.name in base.names), None)
        if clash is not None:
            raise ctx.fail(f"C_P.map is written in {', '.join(v.name for v in e_syms)}, but "
                           f"'{clash}' is also a parameter of the spec; rename the parameter",
                           (*cp_path, "map"))
        ns = base.with_names({s_.name: s_ for s_ in e_syms})
        cp_out = list(ctx.exprs(C_P.map, (*cp_path, "map"), ns))
        _count(ctx, cp_out, len(F), (*cp_path, "map"))
        cp = AlgebraicMap("C_P", e_syms, tuple(cp_out), "C_P, the controller for P")
        v = [c.xreplace(dict(zip(e_syms, e, strict=True))) for c in cp_out]
    else:
        cp = ctx.realize(C_P, cp_path, n_channels=len(e))
        _check_io(ctx, cp, len(e), len(F), cp_path)
        v = parts.add_lti(ctx, cp, e, "xcp")
    out = [vi - fi for vi, fi in zip(v, F, strict=True)]
    maps = (cp,) if isinstance(cp, AlgebraicMap) else ()
    return BuiltController(parts.block(out), yhat, measured, None, maps, cp)


def _linearizing(ctx: SpecContext, spec: Linearizing, form: str, plant: Block,
                 u: tuple[sp.Symbol, ...], base: Namespace, path: Path) -> BuiltController:
    if len(u) != 1 or len(plant.outputs) != 1:
        raise ctx.fail(f"{form} needs a single-input single-output plant", path)
    estimate: dict[sp.Symbol, sp.Expr] = {}
    for name, text in spec.estimate.items():
        sym = base.names.get(name)
        if sym is None:
            raise ctx.fail(f"'{name}' is not a parameter of the spec", (*path, "estimate", name))
        estimate[sym] = ctx.expr(text, (*path, "estimate", name), base)
    # The controller's copy of the plant: estimated parameters, unknown disturbances zero.
    free = set().union(*(f.free_symbols for f in plant.dynamics)) - set(plant.states) - set(u)
    unknown = {s: sp.Integer(0) for s in free if s not in base.names.values() and s != T}
    model = {**estimate, **unknown}
    dyn = tuple(f.xreplace(model) for f in plant.dynamics)
    h = plant.outputs[0].xreplace(model)
    try:
        lin = linearize(plant.states, u[0], dyn, h, ctx.fresh_prefix("xi", len(plant.states)))
    except ModelError as exc:
        raise ctx.fail(exc.message, path) from None
    C = ctx.realize(spec.C, (*path, "C"))
    _check_io(ctx, C, 1, 1, (*path, "C"))
    parts = _Parts()
    n = len(plant.states)
    if isinstance(spec, StateFeedback):
        return _state_feedback(ctx, lin, C, plant, parts)
    if isinstance(spec, Observer):
        if len(spec.L) != n:
            raise ctx.fail(f"L must have {n} entries, one per state", (*path, "L"))
        return _observer(ctx, spec, lin, C, plant, u[0], dyn, h, parts)
    assert isinstance(spec, ModelFollower)
    return _model_follower(ctx, spec, lin, C, plant, parts, path)


def _linearizing_law(lin: Linearization, v: sp.Expr, at: dict[sp.Symbol, sp.Expr],
                     in_xi: bool) -> sp.Expr:
    a, b = (lin.a_xi, lin.b_xi) if in_xi else (lin.a, lin.b)
    return (v - a.xreplace(at)) / b.xreplace(at)


def _state_feedback(ctx: SpecContext, lin: Linearization, C: StateSpaceMatrices, plant: Block,
                    parts: _Parts) -> BuiltController:
    # Every state is measured: ŷ = x + u2.
    names = tuple(s.name for s in plant.states)
    yhat = _meas_symbols(ctx, names)
    at = dict(zip(plant.states, yhat, strict=True))
    y_meas = lin.phi[0].xreplace(at)
    (v,) = parts.add_lti(ctx, C, [R - y_meas], "xc")
    law = _linearizing_law(lin, v, at, in_xi=False)
    return BuiltController(parts.block([law]), yhat, plant.states, None, ())


def _cancelled(d: sp.Expr) -> sp.Expr:
    """d with the common factors of its rational parts cancelled, where that pays.

    Only cancellation: sp.simplify also tries trigsimp and factor, which on the
    derivatives of tanh or sin cost tens of seconds and leave the form no shorter.
    Bounded by size (sympy takes no time limit): larger expressions are kept as they are.
    """
    if not d.has(sp.Pow) or d.count_ops() >= 200:
        return d
    cancelled = sp.cancel(sp.together(d))
    return cancelled if sp.count_ops(cancelled) < sp.count_ops(d) else d


def _observer(ctx: SpecContext, spec: Observer, lin: Linearization, C: StateSpaceMatrices,
              plant: Block, u: sp.Symbol, dyn: tuple[sp.Expr, ...], h: sp.Expr, parts: _Parts
              ) -> BuiltController:
    (yhat,) = _meas_symbols(ctx, ("y",))
    n = len(plant.states)
    L = [exact(v) for v in spec.L]
    (v,) = parts.add_lti(ctx, C, [R - yhat], "xc")
    if spec.coordinates == "x":
        est = list(ctx.fresh_series("xhat", n))
        at = dict(zip(plant.states, est, strict=True))
        law = _linearizing_law(lin, v, at, in_xi=False)
        innovation = yhat - h.xreplace(at)
        dynamics = [f.xreplace(at).xreplace({u: law}) + li * innovation
                    for f, li in zip(dyn, L, strict=True)]
    else:
        est = list(ctx.fresh_series("xihat", n))
        at = dict(zip(lin.xi, est, strict=True))
        law = _linearizing_law(lin, v, at, in_xi=True)
        innovation = yhat - est[0]
        # xi' = A xi + B (a_xi + b_xi u) + L (ŷ − xi_1): with the law, the last row is v.
        chain = [*est[1:], lin.a_xi.xreplace(at) + lin.b_xi.xreplace(at) * law]
        dynamics = [c + li * innovation for c, li in zip(chain, L, strict=True)]
    parts.states += est
    parts.x0 += [0.0] * n
    parts.dynamics += [_cancelled(d) for d in dynamics]
    return BuiltController(parts.block([law]), (yhat,), plant.outputs, None, ())


def _model_follower(ctx: SpecContext, spec: ModelFollower, lin: Linearization,
                    C: StateSpaceMatrices, plant: Block, parts: _Parts, path: Path
                    ) -> BuiltController:
    (yhat,) = _meas_symbols(ctx, ("y",))
    n = len(plant.states)
    xm = list(ctx.fresh_series("xim", n))
    C_P = C if spec.C_P == "same_as_C" else ctx.realize(spec.C_P, (*path, "C_P"))
    if isinstance(spec.C_P, LTI):
        _check_io(ctx, C_P, 1, 1, (*path, "C_P"))
    (v_m,) = parts.add_lti(ctx, C, [R - xm[0]], "xc")
    at = dict(zip(lin.xi, xm, strict=True))
    u_m = _linearizing_law(lin, v_m, at, in_xi=True)
    parts.states += xm
    parts.x0 += [0.0] * n
    parts.dynamics += [*xm[1:], v_m]
    (feedback,) = parts.add_lti(ctx, C_P, [xm[0] - yhat], "xcp")
    return BuiltController(parts.block([u_m + feedback]), (yhat,), plant.outputs, None, ())
