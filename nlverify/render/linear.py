"""`nlverify linear` on the terminal: the loop's margins and its step-response figures."""

from __future__ import annotations

from typing import TYPE_CHECKING

from nlverify.analysis.margin_table import domain, equilibrium_line, poles_line
from nlverify.analysis.margin_table import figure_rows as rows_of
from nlverify.render.base import console, print_json, rows_table

if TYPE_CHECKING:
    from nlverify.app.linear import LinearAnalysis


def figure_rows(analysis: LinearAnalysis) -> list[dict[str, str]]:
    """One row per figure, with its value and what python-control computed it with."""
    assert analysis.figures is not None
    return [{"figure": a, "value": b, "from": c} for a, b, c in rows_of(analysis.figures)]


def show_linear(analysis: LinearAnalysis, as_json: bool) -> None:
    """`nlverify linear`: the figures, or why there are none; where the files went."""
    if as_json:
        print_json(analysis.to_json())
        return
    con = console()
    parts = analysis.parts
    if analysis.figures is None or parts is None:
        con.print(f"{analysis.name}: no linear figures: {analysis.reason}")
    else:
        con.print(rows_table(f"{analysis.name}: the loop linearized at x* ({domain(parts)}), "
                             "broken at the plant input, L = −K P", figure_rows(analysis)))
        f = analysis.figures
        con.print(poles_line(f))
        if f.step is None:
            con.print("no step-response figures: the linearized closed loop is unstable")
    con.print(equilibrium_line(analysis.equilibrium))
    for label, path in (("plot", analysis.plot), ("export", analysis.export)):
        if path:
            con.print(f"{label} written to {path}")
