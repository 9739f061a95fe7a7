"""The spec format v1 as pydantic models: frozen, unknown keys refused, numbers finite.

Expressions stay text here; they are parsed (and their symbols resolved) when the system is
built, with the field path kept so errors point at the YAML line.
"""

from __future__ import annotations

import types
import typing
from typing import TYPE_CHECKING, Annotated, Any, Literal, get_args

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    ValidationInfo,
    field_validator,
    model_validator,
)

from nlverify.errors import ExpressionError
from nlverify.expr.syntax import parse_tree
from nlverify.verdicts import Verdict


def _number_only(value: Any) -> Any:
    # pydantic's lax mode would read "1.5" or true as numbers; a spec must write numbers.
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"expected a number, got {_kind(value)}")
    return value


def _kind(value: Any) -> str:
    if isinstance(value, bool):
        return f"the boolean {str(value).lower()}"
    if isinstance(value, str):
        return f"the text '{value}'"
    if value is None:
        return "nothing (null)"
    if isinstance(value, int | float):
        return f"the number {value!r}"
    if isinstance(value, list):
        return "a list"
    if isinstance(value, dict):
        return "a mapping"
    return type(value).__name__


def _expression(value: Any) -> Any:
    if isinstance(value, bool) or not isinstance(value, int | float | str):
        raise ValueError(f"expected an expression (text or number), got {_kind(value)}")
    if isinstance(value, str):
        # The syntax is checked here, without sympy, so that a malformed expression is
        # refused as fast as any other spec error; the names are resolved when it is built.
        try:
            parse_tree(value)
        except ExpressionError as exc:
            raise ValueError(exc.message) from None
    return value


def _integer_only(value: Any) -> Any:
    # Counts and seeds must be written as integers: 1.0, "10" and true are refused, not cast.
    if isinstance(value, bool) or not isinstance(value, int):
        if isinstance(value, float):
            raise ValueError(f"expected an integer, got the number {value!r}; write it without "
                             "a decimal point or exponent")
        raise ValueError(f"expected an integer, got {_kind(value)}")
    return value


def strict_value(annotation: Any, value: Any) -> Any:
    """Refuse lax coercions for a field declared ``int``, ``float`` or ``bool``.

    pydantic's lax mode reads ``"10"``, ``10.0`` and ``true`` as the integer 10 (or 1) and
    ``"yes"`` as true; a spec must write what it means. Follows ``X | None``, ``list[X]``
    and ``Annotated[X, ...]``; other annotations pass through to pydantic unchanged.
    """
    origin = typing.get_origin(annotation)
    if annotation is bool:
        if not isinstance(value, bool):
            raise ValueError(f"expected true or false, got {_kind(value)}")
    elif annotation is int:
        _integer_only(value)
    elif annotation is float:
        _number_only(value)
    elif origin is typing.Annotated:
        return strict_value(typing.get_args(annotation)[0], value)
    elif origin in (typing.Union, types.UnionType):
        options = [a for a in typing.get_args(annotation) if a is not type(None)]
        if value is not None and len(options) == 1:
            return strict_value(options[0], value)
    elif origin is list and isinstance(value, list):
        (item,) = typing.get_args(annotation) or (Any,)
        for v in value:
            strict_value(item, v)
    return value


def ordered(low: float, high: float, low_field: str, high_field: str) -> None:
    """Refuse ``low >= high`` with a message naming both fields (for ``model_validator``s).

    Example: ``ordered(self.step, self.horizon, "step", "horizon")``.
    """
    if not low < high:
        raise ValueError(f"'{low_field}' ({low:g}) must be less than '{high_field}' ({high:g})")


def _no_dot_dot(value: str) -> str:
    # The name may become a file name (reports/NAME.html): no '..' path segments.
    if ".." in value:
        raise ValueError(f"'{value}' contains '..'; a spec name is letters, digits, _ - and "
                         "single dots")
    return value


Integer = Annotated[int, BeforeValidator(_integer_only)]
"""An integer written as an integer: floats (1.0), strings and booleans are refused."""
Count = Annotated[int, BeforeValidator(_integer_only), Field(ge=1)]
"""A positive integer count (samples, iterations), strict like :data:`Integer`."""
Seed = Annotated[int, BeforeValidator(_integer_only), Field(ge=0, le=2**63 - 1)]
"""A random seed: a non-negative integer that fits the store's INTEGER column."""

