"""Margins, frequency and step-response figures of a linearized single-input loop, by
python-control.

From the loop's parts (:mod:`nlverify.analysis.loop_linearization`): L = −K P broken at
the plant input, S = 1/(1 + L), and the nominal closed loop from the reference r to the
first output y. Every figure is python-control's: ``stability_margins`` (gain and phase
margins, the stability margin min|1 + L| whose inverse is the sensitivity peak Ms),
``disk_margins`` (balanced, skew 0) on a frequency grid, ``bandwidth`` of the closed loop,
``step_response`` and ``step_info``. The delay margin is the least phase margin over the
gain crossovers divided by its crossover frequency. These are numerical properties of the
linearization, not proofs about the nonlinear loop.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from typing import Any

import numpy as np

from nlverify.analysis.loop_linearization import LoopParts
from nlverify.model.lti import StateSpaceMatrices
from nlverify.model.stability import stability

SETTLING_BAND = 0.02  # settling time: within 2% of the final value from then on
_GRID = 4000  # frequencies of the disk-margin grid


@dataclasses.dataclass(frozen=True)
class StepFigures:
    """The nominal closed loop's unit step response r → y, on python-control's time grid.

    ``overshoot`` is a fraction of the final value (NaN, as the settling and rise times,
    when the final value is 0); ``settling_time`` the first grid time
    after which the response stays within :data:`SETTLING_BAND` of it; ``grid_step`` the
    spacing of the grid (the true settling time is at least ``settling_time −
    grid_step``); ``steady_state_error`` is 1 − the closed loop's DC gain.
    """

    overshoot: float
    settling_time: float
    rise_time: float
    peak: float
    peak_time: float
    steady_state_error: float
    final_value: float
    grid_step: float
    horizon: float


@dataclasses.dataclass(frozen=True)
class LoopFigures:
    """What python-control says about the loop; None where a figure does not exist."""

    dt: float
    gain_margin: float  # a factor (inf: no phase crossover)
    phase_margin_deg: float
    delay_margin: float  # seconds
    gain_crossover: float  # rad/s
    phase_crossover: float
    stability_margin: float  # min |1 + L|
    sensitivity_peak: float  # Ms = 1 / min |1 + L|
    disk_margin: float
    disk_gain_margin: float  # a factor
    disk_phase_margin_deg: float
    bandwidth: float | None  # rad/s, of r → y; None for a sampled loop
    closed_loop_poles: tuple[complex, ...]
    stable: bool  # decided by the exact pole test (:func:`nlverify.model.stability.stability`)
    step: StepFigures | None  # None when the closed loop is unstable

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {k: _number(v) for k, v in dataclasses.asdict(self).items()
                               if k not in ("closed_loop_poles", "step")}
        out["closed_loop_poles"] = [[p.real, p.imag] for p in self.closed_loop_poles]
        out["step"] = None if self.step is None else {
            k: _number(v) for k, v in dataclasses.asdict(self.step).items()}
        return out


def _number(value: Any) -> Any:
    """JSON has no infinity: an infinite margin is written "inf"."""
    if isinstance(value, float) and not math.isfinite(value):
        return "inf" if value > 0 else ("-inf" if value < 0 else None)
    return value


def state_space(m: StateSpaceMatrices, dt: float, inputs: list[str], outputs: list[str]
                ) -> Any:
    """A python-control StateSpace of the matrices (dt 0: continuous)."""
    import control

    return control.ss(m.A, m.B, m.C, m.D, dt, inputs=inputs, outputs=outputs)


def loop_transfer(parts: LoopParts) -> Any:
    """L = −K P, broken at the plant input (python-control StateSpace)."""
    ny = parts.n_measured
    P = parts.plant
    K = parts.controller
    plant = state_space(StateSpaceMatrices(P.A, P.B, P.C[:ny], P.D[:ny]), parts.dt,
                        _names("u", P.n_inputs), _names("yhat", ny))
    controller = state_space(StateSpaceMatrices(K.A, K.B[:, :ny], K.C, K.D[:, :ny]),
                             parts.dt, _names("yhat", ny), _names("u", K.n_outputs))
    return (-(controller * plant)).copy(name="L")


def closed_loop(parts: LoopParts) -> Any:
    """The nominal closed loop from r to the outputs y (python-control interconnect)."""
    import control

    ny, P = parts.n_measured, parts.plant
    plant = state_space(P, parts.dt, _names("u", P.n_inputs),
                        [*_names("yhat", ny), *_names("y", P.n_outputs - ny)])
    controller = state_space(parts.controller, parts.dt, [*_names("yhat", ny), "r"],
                             _names("u", P.n_inputs))
    return control.interconnect([plant, controller], inplist=["r"],
                                outlist=_names("y", P.n_outputs - ny))


def single_input_reason(parts: LoopParts) -> str | None:
    """Why the margins do not apply: broken at the plant input, L = −K P is scalar for a
    plant with one input u, however many outputs the controller measures."""
    if parts.plant.n_inputs != 1:
        return (f"the plant has {parts.plant.n_inputs} inputs: L = −K P at the plant input "
                "is a matrix, and margins are computed for loops with one input u only")
    if parts.plant.n_outputs - parts.n_measured < 1:
        return "the plant has no output y"
    return None


def loop_figures(parts: LoopParts) -> LoopFigures:
    """Every figure of a single-input loop (the module docstring); :func:`single_input_reason`
    first."""
    import control

    L = loop_transfer(parts)
    T = closed_loop(parts)[0, 0]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # python-control's notes on its own methods
        omega = _grid(L, parts.dt)
        # python-control's polynomial method is ill-conditioned for a sampled loop at a
        # high rate (poles crowd z = 1): its margins then come from the interpolated
        # frequency response on the grid
        data = control.frd(L, omega, smooth=True) if parts.dt else L
        gm, pm, sm, wpc, wgc, _ = (float(v) for v in control.stability_margins(data))
        _, pms, _, _, wgcs, _ = control.stability_margins(data, returnall=True)
        # min |1 + L| where it has a stationary point, on the grid, or as ω → ∞ (1/s
        # has no stationary point; a sampled loop's grid ends at the Nyquist frequency)
        edge = [] if parts.dt else [abs(1 + float(np.asarray(L.D).reshape(-1)[0]))]
        sm = min(sm, float(np.min(np.abs(1 + _response(L, omega)))), *edge)
        dm, dgm, dpm = (float(v) for v in control.disk_margins(L, omega))
        # the exact pole test on the linearization's (floating-point) matrices
        verdict = stability(np.asarray(T.A, dtype=float),
                            "discrete" if parts.dt else "continuous")
        poles, stable = tuple(complex(p) for p in verdict.poles), verdict.stable
        bandwidth = _bandwidth(T) if stable and not parts.dt else None
        step = _step(T) if stable else None
    return LoopFigures(
        dt=parts.dt, gain_margin=gm, phase_margin_deg=pm, delay_margin=_delay(pms, wgcs),
        gain_crossover=wgc, phase_crossover=wpc, stability_margin=sm,
        sensitivity_peak=1.0 / sm if sm > 0 else math.inf, disk_margin=dm,
        disk_gain_margin=dgm, disk_phase_margin_deg=dpm, bandwidth=bandwidth,
        closed_loop_poles=poles, stable=stable, step=step)


def _bandwidth(T: Any) -> float | None:
    """python-control's −3 dB bandwidth (below the DC gain), None for a DC gain of 0
    (where "3 dB below" means nothing) or where it finds no crossing."""
    import control

    if abs(float(control.dcgain(T))) <= 1e-12:
        return None
    try:
        value = float(control.bandwidth(T))
    except ValueError:  # its root finder finds no crossing
        return None
    return None if math.isnan(value) else value


def _names(prefix: str, count: int) -> list[str]:
    return [f"{prefix}[{i}]" for i in range(count)]


def _delay(phase_margins: Any, crossovers: Any) -> float:
    """min over the gain crossovers of pm/ω (a negative margin: 0, no delay is tolerated)."""
    delays = [max(math.radians(float(p)), 0.0) / float(w)
              for p, w in zip(np.atleast_1d(phase_margins), np.atleast_1d(crossovers),
                              strict=True) if float(w) > 0 and math.isfinite(float(p))]
    return min(delays, default=math.inf)


def _grid(L: Any, dt: float) -> np.ndarray:
    """python-control's frequency range for L, a decade wider each side (up to the
    Nyquist frequency of a sampled loop), at :data:`_GRID` points."""
    import control

    default = control.frequency_response(L).omega
    low, high = float(default[0]) / 10, float(default[-1]) * 10
    if dt:
        high = min(high, math.pi / dt)
    return np.logspace(math.log10(low), math.log10(high), _GRID)


def _response(L: Any, omega: np.ndarray) -> np.ndarray:
    """L(jω) (scalar) at the frequencies."""
    import control

    return np.asarray(control.frequency_response(L, omega).complex).reshape(-1)


def _step(T: Any) -> StepFigures:
    import control

    response = control.step_response(T)
    time = np.asarray(response.time, dtype=float)
    y = np.asarray(response.outputs, dtype=float).reshape(-1)
    final = float(control.dcgain(T))
    info = control.step_info(y, time, final_output=final,
                             SettlingTimeThreshold=SETTLING_BAND)
    # overshoot, settling and rise are relative to the final value: none when it is 0
    # (a zero of r → y at s = 0), where python-control's ratios are rounding noise
    relative = abs(final) > 1e-9 * max(1.0, float(np.max(np.abs(y), initial=0.0)))
    kept = {k: float(info[k]) if relative else math.nan
            for k in ("Overshoot", "SettlingTime", "RiseTime")}
    return StepFigures(
        overshoot=kept["Overshoot"] / 100, settling_time=kept["SettlingTime"],
        rise_time=kept["RiseTime"], peak=float(info["Peak"]),
        peak_time=float(info["PeakTime"]),
        steady_state_error=1.0 - final, final_value=final,
        grid_step=float(np.max(np.diff(time))) if time.size > 1 else 0.0,
        horizon=float(time[-1]))
