"""The built system: symbolic blocks, disturbance channels and the assembled closed loop.

Conventions (python-control's): argument order ``(t, x, w)``; arrays of trajectories have
shape ``(N, n_states)``.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Literal

import numpy as np
import sympy as sp

from nlverify.expr.compile import VectorFunction, compile_vector
from nlverify.model.lti import StateSpaceMatrices
from nlverify.spec.models import LambdaProgram, PeriodicSignal, Sampling

T = sp.Symbol("t", real=True)
R = sp.Symbol("r", real=True)


@dataclasses.dataclass(frozen=True)
class Block:
    """A symbolic ODE block x' = dynamics, out = outputs (possibly without states)."""

    states: tuple[sp.Symbol, ...]
    x0: tuple[float, ...]
    dynamics: tuple[sp.Expr, ...]
    outputs: tuple[sp.Expr, ...]

    @property
    def state_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.states)


@dataclasses.dataclass(frozen=True)
class Channel:
    """A disturbance channel: actuator (u1), sensor (u2) or exogenous (named in the plant).

    A free channel is any signal with |w_i(t)| <= bound_i; a generated one is the state of
    ``dynamics`` started anywhere in |w(0)| <= initial_bound. A free channel may declare
    its ``periodic`` signal (within its bound): the checks that quantify over the bounded
    signals still take every one; those that drive the loop with one (harmonics) take it.
    """

    name: str
    role: Literal["actuator", "sensor", "exogenous"]
    symbols: tuple[sp.Symbol, ...]
    bound: tuple[float, ...] = ()
    dynamics: tuple[sp.Expr, ...] = ()
    initial_bound: float = 0.0
    periodic: PeriodicSignal | None = None

    @property
    def generated(self) -> bool:
        return bool(self.dynamics)

    @property
    def absent(self) -> bool:
        return not self.generated and all(b == 0 for b in self.bound)


@dataclasses.dataclass(frozen=True)
class AlgebraicMap:
    """A named static map of the design (M, M⁻¹, F, C_P, ...), for incremental analysis."""

    name: str
    inputs: tuple[sp.Symbol, ...]
    outputs: tuple[sp.Expr, ...]
    description: str = ""


@dataclasses.dataclass(frozen=True)
class LStructure:
    """What the 𝓛(M, P, F) form of the plant says, for the theory verdicts."""

    M: AlgebraicMap
    M_inverse: AlgebraicMap
    F: AlgebraicMap
    P: StateSpaceMatrices
    M_is_identity: bool
    C_P: StateSpaceMatrices | AlgebraicMap | None = None  # set for undo designs


@dataclasses.dataclass(frozen=True)
class ClosedLoop:
    """x' = f(t, x, w) with x = (plant, controller, generated disturbances), w the free
    disturbance signals; ``signals`` are named output functions of (t, x, w)."""

    states: tuple[sp.Symbol, ...]
    x0: np.ndarray
    w: tuple[sp.Symbol, ...]
    w_bound: np.ndarray
    rhs: tuple[sp.Expr, ...]
    signals: dict[str, tuple[sp.Expr, ...]]
    generated_states: tuple[int, ...]  # indices into states
    generated_initial_bound: np.ndarray

    @property
    def state_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.states)

    @property
    def w_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.w)

    # The compiled functions are closures (not picklable): a loop sent to another process
    # goes without them and compiles them again there when first used.
    _COMPILED = ("_rhs_fn", "_signal_fns")

    def __getstate__(self) -> dict[str, object]:
        return {k: v for k, v in self.__dict__.items() if k not in self._COMPILED}

    def __setstate__(self, state: dict[str, object]) -> None:
        self.__dict__.update(state)

    @functools.cached_property
    def _rhs_fn(self) -> VectorFunction:
        return compile_vector(self.rhs, [T, *self.states, *self.w])

    @functools.cached_property
    def _signal_fns(self) -> dict[str, VectorFunction]:
        return {k: compile_vector(v, [T, *self.states, *self.w]) for k, v in self.signals.items()}

    def f(self, t: float | np.ndarray, x: np.ndarray, w: np.ndarray) -> np.ndarray:
        """Vectorized right-hand side: x of shape (N, n) or (n,), w of shape (N, m) or (m,)."""
        x2, w2 = np.atleast_2d(x), np.atleast_2d(w)
        out = self._rhs_fn(t, *x2.T, *w2.T).T
        return out if np.ndim(x) == 2 else out[0]

    def signal(self, name: str, t: float | np.ndarray, x: np.ndarray, w: np.ndarray
               ) -> np.ndarray:
        """A named signal (y, u, r, e, yhat, ...) with shape (N, k) or (k,)."""
        x2, w2 = np.atleast_2d(x), np.atleast_2d(w)
        out = self._signal_fns[name](t, *x2.T, *w2.T).T
        return out if np.ndim(x) == 2 else out[0]


@dataclasses.dataclass(frozen=True, eq=False)
class Runtime:
    """The simulation's view of a System whose parameters ``names`` were given values
    (``--set``, a sweep's point, a campaign's axis, a replayed run's overrides): the same
    spec built with those parameters left as symbols, so that every value runs on one
    compiled model and takes the value as a runtime double (``System.parameters``), the
    double the folded value rounds to. Everything else (certificates, equilibria,
    Jacobians) keeps the System's exact rationals.

    ``loop`` is the folded loop this view stands for: a System given another loop
    (``dataclasses.replace``) no longer matches it and is simulated as it is.
    """

    names: tuple[str, ...]
    system: System
    loop: ClosedLoop


@dataclasses.dataclass(frozen=True)
class System:
    """Everything the checks need about one spec, with parameters substituted.

    ``plant`` dynamics are expressions of the plant states, ``u`` and exogenous channels;
    ``plant.outputs`` are y. ``controller`` dynamics and outputs are expressions of its
    states, the measured signals ``yhat`` (measurement + sensor disturbance), ``r`` and t.
    """

    name: str
    plant: Block
    u: tuple[sp.Symbol, ...]
    output_names: tuple[str, ...]
    measured: tuple[sp.Expr, ...]
    yhat: tuple[sp.Symbol, ...]
    controller: Block
    controller_form: str
    controller_lti: StateSpaceMatrices | None  # when the whole controller is LTI on r − ŷ
    reference: sp.Expr
    sampling: Sampling | None
    channels: tuple[Channel, ...]
    parameters: dict[str, float]
    maps: tuple[AlgebraicMap, ...]
    structure: LStructure | None
    loop: ClosedLoop
    lambda_program: LambdaProgram | None = None  # the spec's block, checked when built
    spec_file: str = ""  # the spec's path (a CSV log is read relative to it)
    # what the simulation compiles instead (see Runtime); not part of the System's value
    runtime: Runtime | None = dataclasses.field(default=None, compare=False)

    def channel(self, name: str) -> Channel | None:
        return next((c for c in self.channels if c.name == name), None)
