"""The sections of a run's report, from what the store holds (a run and its results).

Each evidence kind that has a picture gets one: the Monte Carlo envelope (re-simulated),
the growth of ω(δ, R), the Lyapunov level set, the λ-program iterations, the sweep curve.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from nlverify.evidence import (
    CertificateEvidence,
    GrowthEvidence,
    HarmonicsEvidence,
    LambdaProgramEvidence,
    SearchEvidence,
    SweepEvidence,
)
from nlverify.report import plots as figures
from nlverify.report.envelope import Envelope
from nlverify.report.page import Cell, Plot, Section, Table, held_cell, verdict_cell
from nlverify.store.db import StoredRun
from nlverify.verdicts import CheckResult, Expectation, Verdict, combined_verdict


def number(value: Any, digits: int = 4) -> str:
    """A number for a table: ``digits`` significant digits, NaN and None as ``–``."""
    if value is None or (isinstance(value, float) and value != value):
        return "–"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return f"{value:.{digits}g}"
    return str(value)


def scenario(run: StoredRun) -> str:
    """A run's scenario in words: its --set overrides, or "nominal"."""
    return ", ".join(f"{k}={number(v, 6)}" for k, v in sorted(run.overrides.items())) \
        or "nominal"


def overview(run: StoredRun) -> Section:
    """What ran, on which spec version and when (collapsed: the outcome leads the page)."""
    rows = [("run", run.id), ("spec", f"{run.spec_name} ({run.spec_path})"),
            ("spec version", run.spec_hash[:16]), ("exit code", run.exit_code),
            ("scenario", scenario(run)), ("seed", run.seed), ("command", run.command),
            ("started", run.started), ("finished", run.finished),
            ("nlverify", run.tool_version)]
    if run.campaign_id:
        rows.append(("campaign", run.campaign_id))
    table = Table(["", ""], [[Cell(k, css="id"), Cell(str(v))] for k, v in rows])
    return Section("Run details", tables=[table], collapsed=True)


def expectations_line(run: StoredRun) -> str:
    """How the run's expect: entries came out, in words."""
    if not run.expectations:
        return "no expect: stated"
    held = sum(e.met for e in run.expectations)
    return f"{held}/{len(run.expectations)} held"


def _per_check(run: StoredRun, results: Sequence[CheckResult]) -> Table:
    """One row per check (its verdict over its targets) and per check:target expectation:
    the verdict, what was expected and whether it held."""
    by_check: dict[str, list[CheckResult]] = {}
    for r in results:
        by_check.setdefault(r.check, []).append(r)
    expected = {e.key: e for e in run.expectations}
    rows = []
    for check, found in by_check.items():
        counted = [r.verdict for r in found if r.counts]
        verdict = str(combined_verdict(counted)) if counted else "not sought"
        rows.append(_outcome_row(check, verdict, expected.pop(check, None)))
    for key, e in expected.items():  # check:target entries, and checks with no result
        rows.append(_outcome_row(key, str(e.actual or "no result"), e))
    return Table(["check", "verdict", "expected", "as expected"], rows, "per check")


def _outcome_row(key: str, verdict: str, e: Expectation | None) -> list[Cell]:
    if e is None:
        return [Cell(key, css="id"), verdict_cell(verdict), Cell("–"), Cell("–")]
    return [Cell(key, css="id"), verdict_cell(verdict), verdict_cell(str(e.expected)),
            held_cell("yes" if e.met else "NO", e.met)]


def outcome(run: StoredRun, results: Sequence[CheckResult]) -> Section:
    """The answer first: the design verdict, whether the expectations held, the verdict of
    every check and of every target with its evidence in words."""
    # a certificate not sought is listed without a verdict that counts (docs/verdicts.md §2)
    rows = [[Cell(r.check, css="id"), Cell(r.target, css="id"),
             verdict_cell(str(r.verdict)) if r.counts else Cell("not sought"),
             Cell(r.summary)] for r in results]
    headline = (f"design: {run.design_verdict}; expectations: {expectations_line(run)}; "
                f"exit code {run.exit_code}")
    return Section("Outcome", paragraphs=[headline, f"scenario: {scenario(run)}"],
                   tables=[_per_check(run, results),
                           Table(["check", "target", "verdict", "evidence"], rows,
                                 "per target")],
                   headline=True)


def metrics(results: Sequence[CheckResult]) -> Section:
    """Every result's numbers, one table row per result."""
    rows = [[r.check, r.target, ", ".join(f"{k} = {number(v)}" for k, v in r.metrics.items())
             or "–"] for r in results]
    return Section("Metrics", tables=[Table.of(["check", "target", "metrics"], rows)])


