"""The sections of a run's report, from what the store holds (a run and its results).

Each evidence kind that has a picture gets one: the Monte Carlo envelope (re-simulated),
the growth of ω(δ, R), the Lyapunov level set, the λ-program iterations, the sweep curve.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from nlverify.evidence import (
    CertificateEvidence,
    GrowthEvidence,
    LambdaProgramEvidence,
    SearchEvidence,
    SweepEvidence,
)
from nlverify.report import plots as figures
from nlverify.report.envelope import Envelope
from nlverify.report.page import Cell, Plot, Section, Table, verdict_cell
from nlverify.store.db import StoredRun
from nlverify.verdicts import CheckResult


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
    """What ran, on which spec version, when, and how it ended."""
    met = {None: "no expect:", True: "every expectation held", False: "NOT as expected"}
    rows = [("run", run.id), ("spec", f"{run.spec_name} ({run.spec_path})"),
            ("spec version", run.spec_hash[:16]), ("design verdict", run.design_verdict),
            ("expectations", met[run.expectations_met]), ("exit code", run.exit_code),
            ("scenario", scenario(run)), ("seed", run.seed), ("command", run.command),
            ("started", run.started), ("finished", run.finished),
            ("nlverify", run.tool_version)]
    if run.campaign_id:
        rows.append(("campaign", run.campaign_id))
    table = Table(["", ""], [[Cell(k), verdict_cell(str(v)) if k == "design verdict"
                               else Cell(str(v))] for k, v in rows])
    return Section("Run", tables=[table])


def verdicts(run: StoredRun, results: Sequence[CheckResult]) -> Section:
    """The verdict of every check and target, and the expect: entries."""
    # a certificate not sought is listed without a verdict that counts (docs/verdicts.md §2)
    rows = [[Cell(r.check), Cell(r.target),
             verdict_cell(str(r.verdict)) if r.counts else Cell("not sought"),
             Cell(r.summary)] for r in results]
    tables = [Table(["check", "target", "verdict", "evidence"], rows, "verdicts")]
    if run.expectations:
        tables.append(Table.of(["expect", "expected", "got", "held"],
                               [[e.key, str(e.expected), str(e.actual or "–"),
                                 "yes" if e.met else "NO"]
                                for e in run.expectations], "expectations"))
    return Section("Verdicts", tables=tables)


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
                   code=[text])


def spec_text(text: str | None) -> Section:
    return Section("Spec", paragraphs=["The exact text this run was computed from."],
                   code=[text or "(not stored)"])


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


def certificates(results: Sequence[CheckResult]) -> Section | None:
    """Each certificate in words; the level set and V̇ samples for one or two states."""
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
                                                ev.region, samples, center),
                              f"{r.target}: the certified set V ≤ {number(ev.level)} "
                              f"({ev.method}) and V̇ at {len(samples)} samples"))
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
    plot = Plot(figures.sweep(curves, parameter, "worst violation margin (≥ 1 fails)"),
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


def search(result: CheckResult, drawn: Envelope | None, why: str | None = None
           ) -> Section:
    """A Monte Carlo search: stages tried and failing, the envelope and the worst case
    (``why`` the envelope is missing, if it is)."""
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
            worst_label=worst, disturbance=drawn.disturbance, channels=drawn.channels),
            f"{drawn.output}(t) of {len(drawn.samples)} trajectories re-simulated from the "
            "stored spec and options (the run's random draws), the nominal trajectory and "
            "the worst stored case; below, the disturbance that drove the worst case"))
    notes = [result.summary] + ([f"No envelope: {why}."] if why else [])
    return Section(f"Monte Carlo search: {result.target}", paragraphs=notes,
                   tables=tables, plots=plots)


def matrix(runs: Sequence[StoredRun], href: Callable[[StoredRun], str | None]) -> Section:
    """A campaign's spec × scenario matrix of design verdicts, each linked to its run."""
    specs = sorted({r.spec_name for r in runs})
    scenarios = sorted({scenario(r) for r in runs})
    latest = {(r.spec_name, scenario(r)): r for r in sorted(runs, key=lambda r: r.started)}
    rows = []
    for spec in specs:
        row = [Cell(spec)]
        for name in scenarios:
            run = latest.get((spec, name))
            row.append(verdict_cell(run.design_verdict, href(run)) if run else Cell("–"))
        rows.append(row)
    return Section("Spec × scenario", paragraphs=[
        "The design verdict of each spec under each scenario (its --set overrides); a "
        "cell links to the run's report."], tables=[Table(["spec", *scenarios], rows)])


def runs_index(runs: Sequence[StoredRun], href: Callable[[StoredRun], str | None]
               ) -> Section:
    """Every run, newest first, linked to its report where one was written."""
    met = {None: "–", True: "held", False: "NOT held"}
    rows = [[Cell(r.id, href(r)), Cell(r.started[:19].replace("T", " ")), Cell(r.spec_name),
             verdict_cell(r.design_verdict), Cell(met[r.expectations_met]),
             Cell(scenario(r)), Cell(r.campaign_id or "–")]
            for r in sorted(runs, key=lambda r: r.started, reverse=True)]
    return Section("Runs", tables=[Table(["run", "started", "spec", "verdict", "expect",
                                          "scenario", "campaign"], rows)])