Number = Annotated[float, BeforeValidator(_number_only), Field(allow_inf_nan=False)]
PositiveNumber = Annotated[float, BeforeValidator(_number_only),
                           Field(gt=0, allow_inf_nan=False)]
NonNegativeNumber = Annotated[float, BeforeValidator(_number_only),
                              Field(ge=0, allow_inf_nan=False)]
Expr = Annotated[str | float, BeforeValidator(_expression)]
Name = Annotated[str, Field(pattern=r"^[A-Za-z_][A-Za-z0-9_]*$", max_length=64)]
Matrix = list[list[Number]]


class Strict(BaseModel):
    """Base of every spec model: frozen, unknown keys refused."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False,
                              populate_by_name=True)


# ---------------------------------------------------------------- LTI systems

class TransferFunction(Strict):
    """``num``/``den`` coefficients, highest power of s first."""

    num: list[Number] = Field(min_length=1)
    den: list[Number] = Field(min_length=1)


class ZerosPolesGain(Strict):
    """Real roots as numbers; a complex pair re ± j·im as ``[re, im]``."""

    zeros: list[Number | list[Number]] = []
    poles: list[Number | list[Number]]
    gain: Number


class StateSpace(Strict):
    """``A``, ``B``, ``C`` and optional ``D`` matrices (lists of rows)."""

    A: Matrix
    B: Matrix
    C: Matrix
    D: Matrix | None = None


class LTI(Strict):
    """An LTI operator given by exactly one of gain, tf, zpk or ss."""

    gain: Number | Matrix | None = None
    tf: TransferFunction | None = None
    zpk: ZerosPolesGain | None = None
    ss: StateSpace | None = None

    @model_validator(mode="after")
    def _exactly_one(self) -> LTI:
        _exactly_one_of(self, LTI_FORMS, "")
        return self


class Operator(LTI):
    """An operator: LTI (gain, tf, zpk, ss) or an algebraic ``map`` of its input ``e``."""

    map: list[Expr] | Expr | None = None

    @model_validator(mode="after")
    def _exactly_one(self) -> Operator:
        _exactly_one_of(self, OPERATOR_FORMS, "")
        return self


# ---------------------------------------------------------------- plants

class FunctionDef(Strict):
    """A user function with named arguments, e.g. ``{args: [a, b], expr: "a*b"}``."""

    args: list[Name] = Field(min_length=1)
    expr: Expr


class AlgebraicMap(Strict):
    """M as a map of the outputs, with an optional explicit inverse in ``z1 … zp``."""

    map: list[Expr] = Field(min_length=1)
    inverse: list[Expr] | None = None


class LPlant(Strict):
    """A plant of the class L(M, P, F): M y = P v, v = u + F y."""

    plant_class: Literal["L"] = Field(alias="class")
    output: list[Name] = ["y"]
    input: list[Name] | None = None
    M: Literal["identity"] | AlgebraicMap = "identity"
    P: LTI
    F: list[Expr] | Expr
    x0: list[Number] | None = None
    parameters: dict[Name, Number] = {}
    functions: dict[str, Expr | FunctionDef] = {}


class ODEPlant(Strict):
    """A plant as an ODE: named states with initial values, inputs, outputs, dynamics.

    ``bounds`` optionally declares the box ``[lower, upper]`` a state may take (its
    operating region); the initial value must lie inside it.
    """

    states: dict[Name, Number] = Field(min_length=1)
    inputs: list[Name] = ["u"]
    outputs: dict[Name, Expr] = Field(min_length=1)
    dynamics: dict[Name, Expr] = Field(min_length=1)
    parameters: dict[Name, Number] = {}
    functions: dict[str, Expr | FunctionDef] = {}
    bounds: dict[Name, Annotated[list[Number], Field(min_length=2, max_length=2)]] = {}

    @field_validator("bounds")
    @classmethod
    def _initial_state_inside_bounds(cls, bounds: dict[str, list[float]], info: ValidationInfo
                                     ) -> dict[str, list[float]]:
        states = info.data.get("states")  # absent when the states themselves are invalid
        if states is None:
            return bounds
        for name, (low, high) in bounds.items():
            if name not in states:
                raise ValueError(f"'{name}' names no state (states: {', '.join(states)})")
            ordered(low, high, f"bounds.{name}[0]", f"bounds.{name}[1]")
            if not low <= states[name] <= high:
                raise ValueError(f"the initial value 'states.{name}' ({states[name]:g}) lies "
                                 f"outside 'bounds.{name}' [{low:g}, {high:g}]")
        return bounds


def _plant_kind(value: Any) -> str:
    if isinstance(value, dict):
        return "L" if "class" in value else "ode"
    if isinstance(value, LPlant):
        return "L"
    return "ode"


Plant = Annotated[
    Annotated[LPlant, Tag("L")] | Annotated[ODEPlant, Tag("ode")],
    Discriminator(_plant_kind),
]


# ---------------------------------------------------------------- controllers

SAMPLING_METHODS: dict[str, str] = {
    "zoh": "an LTI controller discretized exactly for a zero-order hold on e",
    "tustin": "an LTI controller discretized by the bilinear (Tustin) transform",
    "euler": "one forward Euler step of the controller ODE per sample",
    "rk4": "one 4th-order Runge-Kutta step of the controller ODE per sample",
}
"""The controller discretizations, by name, with what each does."""

if TYPE_CHECKING:  # built from SAMPLING_METHODS, which mypy cannot follow
    SamplingMethod = str
else:
    SamplingMethod = Literal[tuple(SAMPLING_METHODS)]


class Sampling(Strict):
    """Run the controller as a sampled-data controller at ``rate_hz`` with ZOH on u."""

    rate_hz: PositiveNumber
    method: SamplingMethod = "rk4"


IDENTIFIER_METHODS: dict[str, str] = {
    "gradient": "c' = gain·φ (s − φᵀc): the gradient of the squared fit error",
    "rls": "c' = P φ (s − φᵀc), P' = forgetting·P − P φ φᵀ P, P(0) = gain·I: recursive "
           "least squares",
}
"""The update laws of an identifier, by name, with what each does."""

if TYPE_CHECKING:  # built from IDENTIFIER_METHODS, which mypy cannot follow
    IdentifierMethod = str
else:
    IdentifierMethod = Literal[tuple(IDENTIFIER_METHODS)]


class Identifier(Strict):
    """An identifier of the Fourier coefficients c of a measured periodic ``signal``: the
    regressor φ(t) = [cos kωt, sin kωt], k = 1 … ``harmonics`` (ω = 2π·fundamental_hz, a
    constant first with ``dc``), coefficients from zero, the estimate φ(t)ᵀc under the
    identifier's name in the controller's expressions."""

    signal: Expr
    fundamental_hz: PositiveNumber
    harmonics: Count
    method: IdentifierMethod = "gradient"
    gain: NonNegativeNumber = 1.0
    forgetting: NonNegativeNumber = 0.0
    dc: bool = False

    @model_validator(mode="after")
    def _forgetting_of_rls(self) -> Identifier:
        if self.forgetting and self.method != "rls":
            raise ValueError("'forgetting' belongs to the rls method")
        return self


class ControllerODE(Strict):
    """A controller ODE in its own states, the measured outputs, ``r`` and ``t``; the
    estimates of its ``identifiers`` by name."""

    states: dict[Name, Number] = {}
    dynamics: dict[Name, Expr] = {}
    output: list[Expr] | Expr
    identifiers: dict[Name, Identifier] = {}


class Undo(Strict):
    """The undo design C = C_P M + F for an L plant: u = C_P(M r − M ŷ) − F(ŷ)."""

    C_P: Operator


class Linearizing(Strict):
    """Common fields of the feedback-linearization structures (derived from the plant)."""

    estimate: dict[Name, Expr] = {}  # plant parameter -> the value the controller assumes
    C: LTI  # tracking compensator for the linear chain v -> y, acting on r − y


class StateFeedback(Linearizing):
    """Certainty-equivalence linearizing law on the measured state x."""

    coordinates: Literal["x"] = "x"


class Observer(Linearizing):
    """Certainty-equivalence law on an observer's estimate, in x or in ξ coordinates."""

    coordinates: Literal["x", "xi"]
    L: list[Number] = Field(min_length=1)


