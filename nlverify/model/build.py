"""Build a System from a loaded spec: plant realization, controller, closed loop."""

from __future__ import annotations

import dataclasses
import keyword
import re
from collections.abc import Collection, Mapping

import numpy as np
import sympy as sp

from nlverify.errors import ExpressionError, ModelError, SpecError, UsageError
from nlverify.expr.functions import RESERVED_NAMES
from nlverify.expr.parse import Namespace, UserFunction, exact, parse_expression
from nlverify.expr.syntax import is_valid_identifier
from nlverify.model import controllers
from nlverify.model.discretize import discretize
from nlverify.model.lti import StateSpaceMatrices, rational_matrix, realize
from nlverify.model.newton import numeric_inverse
from nlverify.model.system import (
    AlgebraicMap,
    Block,
    Channel,
    ClosedLoop,
    LStructure,
    R,
    Runtime,
    System,
    T,
)
from nlverify.spec.load import LoadedSpec
from nlverify.spec.models import FunctionDef, LPlant, ODEPlant, Sampling
from nlverify.spec.yamlsafe import Path

RESERVED = RESERVED_NAMES | {"r", "e"} | set(keyword.kwlist) | set(keyword.softkwlist)
CHANNEL_SIGNAL = re.compile(r"u[12](_[0-9]+)?")  # u1, u2, u2_1, ...: disturbance signals


def declared_names(loaded: LoadedSpec) -> set[str]:
    """All names a spec declares (parameters, functions, signals, states, disturbances)."""
    spec = loaded.spec
    plant = spec.plant
    names = {*spec.parameters, *plant.parameters, *plant.functions, *spec.disturbances}
    if isinstance(plant, LPlant):
        names.update(plant.output, plant.input or ())
    else:
        names.update(plant.states, plant.inputs, plant.outputs)
    ode = getattr(spec.controller, "ode", None)
    if ode is not None:
        names.update(ode.states)
    return names


def symbol(name: str) -> sp.Symbol:
    return sp.Symbol(name, real=True)


def field_path(field: str) -> Path:
    """``"plant.P.zpk.poles[1]"`` as the path ``("plant", "P", "zpk", "poles", 1)``."""
    parts: list[str | int] = []
    for part in field.replace("[", ".").replace("]", "").split(".") if field else ():
        if part:
            parts.append(int(part) if part.isdigit() else part)
    return tuple(parts)


class SpecContext:
    """Parsing helpers that turn expression and model errors into located spec errors."""

    def __init__(self, loaded: LoadedSpec) -> None:
        self.loaded = loaded
        # Every name the spec declares, wherever it stands: internal symbols (realization
        # states xc1, observer states xhat1, measured signals y_meas, ...) must differ from
        # all of them, or two signals would silently share one sympy symbol.
        self.used: set[str] = declared_names(loaded)

    def fresh_prefix(self, prefix: str, n: int) -> str:
        """A prefix whose names prefix1 … prefixn no spec name or earlier internal name has."""
        while any(f"{prefix}{i + 1}" in self.used for i in range(n)):
            prefix += "_"
        self.used.update(f"{prefix}{i + 1}" for i in range(n))
        return prefix

    def fresh(self, name: str) -> sp.Symbol:
        """An internal symbol named ``name`` unless the spec uses that name (then name_…)."""
        while name in self.used:
            name += "_"
        self.used.add(name)
        return symbol(name)

    def fresh_series(self, prefix: str, n: int) -> tuple[sp.Symbol, ...]:
        prefix = self.fresh_prefix(prefix, n)
        return tuple(symbol(f"{prefix}{i + 1}") for i in range(n))

    def fail(self, message: str, path: Path, hint: str = "") -> SpecError:
        return self.loaded.error(message, path, hint)

    def expr(self, text: str | float, path: Path, namespace: Namespace) -> sp.Expr:
        try:
            return parse_expression(text, namespace)
        except ExpressionError as exc:
            raise self.fail(exc.message, path) from None

    def exprs(self, items: list[str | float] | str | float, path: Path,
              namespace: Namespace) -> tuple[sp.Expr, ...]:
        if isinstance(items, list):
            return tuple(self.expr(t, (*path, i), namespace) for i, t in enumerate(items))
        return (self.expr(items, path, namespace),)

    def realize(self, lti: object, path: Path, n_channels: int = 1) -> StateSpaceMatrices:
        try:
            return realize(lti, ".".join(map(str, path)), n_channels)  # type: ignore[arg-type]
        except ModelError as exc:
            # The realization names the offending matrix or root ("plant.P.ss.B"); keep it
            # so the error points at that line rather than at the operator.
            raise self.fail(exc.message, field_path(exc.field) or path) from None

    def name(self, name: str, path: Path, taken: dict[str, Path]) -> sp.Symbol:
        """Declare a name, refusing reserved words and clashes with earlier declarations."""
        if not is_valid_identifier(name):
            why = ("names starting with '__' are not allowed" if name.startswith("__") else
                   "use plain ASCII letters, digits and _, not starting with a digit")
            raise self.fail(f"'{name}' is not allowed as a name: {why}", path)
        if name in RESERVED:
            raise self.fail(f"'{name}' is reserved (a function, keyword or built-in signal); "
                            "choose another name", path)
        if CHANNEL_SIGNAL.fullmatch(name):
            raise self.fail(f"'{name}' is reserved (the signal of the disturbance channel "
                            f"{name.split('_')[0]}); choose another name", path)
        if name in taken:
            from nlverify.spec.yamlsafe import format_path

            raise self.fail(f"'{name}' is already declared at {format_path(taken[name])}", path)
        taken[name] = path
        return symbol(name)


