"""Controller forms of the spec as symbolic blocks over the measured signals ŷ and r.

LTI forms and ``map`` act on e = r − ŷ (r on the first measured signal); ``undo`` is
C = C_P M + F; the feedback-linearization structures are derived from the plant itself,
with the parameters the controller assumes (``estimate``) substituted into its copy.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import TYPE_CHECKING

import sympy as sp

from nlverify.errors import ModelError
from nlverify.expr.parse import Namespace, UserFunction, exact
from nlverify.model.adaptive import build_adaptive
from nlverify.model.identifier import BuiltIdentifier, build_identifiers
from nlverify.model.linearize import Linearization, OutputChain, linearize, output_chain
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
    ODEPlant,
    Operator,
    Sampling,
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
    # named signals of the controller (in ŷ, r and its states) the loop exports
    signals: Mapping[str, tuple[sp.Expr, ...]] = dataclasses.field(default_factory=dict)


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

    def add_identifiers(self, blocks: list[BuiltIdentifier]) -> None:
        for b in blocks:
            self.states += b.states
            self.x0 += b.x0
            self.dynamics += b.dynamics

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
        return _linearizing(ctx, getattr(spec, form), form, plant, u, base, path,
                            _Context(output_names, spec.sampling, taken))
    if form == "adaptive":
        assert spec.adaptive is not None
        xhat = _meas_symbols(ctx, tuple(s.name for s in plant.states))
        return build_adaptive(ctx, spec.adaptive, plant, u, base, path, _Parts(), xhat)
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
        estimates, blocks = build_identifiers(ctx, ode.identifiers, ns_c, spec.sampling,
                                              path, taken)
        ns_c = ns_c.with_names(estimates)
        parts.states = list(xc.values())
        parts.x0 = list(ode.states.values())
        parts.dynamics = [ctx.expr(ode.dynamics[n], (*path, "dynamics", n), ns_c) for n in xc]
        parts.add_identifiers(blocks)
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


@dataclasses.dataclass(frozen=True)
class _Context:
    """What a model follower's identifiers need beside the common inputs: the plant's
    output names (the measured signals they read), the controller's sampling (their
    Nyquist limit) and the names declared so far."""

    output_names: tuple[str, ...]
    sampling: Sampling | None
    taken: dict[str, Path]


def _linearizing(ctx: SpecContext, spec: Linearizing, form: str, plant: Block,
                 u: tuple[sp.Symbol, ...], base: Namespace, path: Path, context: _Context
                 ) -> BuiltController:
    follower = isinstance(spec, ModelFollower)
    # a model follower's further outputs are measurements for its identifiers
    several = follower and bool(spec.identifiers)  # type: ignore[attr-defined]
    if len(u) != 1 or (len(plant.outputs) != 1 and not several):
        raise ctx.fail(f"{form} needs a single-input single-output plant", path)
    namespace, yhat = base, ()
    blocks: list[BuiltIdentifier] = []
    if isinstance(spec, ModelFollower):
        yhat = _meas_symbols(ctx, ("y",) if len(plant.outputs) == 1 else context.output_names)
        signals = base.with_names({**dict(zip(context.output_names, yhat, strict=True)),
                                   "r": R, "t": T})
        found, blocks = build_identifiers(ctx, spec.identifiers, signals, context.sampling,
                                          path, context.taken)
        namespace = base.with_names(found)
    dyn, h = _model_of_plant(ctx, spec, plant, u[0], base, namespace, path)
    if isinstance(spec, ModelFollower):
        return _model_follower(ctx, spec, plant, u[0], dyn, h, base, path, yhat, blocks)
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
    assert isinstance(spec, Observer)
    if len(spec.L) != n:
        raise ctx.fail(f"L must have {n} entries, one per state", (*path, "L"))
    return _observer(ctx, spec, lin, C, plant, u[0], dyn, h, parts)


def _model_of_plant(ctx: SpecContext, spec: Linearizing, plant: Block, u: sp.Symbol,
                    base: Namespace, namespace: Namespace, path: Path
                    ) -> tuple[tuple[sp.Expr, ...], sp.Expr]:
    """The controller's copy of the plant (its dynamics and first output): the
    ``estimate`` entries substituted (a parameter or disturbance takes the value, an
    expression in ``namespace``; a function is replaced by the one named), unknown
    disturbances zero."""
    free = set().union(*(f.free_symbols for f in plant.dynamics)) - set(plant.states) - {u}
    exogenous = {s.name: s for s in free if s not in base.names.values() and s != T}
    estimate: dict[sp.Symbol, sp.Expr] = {}
    swaps: dict[str, UserFunction] = {}
    for name, text in spec.estimate.items():
        where: Path = (*path, "estimate", name)
        if name in base.functions:
            swaps[name] = _function_estimate(ctx, name, text, base, where)
            continue
        sym = base.names.get(name, exogenous.get(name))
        if sym is None:
            raise ctx.fail(f"'{name}' is not a parameter, disturbance or function of the "
                           "plant", where)
        estimate[sym] = ctx.expr(text, where, namespace)
    dyn, h = plant.dynamics, plant.outputs[0]
    if swaps:
        source = ctx.loaded.spec.plant
        if not isinstance(source, ODEPlant):
            raise ctx.fail("a function of the model given by another needs a plant written "
                           "as an ODE (states, dynamics)", (*path, "estimate", next(iter(swaps))))
        names = {**{s.name: s for s in (*plant.states, u)}, **exogenous}
        ns = Namespace({**base.names, **names}, {**base.functions, **swaps})
        dyn = tuple(ctx.expr(source.dynamics[s.name], ("plant", "dynamics", s.name), ns)
                    for s in plant.states)
        first = next(iter(source.outputs))
        h = ctx.expr(source.outputs[first], ("plant", "outputs", first), ns)
    unknown = {s: sp.Integer(0) for s in exogenous.values() if s not in estimate}
    model = {**estimate, **unknown}
    return tuple(f.xreplace(model) for f in dyn), h.xreplace(model)


def _function_estimate(ctx: SpecContext, name: str, text: str | float, base: Namespace,
                       where: Path) -> UserFunction:
    """The function the model uses in place of the plant's function ``name``."""
    other = base.functions.get(text) if isinstance(text, str) else None
    if other is None or other.name == name:
        listed = ", ".join(f for f in base.functions if f != name) or "none"
        raise ctx.fail(f"'{name}' is a function of the plant: give the name of the function "
                       f"the model uses instead (the plant's functions: {listed})", where)
    if len(other.args) != len(base.functions[name].args):
        raise ctx.fail(f"'{text}' takes {len(other.args)} argument(s), '{name}' "
                       f"{len(base.functions[name].args)}", where)
    return UserFunction(name, other.args, other.body)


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