class ModelFollower(Linearizing):
    """Feedforward from a linearized model (ξ_m) plus feedback C_P(y_m − ŷ).

    ``identifiers`` estimate measured periodic signals; an ``estimate`` entry may give an
    exogenous disturbance the value of one (the model is driven by it), and a plant
    function the name of another (the model uses it instead). ``engage`` (σ, default 1)
    weighs the generator: u = σ u_m + C_P(σ y_m + (1 − σ) r − ŷ), so σ = 0 is the loop
    C_P on r − ŷ alone.
    """

    C_P: LTI | Literal["same_as_C"] = "same_as_C"
    identifiers: dict[Name, Identifier] = {}
    engage: Expr = 1.0


AdaptiveLawKind = Literal["augmented_error", "gradient", "normalized_gradient"]
"""The update laws of the ``adaptive`` controller form (nlverify/model/adaptive.py)."""


class AdaptiveParameter(Strict):
    """One entry of ψ: its true value (an expression of the plant's parameters), its
    column of G1 (an expression of the plant's states) and the estimate's ψ̂(0)."""

    truth: Expr
    regressor: Expr
    initial: Number = 0.0


class AdaptiveLaw(Strict):
    """The update law of ψ̂: its ``kind``, the gain ``gamma`` (γ ≥ 0; 0 freezes ψ̂), for
    augmented_error the operators ``h1`` (strictly positive real, strictly proper;
    default 1/(s+1)) and ``h2`` (proper, stable; default H/h1), and an optional box
    ``projection`` of ψ̂ entries."""

    kind: AdaptiveLawKind
    gamma: Expr
    h1: LTI | None = None
    h2: LTI | None = None
    projection: dict[Name, Annotated[list[Number], Field(min_length=2, max_length=2)]] = {}

    @model_validator(mode="after")
    def _filters_of_augmented_error(self) -> AdaptiveLaw:
        if self.kind != "augmented_error" and (self.h1 is not None or self.h2 is not None):
            raise ValueError(f"h1 and h2 belong to the augmented_error law; {self.kind} "
                             "filters the regressor by the error operator H itself")
        for name, (low, high) in self.projection.items():
            ordered(low, high, f"projection.{name}[0]", f"projection.{name}[1]")
        return self


