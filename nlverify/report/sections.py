"""The sections of a run's report, from what the store holds (a run and its results).

Each evidence kind that has a picture gets one: the Monte Carlo envelope (re-simulated),
the growth of ω(δ, R), the Lyapunov level set, the λ-program iterations, the sweep curve.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

from nlverify.report.page import Cell, Section, Table, verdict_cell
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
    rows = [[Cell(r.check), Cell(r.target), verdict_cell(str(r.verdict)), Cell(r.summary)]
            for r in results]
    tables = [Table(["check", "target", "verdict", "evidence"], rows, "verdicts")]
    if run.expectations:
        tables.append(Table.of(["expect", "expected", "got", "held"],
                               [[e.get("key"), e.get("expected"), e.get("actual") or "–",
                                 "yes" if e.get("met") else "NO"]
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
