"""The closed loop of a System as the few expression groups a simulator evaluates.

Every group is a tuple of expressions of the arguments ``(t, x, a, w, p)``: time, a state
vector, an auxiliary vector (the held input or the held measurement), the free
disturbance signals and the per-trajectory parameters (parameters a System keeps
symbolic). Engines compile the groups (numpy, numba) and never look at sympy again.

Continuous controller: ``rhs`` is the whole loop, ``signals`` gives (y, u, r).
Sampled controller: the fast part x = (plant states, generated disturbance states) with
``a`` = the held controller output; ``measure`` is ŷ = measured + u2; the controller
group has x = controller states and ``a`` = ŷ held over the sample, and ``step`` says how
a sample advances it: ``rk4`` / ``euler`` integrate ``control_rhs`` over one period,
``map`` sets the state to ``control_rhs`` (a discretized LTI controller).
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Literal

import numpy as np
import sympy as sp

from nlverify.errors import ModelError
from nlverify.expr.compile import numerically_stable_form
from nlverify.expr.parse import exact
from nlverify.model.discretize import discretize
from nlverify.model.lti import rational_matrix
from nlverify.model.newton import numeric_inverses
from nlverify.model.system import R, System, T
from nlverify.spec.models import SAMPLING_METHODS

Step = Literal["rk4", "euler", "map"]
Sampling = tuple[float, str] | Literal["spec", "continuous"]


@dataclasses.dataclass(frozen=True)
class Group:
    """Expressions of (t, x, a, w, p) with the symbols of each argument."""

    exprs: tuple[sp.Expr, ...]
    x: tuple[sp.Symbol, ...]
    a: tuple[sp.Symbol, ...]

    def key(self) -> str:
        return self._key

    @functools.cached_property
    def _key(self) -> str:
        # Printed once per Group (milliseconds of sympy printing; the engine asks for the
        # key on every batch), and shared by the models dataclasses.replace derives.
        # A numeric inverse prints as Minv_k(z) whatever M it inverts: the Ms are part of
        # the key, or two models differing only in M would share compiled code.
        return repr((self.exprs, self.x, self.a, numeric_inverses(self.exprs)))


@dataclasses.dataclass(frozen=True)
class SimModel:
    """What a simulator needs of a System, in one of two modes."""

    mode: Literal["continuous", "sampled"]
    state_names: tuple[str, ...]
    x0: np.ndarray
    fast_index: np.ndarray      # loop-state indices of the fast (continuous) part
    control_index: np.ndarray   # loop-state indices of the sampled controller
    w: tuple[sp.Symbol, ...]
    p: tuple[sp.Symbol, ...]
    p_nominal: np.ndarray
    n_y: int
    n_u: int
    rhs: Group                  # fast part
    signals: Group              # (y..., u..., r)
    measure: Group | None = None
    control_rhs: Group | None = None
    control_out: Group | None = None
    step: Step = "rk4"
    period: float = 0.0

    @property
    def n_states(self) -> int:
        return len(self.state_names)

    def groups(self) -> dict[str, Group]:
        names = ("rhs", "signals", "measure", "control_rhs", "control_out")
        return {n: g for n in names if (g := getattr(self, n)) is not None}

    def key(self) -> str:
        """A structural key: equal models compile to the same kernels."""
        return self._key

    @functools.cached_property
    def _key(self) -> str:
        # computed once per SimModel: the kernels' caches look it up several times a batch
        return repr((self.mode, self.step, self.period, self.w, self.p,
                     tuple(g.key() for g in self.groups().values())))


def _stable(exprs: tuple[sp.Expr, ...] | list[sp.Expr]) -> tuple[sp.Expr, ...]:
    return tuple(numerically_stable_form(e if isinstance(e, sp.Basic) else exact(e))
                 for e in exprs)


def free_parameters(system: System) -> tuple[sp.Symbol, ...]:
    """The parameters a System keeps symbolic (to be given per trajectory), by name."""
    known = {T, R, *system.loop.states, *system.loop.w, *system.yhat, *system.u}
    free: set[sp.Symbol] = set()
    for e in (*system.loop.rhs, *[s for v in system.loop.signals.values() for s in v]):
        free |= e.free_symbols - known
    return tuple(sorted(free, key=lambda s: s.name))


def resolve_sampling(system: System, sampling: Sampling) -> tuple[float, str] | None:
    if sampling == "continuous":
        return None
    if sampling == "spec":
        s = system.sampling
        return None if s is None else (float(s.rate_hz), str(s.method))
    rate, method = sampling
    if not rate > 0 or method not in SAMPLING_METHODS:
        raise ModelError(f"sampling ({rate} Hz, {method}): the rate must be positive and the "
                         f"method one of {', '.join(SAMPLING_METHODS)}")
    return float(rate), method


def sim_model(system: System, sampling: Sampling = "spec") -> SimModel:
    """The simulation view of a System (cached per System and sampling).

    A System with a :class:`~nlverify.model.system.Runtime` view is simulated on the
    view's expressions (its parameters symbols, one model for every value) with this
    System's values as the nominal parameter vector.

    Raises
    ------
    ModelError
        For ``zoh`` / ``tustin`` on a controller that is not LTI on e = r - ŷ.
    """
    return _view(_Ref(system), sampling)


@functools.lru_cache(maxsize=64)
def _view(ref: _Ref, sampling: Sampling) -> SimModel:
    # One object per System and sampling, a Runtime view's too: the engine asks once per
    # batch, and the caches found by identity (numpy functions, domain replay) keep it.
    system = ref.system
    runtime = system.runtime
    if runtime is None or runtime.loop is not system.loop:
        return _sim_model(ref, sampling)
    model = _sim_model(_Ref(runtime.system), sampling)
    return dataclasses.replace(model, p_nominal=nominal_parameters(model.p, system))


def nominal_parameters(p: tuple[sp.Symbol, ...], system: System) -> np.ndarray:
    """The doubles of the parameters ``p`` in ``system``: each the double its exact
    rational (what the System folds) rounds to, so a runtime value is the folded one."""
    return np.array([float(exact(system.parameters.get(s.name, 0.0))) for s in p],
                    dtype=float)


class _Ref:
    """Identity-hashed wrapper: a System (with dict fields) is not hashable itself."""

    def __init__(self, system: System) -> None:
        self.system = system

    def __hash__(self) -> int:
        return id(self.system)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, _Ref) and other.system is self.system


@functools.lru_cache(maxsize=64)
def _sim_model(ref: _Ref, sampling: Sampling) -> SimModel:
    system = ref.system
    loop = system.loop
    p = free_parameters(system)
    p_nominal = nominal_parameters(p, system)
    sig = loop.signals
    n_y, n_u = len(sig["y"]), len(sig["u"])
    resolved = resolve_sampling(system, sampling)
    if resolved is None:
        all_states = np.arange(len(loop.states))
        return SimModel("continuous", loop.state_names, loop.x0.copy(), all_states,
                        np.zeros(0, dtype=int), loop.w, p, p_nominal, n_y, n_u,
                        Group(_stable(loop.rhs), loop.states, ()),
                        Group(_stable([*sig["y"], *sig["u"], *sig["r"]]), loop.states, ()))
    rate, method = resolved
    n_plant, n_ctrl = len(system.plant.states), len(system.controller.states)
    generated = tuple(loop.generated_states)
    fast_index = np.array([*range(n_plant), *generated], dtype=int)
    control_index = np.arange(n_plant, n_plant + n_ctrl, dtype=int)
    fast_states = tuple(loop.states[i] for i in fast_index)
    held = tuple(sp.Symbol(f"_held_{s.name}", real=True) for s in system.u)
    u1 = system.channel("u1")
    u2 = system.channel("u2")
    assert u1 is not None and u2 is not None
    # The actuator disturbance acts on the plant in continuous time, after the hold.
    applied = {s: h + d for s, h, d in zip(system.u, held, u1.symbols, strict=True)}
    gen_dyn = [d for c in system.channels if c.generated for d in c.dynamics]
    rhs = Group(_stable([*(f.xreplace(applied) for f in system.plant.dynamics), *gen_dyn]),
                fast_states, held)
    y = [o.xreplace(applied) for o in system.plant.outputs]
    signals = Group(_stable([*y, *applied.values(), system.reference]), fast_states, held)
    measure = Group(_stable([m.xreplace(applied) + d for m, d in
                             zip(system.measured, u2.symbols, strict=True)]), fast_states, held)
    ctrl = system.controller
    at_r = {R: system.reference}
    period = 1.0 / rate
    if method in ("rk4", "euler"):
        c_rhs = [f.xreplace(at_r) for f in ctrl.dynamics]
        c_out = [o.xreplace(at_r) for o in ctrl.outputs]
        step: Step = method  # type: ignore[assignment]
    else:
        c_rhs, c_out = _discretized(system, period, method)
        step = "map"
    control_rhs = Group(_stable(c_rhs), ctrl.states, system.yhat)
    control_out = Group(_stable(c_out), ctrl.states, system.yhat)
    return SimModel("sampled", loop.state_names, loop.x0.copy(), fast_index, control_index,
                    loop.w, p, p_nominal, n_y, n_u, rhs, signals, measure, control_rhs,
                    control_out, step, period)


def _discretized(system: System, period: float, method: str
                 ) -> tuple[list[sp.Expr], list[sp.Expr]]:
    """x_c[k+1] and u[k] of the LTI controller discretized by scipy ``cont2discrete``.

    Raises
    ------
    ModelError
        When the controller is not LTI, or its tustin discretization does not exist.
    """
    lti = system.controller_lti
    if lti is None:
        raise ModelError(f"sampling method '{method}' discretizes an LTI controller, but the "
                         f"'{system.controller_form}' controller is not LTI on e = r - y; use "
                         "method rk4 or euler")
    yhat = system.yhat
    e = sp.Matrix([R - yhat[0], *(-s for s in yhat[1:])]).xreplace({R: system.reference})
    xc = sp.Matrix(system.controller.states)
    if lti.n_states == 0:
        return [], list(rational_matrix(lti.D) @ e)
    # exact rationals of the doubles: sp.Matrix(floats) would reach the kernel at 15 digits
    Ad, Bd, Cd, Dd = (rational_matrix(a) for a in discretize(lti, period, method))
    return list(Ad @ xc + Bd @ e), list(Cd @ xc + Dd @ e)