class Adaptive(Strict):
    """Certainty-equivalence adaptive law u = C(r − y) − g0(x) − G1(x) ψ̂ on the measured
    state x of a plant with y⁽ⁿ⁾ = u + g0(x) + G1(x) ψ, ψ̂ updated by ``law``."""

    C: LTI
    g0: Expr = 0.0
    psi: dict[Name, AdaptiveParameter] = Field(min_length=1)
    law: AdaptiveLaw


class Controller(Operator):
    """Exactly one controller form; LTI forms and ``map`` act on e = r − ŷ."""

    ode: ControllerODE | None = None
    undo: Undo | None = None
    state_feedback: StateFeedback | None = None
    observer: Observer | None = None
    model_follower: ModelFollower | None = None
    adaptive: Adaptive | None = None
    sampling: Sampling | None = None

    @model_validator(mode="after")
    def _exactly_one(self) -> Controller:
        _exactly_one_of(self, CONTROLLER_FORMS, "controller form ")
        return self

    @property
    def form(self) -> str:
        return next(k for k in CONTROLLER_FORMS if getattr(self, k) is not None)


LTI_FORMS: tuple[str, ...] = tuple(LTI.model_fields)
"""The ways to write an LTI operator: the fields of :class:`LTI`, declared once there."""
OPERATOR_FORMS: tuple[str, ...] = tuple(Operator.model_fields)
CONTROLLER_FORMS: tuple[str, ...] = tuple(k for k in Controller.model_fields
                                          if k != "sampling")
"""The controller forms: the fields of :class:`Controller` except ``sampling``."""
LINEARIZING_FORMS: tuple[str, ...] = tuple(
    k for k in CONTROLLER_FORMS
    if any(isinstance(a, type) and issubclass(a, Linearizing)
           for a in get_args(Controller.model_fields[k].annotation)))
"""The feedback-linearization structures derived from the plant (their models derive
from :class:`Linearizing`)."""


def _exactly_one_of(model: BaseModel, forms: tuple[str, ...], what: str) -> None:
    given = [k for k in forms if getattr(model, k) is not None]
    if len(given) != 1:
        listed = (f"{', '.join(forms[:-1])} or {forms[-1]}" if not what
                  else ", ".join(forms))
        raise ValueError(f"give exactly one {what}of {listed}"
                         + (f" (got {', '.join(given)})" if given else ""))


# ---------------------------------------------------------------- signals

class PeriodicSignal(Strict):
    """A declared periodic signal w(t) = sum_k amplitudes[k-1] sin(2 pi k f0 t +
    phases[k-1]), k = 1..len(amplitudes) (phases in radians, default 0)."""

    f0: PositiveNumber
    amplitudes: list[Number] = Field(min_length=1, max_length=1000)
    phases: list[Number] = []

    @model_validator(mode="after")
    def _one_phase_per_harmonic(self) -> PeriodicSignal:
        if self.phases and len(self.phases) != len(self.amplitudes):
            raise ValueError(f"give one phase per amplitude ({len(self.amplitudes)}), or none "
                             f"(all 0); got {len(self.phases)}")
        return self

    @property
    def sup_bound(self) -> float:
        """sum_k |a_k|: the signal's sup norm is at most this (and reaches it when the
        phases line up)."""
        return float(sum(abs(a) for a in self.amplitudes))


