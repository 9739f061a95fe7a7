"""The one-step map of a linear plant under a sampled linear controller.

The simulator's convention: at t_k = kT the measurement ŷ_k = C_p x_p(t_k) is taken, the
controller puts out u_k = C_d x_c[k] + D_d ŷ_k at once and steps to x_c[k+1] = A_d x_c[k]
+ B_d ŷ_k; u_k is held on [t_k, t_{k+1}). With the plant exact under the hold,
x_p(t_{k+1}) = Φ x_p(t_k) + Γ u_k, so the loop state z = (x_p, x_c) obeys z[k+1] = Φ_cl z[k]
(plus terms in r and the disturbances), and the loop is stable iff every eigenvalue of
Φ_cl lies in |z| < 1.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from nlverify.analysis.linear_gain import LinearBlock, linear_block
from nlverify.errors import ModelError
from nlverify.model.discretize import discretize, loop_map, zoh_plant
from nlverify.model.lti import StateSpaceMatrices
from nlverify.model.system import R, System


@dataclasses.dataclass(frozen=True)
class SampledLoop:
    """Φ_cl of the sampled loop, or why it has none."""

    matrix: np.ndarray | None
    reason: str = ""  # why there is no matrix (a nonlinear loop, ...)


def _plant(system: System) -> LinearBlock | None:
    p = system.plant
    return linear_block(p.states, p.dynamics, system.measured, system.u)


def _controller(system: System) -> LinearBlock | None:
    c = system.controller
    at_r = {R: system.reference}
    return linear_block(c.states, [d.xreplace(at_r) for d in c.dynamics],
                        [o.xreplace(at_r) for o in c.outputs], system.yhat)


def sampled_loop(system: System, rate_hz: float, method: str) -> SampledLoop:
    """Φ_cl of the System's loop sampled at ``rate_hz`` with the controller discretized by
    ``method`` (zoh / tustin: the spec's LTI controller through ``cont2discrete``, as the
    simulator does; euler / rk4: one step of the controller's ODE).

    Raises
    ------
    ModelError
        When the controller cannot be discretized (tustin at a rate with 2·rate a pole).
    """
    period = 1.0 / rate_hz
    plant = _plant(system)
    if plant is None:
        return SampledLoop(None, "the plant is not linear time-invariant in its states and "
                                 "input")
    if np.any(plant.D):
        return SampledLoop(None, "the measured output depends on u directly")
    controller = _controller(system)
    if controller is None:
        return SampledLoop(None, f"the '{system.controller_form}' controller is not linear "
                                 "time-invariant in its states and the measurement")
    if method in ("zoh", "tustin"):
        lti = system.controller_lti
        if lti is None:
            return SampledLoop(None, f"method '{method}' discretizes an LTI controller; the "
                                     f"'{system.controller_form}' controller is not one")
        Ad, Bd, Cd, Dd = discretize(lti, period, method)
        # the LTI form acts on e = (r − ŷ₁, −ŷ₂, ...): ∂e/∂ŷ = −I
        Bd, Dd = -Bd, -Dd
    else:
        Ad, Bd, Cd, Dd = discretize(StateSpaceMatrices(controller.A, controller.B,
                                                       controller.C, controller.D),
                                    period, method)
    Phi, Gamma = zoh_plant(plant.A, plant.B, period)
    return SampledLoop(loop_map(Phi, Gamma, plant.C, Ad, Bd, Cd, Dd))


def sampled_loop_or_error(system: System, rate_hz: float, method: str) -> SampledLoop:
    """:func:`sampled_loop`, with a discretization that does not exist as the reason."""
    try:
        return sampled_loop(system, rate_hz, method)
    except ModelError as exc:
        return SampledLoop(None, exc.message)
