"""Recognize a plant in perturbed controllable canonical form (report §2.3.3).

The supported form, in the plant's own states x (ξ = x − x_r, x_r = r on the tracked
state for a step reference r, else 0):

    ẋ = A x + b [α_d(x, d) + β_d(x, d)(u + u1)] + d₄(d),

single input u, b a constant vector with b_j = 1 for the first state j the input enters,
row j of A zero (its linear part belongs to α), every state measured exactly (an output
equal to it), the disturbances d free signals with sup-norm bounds. The nominal functions
are α(x) = α_d(x, 0) and β(x) = β_d(x, 0); the report's α(ξ + d₁) and β(ξ + d₂)(u + d₃)
are the special case d entering through the states' arguments.
"""

from __future__ import annotations

import dataclasses

import sympy as sp

from nlverify.model.system import R, System, T
from nlverify.spec.load import LoadedSpec

EXPECTED = ("expected ξ' = A ξ + B[α(ξ, d) + β(ξ, d)(u + u1)] + d4(d): one input, entering "
            "one state equation (B constant), the other equations linear in the states plus "
            "a disturbance term")


@dataclasses.dataclass(frozen=True)
class CanonicalPlant:
    """A plant read in the form above; every expression is in the plant states x.

    Attributes
    ----------
    states
        The plant states x.
    measured
        For each state, the name of the output that measures it (the controller's names).
    A, b
        The linear part and the input direction (exact rationals).
    j
        Index of the state the input enters with gain 1 (b_j = 1).
    alpha_d, beta_d
        α and β with the disturbances; ``alpha``, ``beta`` the nominal ones (d = 0).
    d4
        The additive disturbance term of each state equation (functions of d only).
    w, w_bound
        The disturbance symbols (exogenous channels and u1) and their sup-norm bounds.
    x_ref
        The equilibrium to track, x_r (uses the symbol ``r`` for a step reference).
    r_value
        The spec's reference step (0 without a reference).
    """

    states: tuple[sp.Symbol, ...]
    measured: tuple[str, ...]
    A: sp.Matrix
    b: sp.Matrix
    j: int
    alpha_d: sp.Expr
    beta_d: sp.Expr
    alpha: sp.Expr
    beta: sp.Expr
    d4: tuple[sp.Expr, ...]
    w: tuple[sp.Symbol, ...]
    w_bound: tuple[sp.Rational, ...]
    x_ref: tuple[sp.Expr, ...]
    r_value: sp.Rational

    @property
    def n(self) -> int:
        return len(self.states)

    @property
    def xi(self) -> tuple[sp.Expr, ...]:
        """ξ = x − x_r."""
        return tuple(x - xr for x, xr in zip(self.states, self.x_ref, strict=True))

    def nominal(self, expr: sp.Expr) -> sp.Expr:
        """``expr`` with every disturbance set to zero."""
        return expr.xreplace(dict.fromkeys(self.w, sp.Integer(0)))



def canonical_form(loaded: LoadedSpec, system: System) -> CanonicalPlant:
    """Read the plant of ``system`` in perturbed controllable canonical form.

    Raises
    ------
    SpecError
        Located at the field that breaks the form, saying which form was expected.
    """
    plant = system.plant
    states = plant.states
    if len(system.u) != 1:
        raise loaded.error(f"the plant has {len(system.u)} inputs; the nonlinear-damping "
                           "design is for a single input", ("plant",), EXPECTED)
    u = system.u[0]
    measured = _measured(loaded, system)
    w, w_bound, u1, absent = _disturbances(loaded, system)
    dyn_paths = _dynamics_paths(loaded, system)
    values: dict[sp.Symbol, sp.Expr] = {u: u + u1, **dict.fromkeys(absent, sp.Integer(0))}
    # Not expanded: the written structure (1 + (x + d)**2) is what the lower bound of β
    # over the disturbance box reads.
    f = [e.xreplace(values) for e in plant.dynamics]
    gains: list[sp.Expr] = []
    for i, e in enumerate(f):
        g = _input_gain(e, u)
        if g is None:
            raise loaded.error(f"not affine in the input {u.name}", dyn_paths[i], EXPECTED)
        gains.append(g)
    entered = [i for i, g in enumerate(gains) if g != 0]
    if not entered:
        raise loaded.error(f"the input {u.name} does not enter the dynamics", ("plant",),
                           EXPECTED)
    j = entered[0]
    beta_d = gains[j]
    drift = [e.xreplace({u: sp.Integer(0)}) for e in f]
    b = [sp.Integer(1) if i == j else sp.simplify(g / beta_d) for i, g in enumerate(gains)]
    for i, bi in enumerate(b):
        if not bi.is_number:
            raise loaded.error(f"the input enters with the gain {gains[i]}, not a constant "
                               f"multiple of {beta_d}", dyn_paths[i], EXPECTED)
    A = sp.zeros(len(states), len(states))
    d4: list[sp.Expr] = []
    for i in range(len(states)):
        if i == j:
            d4.append(sp.Integer(0))
            continue
        rest = sp.expand(drift[i] - b[i] * drift[j])
        for k, x in enumerate(states):
            A[i, k] = sp.diff(rest, x)
            if not A[i, k].is_number:
                raise loaded.error(f"not linear in {x.name} (the input enters the equation of "
                                   f"{states[j].name}; this one must be linear in the states)",
                                   dyn_paths[i], EXPECTED)
        d4.append(sp.expand(rest - sum(A[i, k] * x for k, x in enumerate(states))))
    bvec = sp.Matrix(b)
    ctrb = sp.Matrix.hstack(*[A ** k * bvec for k in range(len(states))])
    if ctrb.rank() < len(states):
        raise loaded.error("(A, B) is not controllable: the damping design needs every "
                           "state reachable from the input", ("plant", "dynamics"), EXPECTED)
    x_ref, r_value = _reference(loaded, system, A)
    alpha_d = drift[j]
    zero = dict.fromkeys(w, sp.Integer(0))
    return CanonicalPlant(states, measured, A, bvec, j, alpha_d, beta_d,
                          alpha_d.xreplace(zero), beta_d.xreplace(zero), tuple(d4), w,
                          w_bound, x_ref, r_value)


