"""`nlverify linear`: the loop linearized at its nominal equilibrium, with python-control's
margins, frequency and step-response figures, a Bode/Nyquist plot and an export."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from nlverify.analysis.loop_linearization import LoopParts
from nlverify.analysis.margins import (
    LoopFigures,
    closed_loop,
    loop_figures,
    loop_transfer,
    single_input_reason,
)
from nlverify.app.simulate import check_plot
from nlverify.checks.requirements import nominal_linearization
from nlverify.errors import UsageError
from nlverify.model.lti import StateSpaceMatrices
from nlverify.model.system import System
from nlverify.spec.load import load_spec_file
from nlverify.spec.lti_file import FORMAT
from nlverify.spec.overrides import Value


@dataclasses.dataclass(frozen=True)
class LinearAnalysis:
    """The linearization of one spec's loop and its figures (None, with the reason, for a
    loop that has none)."""

    spec: str
    name: str
    equilibrium: dict[str, float]
    parts: LoopParts | None
    figures: LoopFigures | None
    reason: str = ""
    plot: str | None = None
    export: str | None = None

    @property
    def exit_code(self) -> int:
        """0 with figures; 3 (nothing computed, as an inconclusive run) without."""
        return 0 if self.figures is not None else 3

    def to_json(self) -> dict[str, Any]:
        parts = self.parts
        return {
            "spec": self.spec, "name": self.name, "equilibrium": self.equilibrium,
            "domain": None if parts is None else ("discrete" if parts.dt else "continuous"),
            "dt": None if parts is None else parts.dt,
            "method": None if parts is None or not parts.dt else parts.method,
            "figures": None if self.figures is None else self.figures.to_json(),
            "reason": self.reason, "plot": self.plot, "export": self.export}


def linear_analysis(path: str, overrides: Sequence[tuple[str, Value]] = (),
                    plot: str | None = None, export: str | None = None) -> LinearAnalysis:
    """Linearize the spec's loop at x*, compute its figures, write the plot and export.

    Raises
    ------
    SpecError, UsageError
        For a bad spec, override or output path.
    """
    check_plot(plot)
    if export is not None and not export.endswith(".json"):
        raise UsageError(f"--export {export}: the export is a JSON file; name it *.json")
    loaded = load_spec_file(path)
    from nlverify.units import built_system

    _, system = built_system(loaded.text, loaded.file, tuple(overrides))
    analysis = system_analysis(system, path)
    parts, figures = analysis.parts, analysis.figures
    if parts is not None and export is not None:
        write_export(parts, analysis.equilibrium, figures is not None, export)
    if figures is not None and parts is not None and plot is not None:
        from nlverify.app.linear_plot import plot_loop

        plot_loop(loop_transfer(parts), system.name, plot)
    return dataclasses.replace(analysis, plot=plot if figures is not None else None,
                               export=export if parts is not None else None)


def system_analysis(system: System, spec: str) -> LinearAnalysis:
    """The System's loop linearized at x* and its figures, or why it has none (no file
    written): what `nlverify linear` prints and the report shows."""
    equilibrium, linearized = nominal_linearization(system)
    parts = linearized.parts
    reason = linearized.reason or (single_input_reason(parts) if parts is not None else "") or ""
    figures = loop_figures(parts) if parts is not None and not reason else None
    return LinearAnalysis(spec, system.name, equilibrium, parts, figures, reason)


def write_export(parts: LoopParts, equilibrium: dict[str, float], scalar: bool,
                 out: str) -> None:
    """The linearization as python-control StateSpace data (:mod:`nlverify.spec.lti_file`):
    ``plant`` u → ŷ, ``controller`` (ŷ, r) → u as it acts, and for a single-input loop ``loop``
    (L = −K P) and ``closed_loop`` r → y."""
    ny = parts.n_measured
    P, K = parts.plant, parts.controller
    u = [f"u[{i}]" for i in range(P.n_inputs)]
    yhat = [f"yhat[{i}]" for i in range(ny)]
    systems: dict[str, Any] = {
        "plant": _ss(StateSpaceMatrices(P.A, P.B, P.C[:ny], P.D[:ny]), parts.dt, u, yhat,
                     list(parts.plant_states)),
        "controller": _ss(K, parts.dt, [*yhat, "r"], u, list(parts.controller_states))}
    if scalar:
        for key, sys in (("loop", loop_transfer(parts)), ("closed_loop", closed_loop(parts))):
            systems[key] = _ss(StateSpaceMatrices(sys.A, sys.B, sys.C, sys.D), parts.dt,
                               list(sys.input_labels), list(sys.output_labels),
                               list(sys.state_labels))
    document = {"format": FORMAT, "equilibrium": equilibrium, **systems}
    # one top-level entry a line, each compact: a loop of tens of states stays small
    text = "{\n" + ",\n".join(f" {json.dumps(k)}: {json.dumps(v)}"
                               for k, v in document.items()) + "\n}\n"
    try:
        Path(out).write_text(text, encoding="utf-8")
    except OSError as exc:
        raise UsageError(f"--export {out}: cannot write it ({exc.strerror})") from None


def _ss(m: StateSpaceMatrices, dt: float, inputs: list[str], outputs: list[str],
        states: list[str]) -> dict[str, Any]:
    return {"A": m.A.tolist(), "B": m.B.tolist(), "C": m.C.tolist(), "D": m.D.tolist(),
            "dt": dt, "inputs": inputs, "outputs": outputs, "states": states}
