"""A loop's figures (:class:`nlverify.analysis.margins.LoopFigures`) as rows of text:
the figure, its value and what python-control computed it with. One table, printed by
`nlverify linear` and shown in the HTML report."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the loop's modules import sympy and python-control: not at CLI start
    from nlverify.analysis.loop_linearization import LoopParts
    from nlverify.analysis.margins import LoopFigures


def _value(value: float | None, unit: str = "", db: bool = False) -> str:
    if value is None or math.isnan(value):
        return "-"
    if math.isinf(value):
        return "∞"
    text = f"{value:.4g}{unit}"
    return f"{text} ({20 * math.log10(value):.3g} dB)" if db and value > 0 else text


def figure_rows(f: LoopFigures) -> list[tuple[str, str, str]]:
    """One row per figure: its name, its value (with unit) and how it was computed."""
    rows = [
        ("gain margin", _value(f.gain_margin, db=True), "stability_margins"),
        ("phase margin", _value(f.phase_margin_deg, "°"), "stability_margins"),
        ("delay margin", _value(f.delay_margin, " s"), "phase margin / gain crossover"),
        ("gain crossover", _value(f.gain_crossover, " rad/s"), "stability_margins"),
        ("phase crossover", _value(f.phase_crossover, " rad/s"), "stability_margins"),
        ("sensitivity peak Ms", _value(f.sensitivity_peak), "1 / min |1 + L|"),
        ("disk margin", _value(f.disk_margin), "disk_margins (skew 0, grid)"),
        ("disk gain margin", _value(f.disk_gain_margin, db=True), "disk_margins"),
        ("disk phase margin", _value(f.disk_phase_margin_deg, "°"), "disk_margins"),
        ("bandwidth r → y", _value(f.bandwidth, " rad/s"), "bandwidth (-3 dB)"),
    ]
    s = f.step
    if s is not None:
        rows += [("overshoot", _value(100 * s.overshoot, " %"), "step_info"),
                 ("settling time (2 %)", _value(s.settling_time, " s"), "step_info"),
                 ("rise time (10-90 %)", _value(s.rise_time, " s"), "step_info"),
                 ("steady-state error", _value(s.steady_state_error), "1 - dcgain(r → y)")]
    return rows


def poles_line(f: LoopFigures) -> str:
    """The closed-loop poles of the linearization and whether the exact test finds them
    stable, in words."""
    poles = ", ".join(f"{p.real:.4g}{p.imag:+.4g}j" if p.imag else f"{p.real:.4g}"
                      for p in f.closed_loop_poles)
    return (f"closed-loop poles of the linearization ({'stable' if f.stable else 'unstable'}"
            f"): {poles or 'none'}")


def domain(parts: LoopParts) -> str:
    """Where the linearization lives: continuous, or sampled (its rate and method)."""
    return (f"sampled at {1 / parts.dt:g} Hz ({parts.method}), z-domain" if parts.dt
            else "continuous")


def equilibrium_line(equilibrium: dict[str, float]) -> str:
    """x* by state name, in words."""
    where = ", ".join(f"{k} = {v:.6g}" for k, v in equilibrium.items())
    return f"x* = ({where})" if where else "x*: the loop has no states"