@dataclasses.dataclass(frozen=True)
class Template:
    """A spec's System before any parameter value is substituted (every parameter a
    symbol, ``system.parameters`` the values the spec writes): what building costs, done
    once for all the values a sweep or a campaign gives the parameters."""

    system: System
    symbols: dict[str, sp.Symbol]
    # the Systems of Runtime views, per (symbolic names, values folded): one per sweep
    views: dict[tuple[frozenset[str], tuple[tuple[str, float], ...]], System] = \
        dataclasses.field(default_factory=dict, compare=False, repr=False)


def build_system(loaded: LoadedSpec, overrides: Mapping[str, float] | None = None, *,
                 symbolic: Collection[str] = ()) -> System:
    """Build the closed-loop System a spec describes.

    Parameters
    ----------
    loaded
        A validated spec.
    overrides
        Parameter values replacing the spec's (``--set NAME=VALUE``).
    symbolic
        Parameters left as symbols in the expressions (their values stay in
        ``System.parameters``), e.g. to give them per trajectory in a simulation.

    Raises
    ------
    SpecError
        With the location of the first problem.
    """
    spec = loaded.spec
    _values({**spec.parameters, **spec.plant.parameters}, overrides)  # bad names first
    return instantiate(build_template(loaded), overrides, symbolic=symbolic)


def _values(defaults: Mapping[str, float], overrides: Mapping[str, float] | None
            ) -> dict[str, float]:
    values = dict(defaults)
    for name, value in (overrides or {}).items():
        if name not in values:
            known = ", ".join(sorted(values)) or "none"
            raise UsageError(f"--set {name}: no such parameter (parameters: {known})")
        values[name] = float(value)
    return values


def instantiate(template: Template, overrides: Mapping[str, float] | None = None, *,
                symbolic: Collection[str] = (), runtime: Collection[str] = ()) -> System:
    """The System of a template with parameter values substituted (see
    :func:`build_system`): the same System, expression for expression, as building the
    spec with these overrides, since building substitutes the values only at its end.

    ``runtime``: parameters whose values the simulation takes at run time (a
    :class:`~nlverify.model.system.Runtime` view, shared by every instance of the template
    with the same names): the System itself still folds them.
    """
    base = template.system
    values = _values(base.parameters, overrides)
    unknown = sorted((set(symbolic) | set(runtime)) - set(values))
    if unknown:
        raise UsageError(f"'{unknown[0]}' is not a parameter of the spec")
    system = _substituted(template, values, symbolic)
    names = tuple(sorted(set(runtime) - set(symbolic)))
    if not names:
        return system
    kept = frozenset({*names, *symbolic})
    folded = tuple((k, float(v)) for k, v in (overrides or {}).items() if k not in kept)
    view = template.views.get((kept, folded))
    if view is None:
        view = template.views[(kept, folded)] = _substituted(
            template, _values(base.parameters, dict(folded)), kept)
    return dataclasses.replace(system, runtime=Runtime(names, view, system.loop))


