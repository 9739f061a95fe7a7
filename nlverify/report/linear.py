"""The report's "Linear analysis" section: the loop linearized at x* (what `nlverify
linear` computes), its margin table and its Bode and Nyquist plots, or in one line why the
loop has none."""

from __future__ import annotations

from nlverify.analysis.loop_linearization import LoopParts
from nlverify.analysis.margin_table import domain, equilibrium_line, figure_rows, poles_line
from nlverify.analysis.margins import LoopFigures
from nlverify.report.page import Cell, Plot, Section, Table

TITLE = "Linear analysis"


def linear(parts: LoopParts, figures: LoopFigures, equilibrium: dict[str, float],
           svg: str | None) -> Section:
    """The section of a loop with figures (``svg``: its Bode/Nyquist plot)."""
    notes = [f"The loop linearized at its equilibrium ({domain(parts)}), broken at the "
             "plant input, L = −K P: python-control's figures of the linearization, not "
             "proofs about the nonlinear loop (the figures `nlverify linear` prints).",
             equilibrium_line(equilibrium), poles_line(figures)]
    if figures.step is None:
        notes.append("No step-response figures: the linearized closed loop is unstable.")
    rows = [[Cell(a, css="id"), Cell(b), Cell(c)] for a, b, c in figure_rows(figures)]
    plots = [Plot(svg, "Bode magnitude and phase of L with python-control's margins "
                       "marked (left) and the Nyquist curve of L (right)")] if svg else []
    return Section(TITLE, paragraphs=notes,
                   tables=[Table(["figure", "value", "computed by"], rows)],
                   plots=plots)


def no_linear(reason: str) -> Section:
    """The section of a loop without a linearization, or of a run whose spec does not
    rebuild: the reason in one line."""
    return Section(TITLE, paragraphs=[f"No linear analysis: {reason}."])