class Disturbance(Strict):
    """A disturbance channel: a free signal with a sup-norm ``bound`` (scalar or per
    channel), or a generated one, ``dynamics`` in its own name, with ``initial_bound``;
    or a declared ``periodic`` signal (its bound: ``bound`` if given, else the sum of its
    amplitudes)."""

    bound: NonNegativeNumber | list[NonNegativeNumber] | None = None
    dynamics: Expr | None = None
    initial_bound: NonNegativeNumber | None = None
    periodic: PeriodicSignal | None = None

    @model_validator(mode="after")
    def _one_kind(self) -> Disturbance:
        if self.periodic is not None:
            return self._periodic_within_bound(self.periodic)
        if (self.bound is None) == (self.dynamics is None):
            raise ValueError("give either 'bound' (a bounded signal) or 'dynamics' with "
                             "'initial_bound' (a generated signal such as d' = -d)")
        if self.dynamics is not None and self.initial_bound is None:
            raise ValueError("a generated disturbance needs 'initial_bound', the bound on d(0)")
        if self.dynamics is None and self.initial_bound is not None:
            raise ValueError("'initial_bound' goes with 'dynamics'")
        return self

    def _periodic_within_bound(self, signal: PeriodicSignal) -> Disturbance:
        if self.dynamics is not None or self.initial_bound is not None:
            raise ValueError("'periodic' declares the signal itself; 'dynamics' and "
                             "'initial_bound' describe a generated one: give one kind")
        if isinstance(self.bound, list):
            raise ValueError("a periodic disturbance is one channel: give 'bound' as a number")
        if self.bound is not None and self.bound < signal.sup_bound * (1 - 1e-12):
            raise ValueError(f"the periodic signal's amplitudes sum to {signal.sup_bound:g}, "
                             f"above its bound {self.bound:g}: raise the bound or leave it "
                             "out (it is then the sum)")
        return self


class Reference(Strict):
    """The reference r(t): a ``step`` at t = 0 or an expression of ``t``."""

    step: Number | None = None
    expr: Expr | None = None

    @model_validator(mode="after")
    def _one_kind(self) -> Reference:
        if (self.step is None) == (self.expr is None):
            raise ValueError("give exactly one of 'step' or 'expr'")
        return self


# ---------------------------------------------------------------- the λ program

class LambdaSimulation(Strict):
    """Data from simulating the spec's plant under C0 from rest: ŷ = the spec's reference,
    û = 0, constant ``disturbance`` values on named channels (u1, u2 or exogenous), the
    log sampled every ``dt`` up to ``horizon``."""

    horizon: PositiveNumber = 10.0
    dt: PositiveNumber = 0.01
    disturbance: dict[Name, Number] = {}

    @model_validator(mode="after")
    def _enough_samples(self) -> LambdaSimulation:
        ordered(2 * self.dt, self.horizon, "2 dt", "horizon")
        if self.horizon / self.dt > 200_000:
            raise ValueError(f"horizon / dt = {self.horizon / self.dt:.3g} samples; at most "
                             "200000")
        return self


class LambdaData(Strict):
    """The experiment's data: ``simulate`` (the spec's plant under C0) or ``csv``, a log
    with columns t, u_hat, y_hat, u, y (path relative to the spec file)."""

    simulate: LambdaSimulation | None = None
    csv: Annotated[str, Field(min_length=1, max_length=4096)] | None = None

    @model_validator(mode="after")
    def _one_kind(self) -> LambdaData:
        if (self.simulate is None) == (self.csv is None):
            raise ValueError("give exactly one of 'simulate' or 'csv'")
        return self