def _substituted(template: Template, values: dict[str, float], symbolic: Collection[str]
                 ) -> System:
    base = template.system
    # exact rationals of the values as written: sp.Float would reach the kernels printed
    # to 15 digits (0.12345678901234567 ran as 0.123456789012346)
    numeric = {template.symbols[k]: exact(v) for k, v in values.items() if k not in symbolic}
    return dataclasses.replace(
        base,
        plant=_subs_block(base.plant, numeric),
        measured=_subs(base.measured, numeric),
        controller=_subs_block(base.controller, numeric),
        reference=base.reference.xreplace(numeric),
        channels=tuple(_subs_channel(c, numeric) for c in base.channels),
        parameters=values,
        maps=tuple(_subs_map(m, numeric) for m in base.maps),
        structure=_subs_structure(base.structure, numeric),
        loop=_subs_loop(base.loop, numeric))


def build_template(loaded: LoadedSpec) -> Template:
    """Build a spec's System with every parameter left symbolic.

    Raises
    ------
    SpecError
        With the location of the first problem.
    """
    ctx = SpecContext(loaded)
    spec = loaded.spec
    plant = spec.plant
    taken: dict[str, Path] = {}

    values: dict[str, float] = {}
    params: dict[str, sp.Symbol] = {}
    for scope, table in ((("parameters",), spec.parameters),
                         (("plant", "parameters"), plant.parameters)):
        for name, value in table.items():
            params[name] = ctx.name(name, (*scope, name), taken)
            values[name] = value

    functions = _functions(ctx, plant.functions, params, taken)
    base = Namespace(dict(params), functions)

    exogenous: dict[str, sp.Symbol] = {}
    for name in spec.disturbances:
        if name not in ("u1", "u2"):
            exogenous[name] = ctx.name(name, ("disturbances", name), taken)

    if isinstance(plant, LPlant):
        plant_block, u, output_names, structure = _l_plant(ctx, plant, base, exogenous, taken)
    else:
        plant_block, u, output_names = _ode_plant(ctx, plant, base, exogenous, taken)
        structure = None

    built = controllers.build_controller(ctx, spec.controller, plant_block, u, output_names,
                                         structure, base, taken)
    _check_discretization(ctx, spec.controller.sampling, built.lti)
    if structure is not None and built.C_P is not None:
        structure = LStructure(structure.M, structure.M_inverse, structure.F, structure.P,
                               structure.M_is_identity, built.C_P)

    reference = _reference(ctx, spec, base)
    channels = _channels(ctx, spec, u, built.yhat, exogenous, base)
    loop = assemble(plant_block, u, built.measured, built.yhat, built.block, reference,
                    channels, built.signals)
    system = System(
        name=spec.name,
        plant=plant_block,
        u=u,
        output_names=output_names,
        measured=built.measured,
        yhat=built.yhat,
        controller=built.block,
        controller_form=spec.controller.form,
        controller_lti=built.lti,
        reference=reference,
        sampling=spec.controller.sampling,
        channels=tuple(channels),
        parameters=values,
        maps=(*((structure.M, structure.M_inverse, structure.F) if structure else ()),
              *built.maps,
              *(AlgebraicMap(f.name, f.args, (f.body,), "a function of the spec")
                for f in functions.values())),
        structure=structure,
        loop=loop,
        lambda_program=spec.lambda_program,
        spec_file=loaded.file,
    )
    return Template(system, params)


def _check_discretization(ctx: SpecContext, sampling: Sampling | None,
                          lti: StateSpaceMatrices | None) -> None:
    """A tustin controller whose bilinear map does not exist is a spec error, located."""
    if sampling is None or lti is None or sampling.method != "tustin":
        return
    try:
        discretize(lti, 1.0 / float(sampling.rate_hz), sampling.method)
    except ModelError as exc:
        raise ctx.fail(exc.message, ("controller", "sampling", "method")) from None


def _functions(ctx: SpecContext, table: Mapping[str, str | float | FunctionDef],
               params: dict[str, sp.Symbol], taken: dict[str, Path]) -> dict[str, UserFunction]:
    functions: dict[str, UserFunction] = {}
    for name, body in table.items():
        path: Path = ("plant", "functions", name)
        ctx.name(name, path, taken)
        if isinstance(body, FunctionDef):
            arg_names, text = body.args, body.expr
        else:
            arg_names, text = ["s"], body
        args = tuple(symbol(a) for a in arg_names)
        for a in arg_names:
            if a in RESERVED or not is_valid_identifier(a):
                raise ctx.fail(f"'{a}' cannot be an argument name", path)
        namespace = Namespace({**params, **{a.name: a for a in args}}, functions)
        functions[name] = UserFunction(name, args, ctx.expr(text, (*path,) if isinstance(
            body, str | float | int) else (*path, "expr"), namespace))
    return functions