def _input_gain(expr: sp.Expr, u: sp.Symbol) -> sp.Expr | None:
    """∂f/∂u when f is affine in u, else None."""
    gain = sp.diff(expr, u)
    if gain.has(u):
        gain = sp.simplify(gain)
        if gain.has(u):
            return None
    return gain


def _measured(loaded: LoadedSpec, system: System) -> tuple[str, ...]:
    """The output measuring each state (y = ξ: the design feeds back every state)."""
    names = []
    for s in system.plant.states:
        match = [n for n, e in zip(system.output_names, system.plant.outputs, strict=True)
                 if e == s]
        if not match:
            raise loaded.error(f"the state {s.name} is not measured: the damping design feeds "
                               "back every state, so each needs an output equal to it",
                               ("plant", "outputs"), f"add '{s.name}: {s.name}' to the outputs")
        names.append(match[0])
    return tuple(names)


def _disturbances(loaded: LoadedSpec, system: System
                  ) -> tuple[tuple[sp.Symbol, ...], tuple[sp.Rational, ...], sp.Expr,
                             tuple[sp.Symbol, ...]]:
    """The free disturbance symbols with their bounds, the actuator term u1 and the
    symbols of absent channels (bound 0)."""
    w: list[sp.Symbol] = []
    absent: list[sp.Symbol] = []
    bounds: list[sp.Rational] = []
    u1: sp.Expr = sp.Integer(0)
    for c in system.channels:
        path = ("disturbances", c.name)
        if c.generated:
            raise loaded.error("a generated disturbance is not a bounded free signal; the "
                               "design needs sup-norm bounds", path,
                               "give it a bound: {bound: ...}")
        if c.absent:
            absent.extend(c.symbols)
            continue
        if c.role == "sensor":
            raise loaded.error("the damping design assumes the states are measured exactly; "
                               "a sensor disturbance breaks the sign argument of sgn(ξᵀP̄B)",
                               path, "model measurement error as a disturbance inside the "
                               "plant's nonlinearities, e.g. (y + d1)**2")
        for s, bound in zip(c.symbols, c.bound, strict=True):
            w.append(s)
            bounds.append(sp.Rational(repr(float(bound))))
        if c.role == "actuator":
            u1 = c.symbols[0]
    return tuple(w), tuple(bounds), u1, tuple(absent)


def _dynamics_paths(loaded: LoadedSpec, system: System) -> list[tuple[str | int, ...]]:
    names = [s.name for s in system.plant.states]
    if "dynamics" in getattr(loaded.spec.plant, "model_fields_set", set()):
        return [("plant", "dynamics", n) for n in names]
    return [("plant",) for _ in names]


def _reference(loaded: LoadedSpec, system: System, A: sp.Matrix
               ) -> tuple[tuple[sp.Expr, ...], sp.Rational]:
    """x_r: the step r on the state of the first output (the tracked one), else 0."""
    states = system.plant.states
    ref = system.reference
    if ref.has(T):
        raise loaded.error("the damping design tracks a step reference (or none), not a "
                           "signal of t", ("reference",), "write reference: {step: VALUE}")
    if loaded.spec.reference is None:
        return tuple(sp.Integer(0) for _ in states), sp.Integer(0)
    first = system.plant.outputs[0]
    if first not in states:
        raise loaded.error(f"the first output ({system.output_names[0]}) tracks r, so it "
                           "must be a state", ("plant", "outputs"), EXPECTED)
    k = states.index(first)
    if any(A[i, k] != 0 for i in range(len(states))):
        raise loaded.error(f"x = r on {first.name} is no equilibrium of the linear part "
                           f"(A has a nonzero column {first.name}), so a step cannot be "
                           "tracked", ("reference",), EXPECTED)
    x_ref = tuple(R if i == k else sp.Integer(0) for i in range(len(states)))
    return x_ref, sp.Rational(ref)