class LambdaProgram(Strict):
    """The λ feasibility program of the Youla-parametrized controller C(λ)
    (docs/lambda-program.md): nominal plant ``P0``, stabilizing ``C0`` (default: the
    spec's controller, which must then be LTI), the gain bound ``gamma`` on Q_p, the
    stable ``basis`` Q_c1 … Q_ck (each of H∞ norm at most 1), optionally the Hurwitz
    polynomial ``m`` of the plant factors, the ``data``, the ``checkpoints`` t of the
    truncated norms (default: T/4, T/2, 3T/4, T) and the ``horizon`` T of the objective
    (default: the end of the data)."""

    P0: LTI
    C0: LTI | None = None
    gamma: PositiveNumber
    basis: list[LTI] = Field(min_length=1, max_length=32)
    m: list[Number] | None = Field(default=None, min_length=1)
    data: LambdaData
    checkpoints: list[PositiveNumber] | None = Field(default=None, min_length=1)
    horizon: PositiveNumber | None = None


CheckOptions = dict[str, Any]

REQUIREMENTS = ("overshoot", "settling_time", "rise_time", "steady_state_error")


class Requirements(Strict):
    """Upper limits on the nominal linearized loop's unit step response r → y, each
    optional, one at least: ``overshoot`` as a fraction of the final value,
    ``settling_time`` (2 % band) and ``rise_time`` (10 % to 90 %) in the spec's time unit,
    ``steady_state_error`` as |1 − DC gain|; the ``requirements`` check judges them."""

    overshoot: NonNegativeNumber | None = None
    settling_time: PositiveNumber | None = None
    rise_time: PositiveNumber | None = None
    steady_state_error: NonNegativeNumber | None = None

    @model_validator(mode="after")
    def _one_at_least(self) -> Requirements:
        if all(getattr(self, k) is None for k in REQUIREMENTS):
            raise ValueError(f"give at least one requirement: {', '.join(REQUIREMENTS)}")
        return self


def _unit_text(text: str) -> str:
    if not text.strip() or any(c in text for c in "[]{}$<>\\\n"):
        raise ValueError(f"unit {text!r}: give it as plain text such as m, rad/s or N·m (no "
                         "brackets, $, <, > or backslash)")
    return text


# A unit as text for an axis label ("m", "rad/s", "N·m"), shown as "y [m]".
UnitText = Annotated[str, Field(max_length=24), AfterValidator(_unit_text)]


def unit_names(plant: LPlant | ODEPlant) -> set[str]:
    """The names ``units:`` may give a unit: the plant's states and outputs, and time."""
    signals = (set(plant.output) if isinstance(plant, LPlant)
               else set(plant.states) | set(plant.outputs))
    return signals | {"time"}


class Spec(Strict):
    """A whole design spec (format version 1)."""

    nlverify: Literal[1] = Field(description="format version; always 1")
    name: Annotated[str, Field(pattern=r"^[A-Za-z0-9_][A-Za-z0-9_.\-]*$", max_length=80),
                    AfterValidator(_no_dot_dot)]
    title: str = ""
    source: str = ""
    description: str = ""
    parameters: dict[Name, Number] = {}
    plant: Plant
    controller: Controller
    disturbances: dict[Name, Disturbance] = {}
    reference: Reference | None = None
    checks: list[Name] | dict[Name, CheckOptions | None] = ["structure"]
    expect: dict[Annotated[str, Field(pattern=r"^[A-Za-z_][A-Za-z0-9_]*(:\S.*)?$")],
                 Verdict] = {}
    seed: Seed = 0
    lambda_program: LambdaProgram | None = None
    requirements: Requirements | None = None  # judged by the requirements check
    units: dict[Name, UnitText] = {}  # of states, outputs and `time`: the plots' axis labels

    @field_validator("units")
    @classmethod
    def _units_name_signals(cls, units: dict[str, str], info: ValidationInfo
                            ) -> dict[str, str]:
        plant = info.data.get("plant")  # absent when the plant itself is invalid
        if plant is None:
            return units
        known = unit_names(plant)
        for name in units:
            if name not in known:
                raise ValueError(f"'{name}' names no state, output or 'time' (known: "
                                 f"{', '.join(sorted(known))})")
        return units

    @model_validator(mode="after")
    def _requirements_once(self) -> Spec:
        if self.requirements is not None and "requirements" in self.checks:
            raise ValueError("the requirements are given twice (requirements: and "
                             "checks.requirements); keep one")
        return self

    def check_options(self) -> dict[str, CheckOptions]:
        """The checks to run, in order, with their options; top-level ``requirements:``
        adds the requirements check after the listed ones."""
        if isinstance(self.checks, list):
            out: dict[str, CheckOptions] = {name: {} for name in self.checks}
        else:
            out = {name: dict(opts or {}) for name, opts in self.checks.items()}
        if self.requirements is not None:
            out["requirements"] = self.requirements.model_dump(exclude_none=True)
        return out