def _ode_plant(ctx: SpecContext, plant: ODEPlant, base: Namespace,
               exogenous: dict[str, sp.Symbol], taken: dict[str, Path]
               ) -> tuple[Block, tuple[sp.Symbol, ...], tuple[str, ...]]:
    states = tuple(ctx.name(n, ("plant", "states", n), taken) for n in plant.states)
    u = tuple(ctx.name(n, ("plant", "inputs", i), taken) for i, n in enumerate(plant.inputs))
    names = {s.name: s for s in (*states, *u)} | exogenous
    ns = base.with_names(names)
    missing = [n for n in plant.states if n not in plant.dynamics]
    if missing:
        raise ctx.fail(f"no dynamics given for the state(s) {', '.join(missing)}",
                       ("plant", "dynamics"))
    extra = [n for n in plant.dynamics if n not in plant.states]
    if extra:
        raise ctx.fail(f"'{extra[0]}' is not a declared state (states: "
                       f"{', '.join(plant.states)})", ("plant", "dynamics", extra[0]))
    dynamics = tuple(ctx.expr(plant.dynamics[s.name], ("plant", "dynamics", s.name), ns)
                     for s in states)
    out_ns = base.with_names({s.name: s for s in states} | exogenous)
    outputs = []
    for name, text in plant.outputs.items():
        if name not in plant.states:
            ctx.name(name, ("plant", "outputs", name), taken)
        outputs.append(ctx.expr(text, ("plant", "outputs", name), out_ns))
    block = Block(states, tuple(plant.states.values()), dynamics, tuple(outputs))
    return block, u, tuple(plant.outputs)


def _l_plant(ctx: SpecContext, plant: LPlant, base: Namespace, exogenous: dict[str, sp.Symbol],
             taken: dict[str, Path]
             ) -> tuple[Block, tuple[sp.Symbol, ...], tuple[str, ...], LStructure]:
    P = ctx.realize(plant.P, ("plant", "P"))
    if not P.strictly_proper:
        raise ctx.fail("P must be strictly proper for an L(M, P, F) plant (its feedthrough "
                       "would make y depend on u algebraically)", ("plant", "P"))
    p, m = P.n_outputs, P.n_inputs
    if len(plant.output) != p:
        raise ctx.fail(f"P has {p} output(s) but {len(plant.output)} output name(s) are given",
                       ("plant", "output"))
    y = tuple(ctx.name(n, ("plant", "output", i), taken) for i, n in enumerate(plant.output))
    input_names = plant.input or (["u"] if m == 1 else [f"u_{i + 1}" for i in range(m)])
    if len(input_names) != m:
        raise ctx.fail(f"P has {m} input(s) but {len(input_names)} input name(s) are given",
                       ("plant", "input"))
    u = tuple(ctx.name(n, ("plant", "input", i), taken) for i, n in enumerate(input_names))
    ns_y = base.with_names({s.name: s for s in y} | exogenous)
    F = ctx.exprs(plant.F, ("plant", "F"), ns_y)
    if len(F) != m:
        raise ctx.fail(f"F must have {m} component(s), one per input of P, got {len(F)}",
                       ("plant", "F"))
    z = tuple(symbol("z") for _ in range(1)) if p == 1 else tuple(
        symbol(f"z{i + 1}") for i in range(p))
    if plant.M != "identity" and plant.M.inverse is None:
        z = (ctx.fresh("z"),) if p == 1 else ctx.fresh_series("z", p)
    if plant.M == "identity":
        M_map, M_inv, identity = y, z, True
    else:
        M_map = ctx.exprs(plant.M.map, ("plant", "M", "map"), ns_y)
        if len(M_map) != p:
            raise ctx.fail(f"M must have {p} component(s), one per output, got {len(M_map)}",
                           ("plant", "M", "map"))
        if plant.M.inverse is not None:
            clash = next((v.name for v in z if v.name in taken), None)
            if clash is not None:
                from nlverify.spec.yamlsafe import format_path

                raise ctx.fail(f"M.inverse is written in {', '.join(v.name for v in z)}, but "
                               f"'{clash}' is also declared at {format_path(taken[clash])}; "
                               "rename that", ("plant", "M", "inverse"))
            ns_z = base.with_names({s.name: s for s in z})
            M_inv = ctx.exprs(plant.M.inverse, ("plant", "M", "inverse"), ns_z)
            if len(M_inv) != p:
                raise ctx.fail(f"M.inverse must have {p} component(s)",
                               ("plant", "M", "inverse"))
        else:
            from nlverify.model.linearize import solve_triangular

            try:
                M_inv = solve_triangular(M_map, y, z)
            except ModelError:
                # No closed form: a residual-checked Newton solve stands in for M^-1.
                M_inv = numeric_inverse(M_map, y, z)
        identity = False
    n = P.n_states
    xp = ctx.fresh_series("xp", n)
    x0 = tuple(plant.x0) if plant.x0 is not None else (0.0,) * n
    if len(x0) != n:
        raise ctx.fail(f"x0 must have {n} entries (the states of P's realization), got "
                       f"{len(x0)}", ("plant", "x0"))
    zeta = rational_matrix(P.C) @ sp.Matrix(xp) if n else sp.zeros(p, 1)
    y_of_x = tuple(e.xreplace(dict(zip(z, list(zeta), strict=True))) for e in M_inv)
    F_of_x = [f.xreplace(dict(zip(y, y_of_x, strict=True))) for f in F]
    v = sp.Matrix([ui + fi for ui, fi in zip(u, F_of_x, strict=True)])
    xdot = rational_matrix(P.A) @ sp.Matrix(xp) + rational_matrix(P.B) @ v if n else sp.zeros(0, 1)
    block = Block(xp, x0, tuple(xdot), y_of_x)
    structure = LStructure(
        M=AlgebraicMap("M", y, tuple(M_map), "M: y -> zeta, the plant's output map"),
        M_inverse=AlgebraicMap("M_inverse", z, tuple(M_inv), "the inverse of M"),
        F=AlgebraicMap("F", y, F, "F: the feedback nonlinearity, v = u + F(y)"),
        P=P,
        M_is_identity=identity,
    )
    return block, u, tuple(plant.output), structure