def _model_follower(ctx: SpecContext, spec: ModelFollower, plant: Block, u: sp.Symbol,
                    dyn: tuple[sp.Expr, ...], h: sp.Expr, base: Namespace, path: Path,
                    yhat: tuple[sp.Symbol, ...], identifiers: list[BuiltIdentifier]
                    ) -> BuiltController:
    """The model simulated in ξ coordinates (relative degree n: the chain) or, with zero
    dynamics (relative degree r < n), in x coordinates with y_m⁽ʳ⁾ = v_m."""
    n = len(plant.states)
    try:
        chain = output_chain(plant.states, u, dyn, h)
        lin = (linearize(plant.states, u, dyn, h, ctx.fresh_prefix("xi", n))
               if len(chain.phi) == n else None)
    except ModelError as exc:
        raise ctx.fail(exc.message, path) from None
    C = ctx.realize(spec.C, (*path, "C"))
    _check_io(ctx, C, 1, 1, (*path, "C"))
    parts = _Parts()
    if lin is not None:
        xm = list(ctx.fresh_series("xim", n))
        y_m: sp.Expr = xm[0]
    else:
        xm = list(ctx.fresh_series("xm", n))
        at_x = dict(zip(plant.states, xm, strict=True))
        y_m = h.xreplace(at_x)
    C_P = C if spec.C_P == "same_as_C" else ctx.realize(spec.C_P, (*path, "C_P"))
    if isinstance(spec.C_P, LTI):
        _check_io(ctx, C_P, 1, 1, (*path, "C_P"))
    (v_m,) = parts.add_lti(ctx, C, [R - y_m], "xc")
    parts.states += xm
    if lin is not None:
        at = dict(zip(lin.xi, xm, strict=True))
        u_m = _linearizing_law(lin, v_m, at, in_xi=True)
        parts.x0 += [0.0] * n
        parts.dynamics += [*xm[1:], v_m]
    else:
        u_m = _chain_law(chain, v_m, at_x)
        parts.x0 += list(plant.x0)  # the model starts where the plant is declared to
        parts.dynamics += [f.xreplace({**at_x, u: u_m}) for f in dyn]
    sigma = ctx.expr(spec.engage, (*path, "engage"), base)
    (feedback,) = parts.add_lti(ctx, C_P, [sigma * y_m + (1 - sigma) * R - yhat[0]], "xcp")
    parts.add_identifiers(identifiers)
    return BuiltController(parts.block([sigma * u_m + feedback]), yhat, plant.outputs, None,
                           ())


def _chain_law(chain: OutputChain, v: sp.Expr, at: dict[sp.Symbol, sp.Expr]) -> sp.Expr:
    """u with y⁽ʳ⁾ = v: (v − a)/b at the model's state."""
    return (v - chain.a.xreplace(at)) / chain.b.xreplace(at)