def options(run: StoredRun) -> Section:
    """The options each check ran with (defaults filled in) and the overrides."""
    text = json.dumps({"overrides": run.overrides, **run.resolved}, indent=2,
                      sort_keys=True)
    return Section("Options", paragraphs=["The options as resolved for this run (defaults "
                                          "filled in) and the --set overrides."],
                   code=[text], collapsed=True)


def spec_text(text: str | None) -> Section:
    return Section("Spec", paragraphs=["The exact text this run was computed from."],
                   code=[text or "(not stored)"], collapsed=True)


def growth(results: Sequence[CheckResult]) -> Section | None:
    """ω(δ, R) of every map with a growth table, on log-log axes."""
    plots: list[Plot] = []
    rows: list[list[object]] = []
    for r in results:
        ev = r.evidence
        if isinstance(ev, GrowthEvidence) and ev.table is not None and ev.table.radii:
            t = ev.table
            plots.append(Plot(figures.growth(t.radii, t.deltas, t.omega, r.target),
                              f"{r.target}: ω(δ, R) = sup ‖H(u + v) − H(u)‖ over ‖u‖ ≤ R, "
                              "‖v‖ ≤ δ; a slope p > 0 on these axes is growth ∝ R^p"))
            rows.append([r.target, ", ".join(f"δ = {d:g}: p = {number(p, 3)}"
                                             for d, p in zip(t.deltas, t.exponents,
                                                             strict=True)),
                         verdict_cell(str(r.verdict))])
    if not plots:
        return None
    return Section("Incremental stability: growth of ω(δ, R)",
                   tables=[Table.of(["map", "fitted exponents", "verdict"], rows)],
                   plots=plots)


def _vdot_at(method: str) -> str:
    """Where a certificate's V̇ samples are taken (certify/kinds/levels.py): under the worst
    disturbance for a bound, at w = 0 for a statement about the undisturbed loop."""
    return ("under the worst admissible disturbance"
            if method in ("ultimate_bound", "robust_region") else "at w = 0")


def certificates(results: Sequence[CheckResult], units: Mapping[str, str]
                 ) -> Section | None:
    """Each certificate in words; the level set and V̇ samples for one or two states (the
    spec's ``units`` on the axes)."""
    rows, plots = [], []
    for r in results:
        ev = r.evidence
        if not isinstance(ev, CertificateEvidence):
            continue
        region = ", ".join(f"{k} ∈ [{number(lo)}, {number(hi)}]"
                           for k, (lo, hi) in ev.region.items())
        rows.append([r.target, ev.method, ev.V or "–", number(ev.level), region or "–",
                     f"{ev.solver} {ev.status}".strip() or "–", verdict_cell(str(r.verdict))])
        if ev.P is not None and ev.level is not None and len(ev.states) in (1, 2) and \
                ev.level == ev.level and ev.level > 0:
            width = len(ev.states) + 1  # a sample is (x..., V-dot); other rows are not drawn
            samples = np.array([row for row in ev.samples if len(row) == width],
                               dtype=float).reshape(-1, width)
            # a set centred elsewhere than the origin (an equilibrium) says where
            center = np.asarray(getattr(ev, "center", None) or np.zeros(len(ev.states)))
            plots.append(Plot(figures.level_set(np.asarray(ev.P), float(ev.level), ev.states,
                                                ev.region, samples, center, units),
                              f"{r.target}: the certified set V ≤ {number(ev.level)} "
                              f"({ev.method}) and V̇ {_vdot_at(ev.method)} at "
                              f"{len(samples)} samples"))
    if not rows:
        return None
    return Section("Certificates", tables=[Table.of(
        ["target", "method", "V", "level", "region", "solver", "verdict"], rows)],
        plots=plots)


def lambda_program(results: Sequence[CheckResult]) -> Section | None:
    """The λ program's convex–concave iterations: objective and λ per iterate."""
    plots, rows = [], []
    seen: list[LambdaProgramEvidence] = []
    for r in results:
        ev = r.evidence
        if not isinstance(ev, LambdaProgramEvidence) or not ev.iterations or ev in seen:
            continue  # one program can back several results (program, tracking)
        seen.append(ev)
        iterations = ev.iterations
        series: dict[str, list[float]] = {"objective": [it.objective for it in iterations]}
        for i in range(len(iterations[0].lam)):
            series[f"λ{i + 1}"] = [it.lam[i] for it in iterations]
        plots.append(Plot(figures.iterations(series, f"{r.target}: convex–concave "
                                                     "iterations"),
                          "each iterate is feasible (the linearized constraint implies the "
                          "original); the objective is the predicted tracking error"))
        rows += [[k, number(it.objective), ", ".join(number(v) for v in it.lam), it.status,
                  "yes" if it.accepted else "no"] for k, it in enumerate(iterations)]
    if not plots:
        return None
    return Section("λ program", tables=[Table.of(["iteration", "objective", "λ", "status",
                                                  "accepted"], rows)], plots=plots)