def _reference(ctx: SpecContext, spec: object, base: Namespace) -> sp.Expr:
    ref = getattr(spec, "reference", None)
    if ref is None:
        return sp.Integer(0)
    if ref.step is not None:
        return sp.Rational(repr(float(ref.step)))
    return ctx.expr(ref.expr, ("reference", "expr"), base.with_names({"t": T}))


def _channels(ctx: SpecContext, spec: object, u: tuple[sp.Symbol, ...],
              yhat: tuple[sp.Symbol, ...], exogenous: dict[str, sp.Symbol], base: Namespace
              ) -> list[Channel]:
    table = getattr(spec, "disturbances")  # noqa: B009
    channels: list[Channel] = []
    dims = {"u1": len(u), "u2": len(yhat)}
    roles = {"u1": "actuator", "u2": "sensor"}
    for name in ("u1", "u2", *exogenous):
        dim = dims.get(name, 1)
        role = roles.get(name, "exogenous")
        syms = ((exogenous[name],) if name in exogenous else
                tuple(symbol(name if dim == 1 else f"{name}_{i + 1}") for i in range(dim)))
        entry = table.get(name)
        path: Path = ("disturbances", name)
        if entry is None:
            channels.append(Channel(name, role, syms, (0.0,) * dim))  # type: ignore[arg-type]
            continue
        if entry.periodic is not None:
            if dim != 1:
                raise ctx.fail(f"'{name}' has {dim} channels; a periodic signal is declared on "
                               "a single channel", (*path, "periodic"))
            level = entry.periodic.sup_bound if entry.bound is None else float(entry.bound)
            channels.append(Channel(name, role, syms, (level,),  # type: ignore[arg-type]
                                    periodic=entry.periodic))
            continue
        if entry.bound is not None:
            bound = entry.bound if isinstance(entry.bound, list) else [entry.bound] * dim
            if len(bound) != dim:
                raise ctx.fail(f"'{name}' has {dim} channel(s) but {len(bound)} bound(s) are "
                               "given", (*path, "bound"))
            channels.append(Channel(name, role, syms, tuple(bound)))  # type: ignore[arg-type]
            continue
        if dim != 1:
            raise ctx.fail("a generated disturbance must be a single channel", path)
        ns = base.with_names({name: syms[0], "t": T})
        dyn = ctx.expr(entry.dynamics, (*path, "dynamics"), ns)
        channels.append(Channel(name, role, syms, (), (dyn,),  # type: ignore[arg-type]
                                float(entry.initial_bound or 0.0)))
    return channels


