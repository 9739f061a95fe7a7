"""The spec's plant in closed loop with an LTI controller, simulated by the project's
reference engine (scipy ``solve_ivp``, DOP853, rtol 1e-9, atol 1e-12, continuous
controller): the data under C₀ and the re-simulation under C(λ*)."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import numpy as np
import sympy as sp

from nlverify.model.build import assemble
from nlverify.model.lti import StateSpaceMatrices, rational_matrix
from nlverify.model.system import Block, R, System
from nlverify.sim.disturbances import constant
from nlverify.sim.engine import SimulationSettings, simulate_batch
from nlverify.youla.signals import DataLog
from nlverify.youla.transfer import Rational


@dataclasses.dataclass(frozen=True, eq=False)
class LoopRun:
    """One closed-loop run: the log the controller would record, and whether it escaped."""

    log: DataLog
    diverged: bool
    escape_time: float | None


def _fresh_prefix(system: System, n: int) -> str:
    names = {s.name for s in system.loop.states} | {
        s.name for e in system.loop.rhs for s in e.free_symbols}
    prefix = "xq"
    while any(f"{prefix}{i + 1}" in names for i in range(n)):
        prefix += "_"
    return prefix


def with_controller(system: System, controller: Rational) -> System:
    """The system with its controller replaced by u = C(r − ŷ) (continuous, LTI)."""
    A, B, C, D = controller.state_space()
    m = StateSpaceMatrices(A, B, C, D)
    prefix = _fresh_prefix(system, m.n_states)
    xs = sp.Matrix([sp.Symbol(f"{prefix}{i + 1}", real=True) for i in range(m.n_states)])
    e = sp.Matrix([R - system.yhat[0]])
    if m.n_states:
        xdot = rational_matrix(A) @ xs + rational_matrix(B) @ e
        out = rational_matrix(C) @ xs + rational_matrix(D) @ e
    else:
        xdot, out = sp.Matrix([]), rational_matrix(D) @ e
    block = Block(tuple(xs), (0.0,) * m.n_states, tuple(xdot), tuple(sp.expand(o) for o in out))
    loop = assemble(system.plant, system.u, system.measured, system.yhat, block,
                    system.reference, list(system.channels))
    return dataclasses.replace(system, controller=block, controller_lti=m, controller_form="tf",
                               sampling=None, loop=loop)


def simulate_loop(system: System, controller: Rational, horizon: float, dt: float,
                  disturbance: Mapping[str, float]) -> LoopRun:
    """Simulate the spec's plant under C from rest with constant disturbances; the log is
    (t, û = 0, ŷ = r, u = the controller's output, y = the measured output ŷ_meas)."""
    closed = with_controller(system, controller)
    loop = closed.loop
    w = np.array([disturbance.get(name, 0.0) for name in loop.w_names], dtype=float)
    settings = SimulationSettings(horizon=horizon, dt=dt, keep=("0",), sampling="continuous")
    result = simulate_batch(closed, constant(w[None, :]), settings, engine="reference")
    trace = result.traces["0"]
    t = trace.t
    ww = np.tile(w, (len(t), 1))
    # the applied input is the controller's output plus the actuator disturbance u1
    u = loop.signal("u", t, trace.x, ww)[:, 0] - disturbance.get("u1", 0.0)
    y = loop.signal("yhat", t, trace.x, ww)[:, 0]
    r = loop.signal("r", t, trace.x, ww)[:, 0]
    escape = float(result.escape_time[0]) if result.diverged[0] else None
    return LoopRun(DataLog(t, np.zeros_like(t), r, u, y, "simulation"), bool(result.diverged[0]),
                   escape)