def harmonics(results: Sequence[CheckResult]) -> Section | None:
    """The steady-state spectra of y and e before (baseline) and after (the design)."""
    plots, rows = [], []
    for r in results:
        ev = r.evidence
        if not isinstance(ev, HarmonicsEvidence) or not ev.y_db:
            continue
        for signal, own, base in (("y", ev.y_db, ev.baseline_y_db),
                                  ("e = r − y", ev.e_db, ev.baseline_e_db)):
            series = {"design": own} if not base else {"baseline": base, "design": own}
            plots.append(Plot(figures.spectrum(ev.harmonics, ev.fundamental_hz, series,
                                               f"{signal}: harmonics of "
                                               f"{ev.fundamental_hz:g} Hz"),
                              f"steady state over {ev.periods} periods after {ev.settle:g} s"
                              + (f"; baseline: {_overrides(ev.baseline)}" if base else "")))
        rows += [[k, number(k * ev.fundamental_hz), number(a),
                  number(b) if ev.baseline_y_db else "–",
                  number(b - a) if ev.baseline_y_db else "–"]
                 for k, a, b in zip(ev.harmonics, ev.y_db,
                                    ev.baseline_y_db or ev.y_db, strict=True)]
    if not plots:
        return None
    return Section("Harmonics", tables=[Table.of(
        ["k", "Hz", "y [dB]", "baseline y [dB]", "reduction [dB]"], rows)], plots=plots)


def _overrides(values: Mapping[str, float | str]) -> str:
    return ", ".join(f"{k} = {v:g}" if isinstance(v, float | int) else f"{k} = {v}"
                     for k, v in values.items())


Curve = tuple[list[float], list[float], list[bool]]  # grid values, worst margins, passed


def sweep_points(results: Sequence[CheckResult]) -> dict[str, Curve]:
    """Per swept parameter: the grid values, the worst violation margin of the search at
    each (≥ 1: the point fails) and whether the point passed."""
    out: dict[str, Curve] = {}
    by_target = {r.target: r for r in results}
    for r in results:
        ev = r.evidence
        if not isinstance(ev, SweepEvidence):
            continue
        values, margins, passed = [], [], []
        for point in ev.points:
            found = by_target.get(f"{ev.parameter}={point.value:g}")
            worst = found.evidence.stored_cases()[:1] if found is not None else []
            values.append(point.value)
            margins.append(worst[0].margin if worst else math.nan)
            passed.append(point.verdict in ("proved", "no_counterexample"))
        out[ev.parameter] = (values, margins, passed)
    return out


def sweep_section(parameter: str, curves: dict[str, Curve]) -> Section:
    """Sweeps of one parameter, one curve per design (the Appendix A ranking): the worst
    violation margin of the search at each grid value, and how far each design passes."""
    plot = Plot(figures.sweep(curves, parameter,
                              "worst violation margin of the search (≥ 1: fails)", 1.0),
                f"the worst case of the search at each {parameter}; a cross: the point "
                "fails")
    rows = []
    for name, (values, margins, passed) in curves.items():
        for v, m, ok in zip(values, margins, passed, strict=True):
            rows.append([Cell(name), Cell(number(v, 6)),
                         verdict_cell("passed" if ok else "failed"), Cell(number(m))])
    return Section(f"Sweep over {parameter}", tables=[
        Table(["design", parameter, "point", "worst margin"], rows)], plots=[plot])


def sweeps(name: str, results: Sequence[CheckResult]) -> list[Section]:
    """The sweeps of one run."""
    return [sweep_section(parameter, {name: curve})
            for parameter, curve in sweep_points(results).items()]