def assemble(plant: Block, u: tuple[sp.Symbol, ...], measured: tuple[sp.Expr, ...],
             yhat: tuple[sp.Symbol, ...], controller: Block, reference: sp.Expr,
             channels: list[Channel],
             controller_signals: Mapping[str, tuple[sp.Expr, ...]] | None = None
             ) -> ClosedLoop:
    """Interconnect: ŷ = measured + u2, u = controller output + u1, r = r(t); the
    controller's named signals (of ŷ, r and its states) join the loop's.

    Raises
    ------
    ModelError
        When the plant's outputs depend on u while the controller has feedthrough from ŷ
        (an algebraic loop).
    """
    by_name = {c.name: c for c in channels}
    u1, u2 = by_name["u1"], by_name["u2"]
    states = [*plant.states, *controller.states]
    x0 = [*plant.x0, *controller.x0]
    w: list[sp.Symbol] = []
    w_bound: list[float] = []
    generated_rhs: list[sp.Expr] = []
    generated: list[int] = []
    generated_bound: list[float] = []
    for channel in channels:
        if channel.generated:
            generated.append(len(states))
            states.extend(channel.symbols)
            x0.extend([0.0] * len(channel.symbols))
            generated_rhs.extend(channel.dynamics)
            generated_bound.append(channel.initial_bound)
        else:
            w.extend(channel.symbols)
            w_bound.extend(channel.bound)
    if any(m.has(*u) for m in measured) and any(o.has(*yhat) for o in controller.outputs):
        raise ModelError("algebraic loop: the measured outputs depend on u and the controller "
                         "has feedthrough from them")
    yhat_value = {s: m + d for s, m, d in zip(yhat, measured, u2.symbols, strict=True)}
    subs_c = {**yhat_value, R: reference}
    u_c = tuple(o.xreplace(subs_c) for o in controller.outputs)
    u_applied = {s: uc + d for s, uc, d in zip(u, u_c, u1.symbols, strict=True)}
    rhs = [*(f.xreplace(u_applied) for f in plant.dynamics),
           *(f.xreplace(subs_c) for f in controller.dynamics),
           *generated_rhs]
    y = tuple(o.xreplace(u_applied) for o in plant.outputs)
    signals = {
        "y": y,
        "u": tuple(u_applied[s] for s in u),
        "yhat": tuple(yhat_value[s].xreplace(u_applied) for s in yhat),
        "r": (reference,),
        "e": (reference - y[0],),
        **{k: tuple(e.xreplace(subs_c) for e in v)
           for k, v in (controller_signals or {}).items()},
    }
    return ClosedLoop(tuple(states), np.asarray(x0, dtype=float), tuple(w),
                      np.asarray(w_bound, dtype=float), tuple(rhs), signals, tuple(generated),
                      np.asarray(generated_bound, dtype=float))


def _subs(exprs: tuple[sp.Expr, ...], values: dict[sp.Symbol, sp.Expr]) -> tuple[sp.Expr, ...]:
    return tuple(e.xreplace(values) for e in exprs)


def _subs_block(block: Block, values: dict[sp.Symbol, sp.Expr]) -> Block:
    return Block(block.states, block.x0, _subs(block.dynamics, values),
                 _subs(block.outputs, values))


def _subs_map(m: AlgebraicMap, values: dict[sp.Symbol, sp.Expr]) -> AlgebraicMap:
    return AlgebraicMap(m.name, m.inputs, _subs(m.outputs, values), m.description)


def _subs_channel(c: Channel, values: dict[sp.Symbol, sp.Expr]) -> Channel:
    return dataclasses.replace(c, dynamics=_subs(c.dynamics, values))


def _subs_structure(s: LStructure | None, values: dict[sp.Symbol, sp.Expr]
                    ) -> LStructure | None:
    if s is None:
        return None
    C_P = _subs_map(s.C_P, values) if isinstance(s.C_P, AlgebraicMap) else s.C_P
    return LStructure(_subs_map(s.M, values), _subs_map(s.M_inverse, values),
                      _subs_map(s.F, values), s.P, s.M_is_identity, C_P)


def _subs_loop(loop: ClosedLoop, values: dict[sp.Symbol, sp.Expr]) -> ClosedLoop:
    return ClosedLoop(loop.states, loop.x0, loop.w, loop.w_bound, _subs(loop.rhs, values),
                      {k: _subs(v, values) for k, v in loop.signals.items()},
                      loop.generated_states, loop.generated_initial_bound)
