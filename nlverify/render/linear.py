"""`nlverify linear` on the terminal: the loop's margins and its step-response figures."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from nlverify.render.base import console, print_json, rows_table

if TYPE_CHECKING:
    from nlverify.app.linear import LinearAnalysis


def _value(value: float | None, unit: str = "", db: bool = False) -> str:
    if value is None or math.isnan(value):
        return "-"
    if math.isinf(value):
        return "∞"
    text = f"{value:.4g}{unit}"
    return f"{text} ({20 * math.log10(value):.3g} dB)" if db and value > 0 else text


def figure_rows(analysis: LinearAnalysis) -> list[dict[str, str]]:
    """One row per figure, with its value and what python-control computed it with."""
    f = analysis.figures
    assert f is not None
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
    return [{"figure": a, "value": b, "from": c} for a, b, c in rows]


def show_linear(analysis: LinearAnalysis, as_json: bool) -> None:
    """`nlverify linear`: the figures, or why there are none; where the files went."""
    if as_json:
        print_json(analysis.to_json())
        return
    con = console()
    parts = analysis.parts
    where = ", ".join(f"{k} = {v:.6g}" for k, v in analysis.equilibrium.items())
    if analysis.figures is None or parts is None:
        con.print(f"{analysis.name}: no linear figures: {analysis.reason}")
    else:
        domain = (f"sampled at {1 / parts.dt:g} Hz ({parts.method}), z-domain" if parts.dt
                  else "continuous")
        con.print(rows_table(f"{analysis.name}: the loop linearized at x* ({domain}), broken "
                             "at the plant input, L = −K P", figure_rows(analysis)))
        f = analysis.figures
        poles = ", ".join(f"{p.real:.4g}{p.imag:+.4g}j" if p.imag else f"{p.real:.4g}"
                          for p in f.closed_loop_poles)
        con.print(f"closed-loop poles of the linearization ({'stable' if f.stable else 'unstable'}"
                  f"): {poles or 'none'}")
        if f.step is None:
            con.print("no step-response figures: the linearized closed loop is unstable")
    con.print(f"x* = ({where})" if where else "x*: the loop has no states")
    for label, path in (("plot", analysis.plot), ("export", analysis.export)):
        if path:
            con.print(f"{label} written to {path}")