def search(result: CheckResult, drawn: Envelope | None, why: str | None = None,
           units: Mapping[str, str] | None = None) -> Section:
    """A Monte Carlo search: stages tried and failing, the envelope and the worst case
    (``why`` the envelope is missing, if it is; the spec's ``units`` on the axes)."""
    ev = result.evidence
    assert isinstance(ev, SearchEvidence)
    rows = [[stage, tried, ev.failures.get(stage, 0)] for stage, tried in ev.tried.items()]
    tables = [Table.of(["stage", "cases", "failing"], rows, "what the search tried")]
    cases = ev.stored_cases()
    if cases:
        tables.append(Table.of(
            ["stored case", "drawn as", "kind", "escape time", "sup |x|", "margin"],
            [[k, f"{c.stage} {c.family} draw #{c.index}", c.kind or "–",
              number(c.metrics.escape_time), number(c.metrics.sup_state), number(c.margin)]
             for k, c in enumerate(cases)], "the stored cases, worst first"))
    plots = []
    if drawn is not None:
        worst = f"worst stored case ({cases[0].kind})" if cases else "worst"
        plots.append(Plot(figures.envelope(
            drawn.t, drawn.samples, drawn.output, nominal=drawn.nominal, worst=drawn.worst,
            worst_label=worst, disturbance=drawn.disturbance, channels=drawn.channels,
            units=units),
            f"{drawn.output}(t) of {len(drawn.samples)} trajectories re-simulated from the "
            "stored spec and options (the run's random draws), the nominal trajectory and "
            "the worst stored case; below, the disturbance that drove the worst case"))
    notes = [result.summary] + ([f"No envelope: {why}."] if why else [])
    return Section(f"Monte Carlo search: {result.target}", paragraphs=notes,
                   tables=tables, plots=plots)


Held = bool | None  # an expectation held, did not, or the run was inconclusive


def run_held(run: StoredRun) -> Held:
    """Whether a run came out as expected: its outcome word judges exactly that (every
    expect: entry held and every result without one passed; a campaign's unit is judged
    by its case's expectations of that check)."""
    return {"passed": True, "failed": False}.get(run.status)


def cell_held(runs: Sequence[StoredRun]) -> Held:
    """A cell came out as expected when every run of it did; not, when one did not."""
    states = [run_held(r) for r in runs]
    return False if False in states else (True if all(states) else None)


def cell_of(runs: Sequence[StoredRun], href: Callable[[StoredRun], str | None]) -> Cell:
    """A campaign cell (a spec under a scenario, one run per check): the design verdict
    over its runs and the verdicts expected, coloured by whether they came out as
    expected, not by the verdict."""
    verdict = combined_verdict([Verdict(r.design_verdict) for r in runs])
    expected = sorted({str(e.expected) for r in runs for e in r.expectations})
    held = cell_held(runs)
    text = f"{verdict} (expected {', '.join(expected)})" if expected else str(verdict)
    # one run: the cell links to its report; several (a check each): the first with one
    link = next((h for h in map(href, runs) if h is not None), None)
    return held_cell(text, held, link)


def matrix(name: str, runs: Sequence[StoredRun], href: Callable[[StoredRun], str | None]
           ) -> Section:
    """A campaign's spec × scenario matrix: the design verdict of each cell, what was
    expected, coloured by whether it came out as expected; each linked to its run."""
    specs = sorted({r.spec_name for r in runs})
    scenarios = sorted({scenario(r) for r in runs})
    cells: dict[tuple[str, str], list[StoredRun]] = {}
    for r in sorted(runs, key=lambda r: r.started):
        cells.setdefault((r.spec_name, scenario(r)), []).append(r)
    rows = [[Cell(spec, css="id"), *(cell_of(cells[spec, s], href) if (spec, s) in cells
                                     else Cell("–") for s in scenarios)] for spec in specs]
    held = sum(cell_held(found) is True for found in cells.values())
    return Section("Spec × scenario", paragraphs=[
        f"{name}: {held}/{len(cells)} as expected",
        "The design verdict of each spec under each scenario (its --set overrides) and the "
        "verdicts its runs expected; green: as expected, red: not, amber: inconclusive. A "
        "cell links to its run's report."], tables=[Table(["spec", *scenarios], rows)],
        headline=True)


def runs_index(runs: Sequence[StoredRun], href: Callable[[StoredRun], str | None],
               campaign_href: Callable[[str], str | None] = lambda _: None) -> Section:
    """Every run, newest first, linked to its report (and its campaign's) where written."""
    met = {None: "–", True: "held", False: "NOT held"}
    rows = [[Cell(r.id, href(r), "id"), Cell(r.started[:19].replace("T", " "), css="id"),
             Cell(r.spec_name, css="id"), verdict_cell(r.design_verdict),
             held_cell(met[r.expectations_met], r.expectations_met)
             if r.expectations_met is not None else Cell("–"),
             Cell(scenario(r)),
             Cell(r.campaign_id, campaign_href(r.campaign_id), "id") if r.campaign_id
             else Cell("–")]
            for r in sorted(runs, key=lambda r: r.started, reverse=True)]
    return Section("Runs", tables=[Table(["run", "started", "spec", "verdict", "expect",
                                          "scenario", "campaign"], rows)])
