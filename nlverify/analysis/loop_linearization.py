"""The loop's linear parts at its nominal equilibrium: the plant P from u to the measured
ŷ (and to y), the controller K from (ŷ, r) to u, each the Jacobian at x*.

The loop is broken at the plant input, where the controller's u enters the plant. With
u = K ŷ (K as the controller acts, its sign included), the loop transfer in the negative
feedback convention is L = −K P and the closed loop's characteristic is det(I + L). A
sampled controller gives the discrete parts: the plant exactly under the zero-order hold
(sampled at the instants the controller measures), the controller discretized as the
spec asks (:func:`nlverify.model.discretize.discretize`), as the simulator runs them.

Derivatives are taken only away from the kinks that :mod:`nlverify.expr.functions`
declares: at x* on a kink there is no linearization and the reason says so.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import sympy as sp

from nlverify.expr.compile import as_expr
from nlverify.expr.selection import selection_jacobian, switching_arguments
from nlverify.model.discretize import discretize, zoh_plant
from nlverify.model.lti import StateSpaceMatrices
from nlverify.model.system import R, System, T

_ON_KINK = 1e-9  # a switching argument this small (relative to 1 + |x*|) puts x* on its kink


@dataclasses.dataclass(frozen=True)
class LoopParts:
    """P: (u) → (ŷ, y) and K: (ŷ, r) → u at x*, continuous or sampled (``dt`` > 0)."""

    plant: StateSpaceMatrices
    controller: StateSpaceMatrices
    n_measured: int  # the first outputs of ``plant`` are ŷ, the rest y
    dt: float = 0.0  # 0: continuous; else the sample period
    method: str = ""  # the controller's discretization when sampled
    plant_states: tuple[str, ...] = ()
    controller_states: tuple[str, ...] = ()
    inputs: tuple[str, ...] = ()  # u
    outputs: tuple[str, ...] = ()  # y


@dataclasses.dataclass(frozen=True)
class Linearized:
    """The loop's parts, or why it has none."""

    parts: LoopParts | None
    reason: str = ""


def linearize_loop(system: System, center: Mapping[sp.Symbol, float]) -> Linearized:
    """P and K of the System's loop at the equilibrium ``center`` (every loop state's
    value) with every free disturbance zero; sampled when the controller is."""
    if any(as_expr(e).has(T) for e in system.loop.rhs):
        return Linearized(None, "the loop is time-varying (the reference or a signal depends "
                                "on t): it has no equilibrium to linearize at")
    loop = system.loop
    x = np.array([float(center[s]) for s in loop.states])
    zero_w = np.zeros(len(loop.w))
    point: dict[sp.Symbol, Any] = {s: float(center[s]) for s in loop.states}
    point.update({s: 0.0 for s in loop.w})
    point.update({s: float(v) for s, v in zip(system.u, loop.signal("u", 0.0, x, zero_w),
                                              strict=True)})
    point.update({s: float(v) for s, v in zip(system.yhat, loop.signal("yhat", 0.0, x, zero_w),
                                              strict=True)})
    point[R] = float(as_expr(system.reference))
    plant, controller = system.plant, system.controller
    at_r = {R: as_expr(system.reference)}
    plant_out = [*system.measured, *plant.outputs]
    controller_exprs = [as_expr(e).xreplace(at_r) for e in (*controller.dynamics,
                                                            *controller.outputs)]
    point = {k: as_expr(v) for k, v in point.items()}  # exact: xreplace keeps expressions
    kink = _kink_at([*plant.dynamics, *plant_out, *controller_exprs], point)
    if kink:
        return Linearized(None, f"x* lies on the kink of {kink} = 0: the loop has no "
                                "linearization there")
    P = _block(plant.states, plant.dynamics, plant_out, system.u, point)
    # the controller's r enters as an input beside ŷ, so the nominal closed loop's
    # response to a reference step follows from the same matrices
    K = _block(controller.states, [as_expr(e) for e in controller.dynamics],
               [as_expr(e) for e in controller.outputs], (*system.yhat, R), point)
    if not all(np.isfinite(m).all() for b in (P, K) for m in (b.A, b.B, b.C, b.D)):
        return Linearized(None, "the loop is not differentiable at x* (a Jacobian entry is "
                                "not finite)")
    parts = LoopParts(P, K, len(system.measured), plant_states=plant.state_names,
                      controller_states=controller.state_names,
                      inputs=tuple(s.name for s in system.u), outputs=system.output_names)
    return Linearized(parts) if system.sampling is None else _sampled(system, parts)


def _sampled(system: System, parts: LoopParts) -> Linearized:
    """The parts as the sampled loop runs them: the plant under the hold, the controller
    discretized by the spec's method."""
    assert system.sampling is not None
    rate, method = float(system.sampling.rate_hz), str(system.sampling.method)
    if method in ("zoh", "tustin") and system.controller_lti is None:
        return Linearized(None, f"method '{method}' discretizes an LTI controller; the "
                                f"'{system.controller_form}' controller is not one")
    P, K = parts.plant, parts.controller
    if np.any(P.D[:parts.n_measured]):
        return Linearized(None, "the measured output depends on u directly: the sampled "
                                "loop measures it before u is put out")
    period = 1.0 / rate
    Phi, Gamma = zoh_plant(P.A, P.B, period) if P.n_states else (P.A, P.B)
    Ad, Bd, Cd, Dd = discretize(K, period, method)
    return Linearized(dataclasses.replace(
        parts, plant=StateSpaceMatrices(Phi, Gamma, P.C, P.D),
        controller=StateSpaceMatrices(Ad, Bd, Cd, Dd), dt=period, method=method))


def _kink_at(exprs: Sequence[sp.Expr], point: Mapping[sp.Symbol, sp.Expr]) -> str:
    """The first switching argument that vanishes at the point ('' when none does)."""
    scale = 1.0 + max((abs(float(v)) for v in point.values()), default=0.0)
    for g in switching_arguments([as_expr(e) for e in exprs]):
        value = complex(as_expr(g).xreplace(dict(point)).evalf())
        if abs(value) <= _ON_KINK * scale:
            return str(g)
    return ""


def _block(states: Sequence[sp.Symbol], dynamics: Sequence[sp.Expr],
           outputs: Sequence[sp.Expr], inputs: Sequence[sp.Symbol],
           point: Mapping[sp.Symbol, sp.Expr]) -> StateSpaceMatrices:
    """(A, B, C, D) of (dynamics, outputs) in (states, inputs) at the point: away from
    every kink the selected piece's Jacobian is the Jacobian."""
    variables = [*states, *inputs]
    exprs = [as_expr(e) for e in (*dynamics, *outputs)]
    n, m = len(states), len(inputs)
    if not exprs:
        return StateSpaceMatrices(np.zeros((0, 0)), np.zeros((0, m)), np.zeros((0, 0)),
                                  np.zeros((0, m)))
    J = selection_jacobian(exprs, variables).xreplace(dict(point)) if variables else \
        sp.zeros(len(exprs), 0)
    M = np.array(J.evalf().tolist(), dtype=float).reshape(len(exprs), len(variables))
    return StateSpaceMatrices(M[:n, :n], M[:n, n:], M[n:, :n], M[n:, n:])
