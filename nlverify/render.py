"""Rendering for the terminal (rich). The only module besides cli.py that knows about rich."""

from __future__ import annotations

import contextlib
import json
import os
import sys
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any

from rich.console import Console
from rich.markup import escape
from rich.table import Table

from nlverify.evidence import CertificateEvidence, GrowthEvidence
from nlverify.verdicts import CheckResult, Expectation, Verdict

if TYPE_CHECKING:
    from nlverify.app.results import Comparison, RunDetail, Schema
    from nlverify.store.db import StoredRun

_STYLE = {Verdict.PROVED: "green", Verdict.NO_COUNTEREXAMPLE: "green",
          Verdict.FALSIFIED: "red", Verdict.INCONCLUSIVE: "yellow"}


# Off a terminal (a CI log, a pipe) nothing needs to fit 80 columns: tables take the
# width their content needs, so names and file names are never cut or folded.
LOG_WIDTH = 1000


def console(stderr: bool = False) -> Console:
    """The console of one output stream; off a terminal (and without ``$COLUMNS``) as
    wide as the content."""
    con = Console(stderr=stderr, highlight=False, soft_wrap=False)
    if not con.is_terminal and not os.environ.get("COLUMNS"):
        con.width = LOG_WIDTH
    return con


def print_json(data: Any) -> None:
    sys.stdout.write(json.dumps(data, indent=2, default=str) + "\n")


def verdict_table(title: str, results: list[CheckResult], expectations: list[Expectation]
                  ) -> Table:
    # Titles, targets and summaries carry text of the spec: escaped, '[/x]' is not markup.
    table = Table(title=escape(title), title_justify="left")
    table.add_column("check")
    table.add_column("target")
    table.add_column("verdict")
    table.add_column("evidence", overflow="fold")
    for r in results:
        table.add_row(escape(r.check), escape(r.target),
                      f"[{_STYLE[r.verdict]}]{r.verdict}[/]", escape(r.summary))
    if expectations:
        for e in expectations:
            mark = "[green]as expected[/]" if e.met else "[red]NOT as expected[/]"
            table.add_row("expect", escape(e.key), mark,
                          f"expected {e.expected}, got {e.actual or 'no result'}")
    return table



def rows_table(title: str, rows: list[dict[str, str]]) -> Table:
    """A plain table of string rows (the keys of the first row are the columns)."""
    table = Table(title=escape(title), title_justify="left")
    for column in (rows[0] if rows else {}):
        table.add_column(escape(column), justify="left" if column in ("", "#") else "right")
    for row in rows:
        table.add_row(*(escape(str(v)) for v in row.values()))
    return table

MISSING = "–"  # a value that is not there (NULL, NaN, no escape), in every table


def verdict_style(word: str) -> str:
    """The colour of a verdict or outcome word ("" for any other word)."""
    styles = {str(v): style for v, style in _STYLE.items()}
    return styles.get(word) or {"passed": "green", "failed": "red",
                                "inconclusive": "yellow"}.get(word, "")


def cell_text(value: Any, digits: int = 6) -> str:
    """A value for a table cell: numbers to ``digits`` significant digits, None and NaN as
    ``–``, text as it is."""
    if value is None or (isinstance(value, float) and value != value):
        return MISSING
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return f"{value:.{digits}g}"
    return str(value)


def print_error(message: str) -> None:
    # The message is text from the spec: escape it, or '[/x]' in a key would be markup.
    console(stderr=True).print(f"[red]error:[/] {escape(message)}", markup=True,
                               highlight=False, soft_wrap=True)


def growth_table(result: CheckResult) -> Table | None:
    """The ω(δ, R) table of an ``incremental`` result (None for targets without one)."""
    evidence = result.evidence
    if not isinstance(evidence, GrowthEvidence) or evidence.table is None:
        return None
    data = evidence.table
    table = Table(title=f"{escape(result.target)}: ω(δ, R), the sup of ‖ΔH‖ over ‖u‖ ≤ R, ‖v‖ ≤ δ",
                  title_justify="left")
    table.add_column("R", justify="right")
    for d in data.deltas:
        table.add_column(f"δ = {d:g}", justify="right")
    for j, radius in enumerate(data.radii):
        table.add_row(f"{radius:g}", *("not finite" if row[j] is None else f"{row[j]:.6g}"
                                       for row in data.omega))
    table.add_row("p", *("-" if p is None else f"{p:.3f}" for p in data.exponents),
                  style="bold")
    return table


@contextlib.contextmanager
def progress_bar(enabled: bool) -> Iterator[Callable[[str, float], None]]:
    """A ``progress(message, fraction)`` callback drawing a transient bar on stderr.

    Disabled (a no-op callback) with ``--json`` or when stderr is not a terminal.
    """
    if not enabled:
        yield lambda message, fraction: None
        return
    from rich.progress import Progress

    with Progress(console=console(stderr=True), transient=True) as bar:
        task = bar.add_task("", total=1.0)

        def update(message: str, fraction: float) -> None:
            bar.update(task, completed=min(max(fraction, 0.0), 1.0), description=message)

        yield update


def certificate_table(result: CheckResult) -> Table | None:
    """The certificate of a ``lyapunov`` result: V, P, level, region, bounds, solver."""
    from nlverify.evidence import CertificateEvidence

    e = result.evidence
    if not isinstance(e, CertificateEvidence) or not (e.V or e.P):
        return None
    table = Table(title=f"{escape(result.target)}: {escape(e.method)} certificate",
                  title_justify="left", show_header=False)
    table.add_column("field")
    table.add_column("value", overflow="fold")
    rows = [("V", e.V), ("x*", ", ".join(f"{s} = {c:.6g}" for s, c in
                                          zip(e.states, e.center, strict=False))),
            ("P", "; ".join(" ".join(f"{v:.6g}" for v in row) for row in e.P or [])),
            ("level", "" if e.level is None else f"V <= {e.level:.6g}"),
            ("rate", "" if e.rate is None else f"{e.rate:.6g}"),
            ("region", ", ".join(f"{k} in [{lo:.6g}, {hi:.6g}]" for k, (lo, hi) in
                                 e.region.items())),
            ("bounds", ", ".join(f"{k} = {v:.6g}" for k, v in e.bounds.items())),
            ("margins", ", ".join(f"{k} = {v:.3g}" for k, v in e.margins.items())),
            ("solver", f"{e.solver} ({e.status}), {e.solve_time_s or 0:.2f} s"),
            ("re-verified", "; ".join(f"{k}: {v}" for k, v in e.rechecked.items()
                                      if not isinstance(v, list)))]
    for name, value in rows:
        if value:
            table.add_row(name, escape(value))
    return table


# `nlverify results ...`

def _verdict(word: str | None) -> str:
    if word is None:
        return "–"
    style = verdict_style(word)
    return f"[{style}]{escape(word)}[/]" if style else escape(word)


def _scenario(run: StoredRun) -> str:
    return ", ".join(f"{k}={cell_text(v)}" for k, v in sorted(run.overrides.items())) or "–"


def runs_table(runs: list[StoredRun], title: str) -> Table:
    """One row per run: id, when, spec, verdict, expectations, exit code, scenario."""
    table = Table(title=escape(title), title_justify="left")
    for column in ("run", "started", "spec", "verdict", "expect", "exit", "--set",
                   "campaign"):
        table.add_column(column)
    met = {None: "–", True: "[green]held[/]", False: "[red]NOT held[/]"}
    for run in runs:
        table.add_row(run.id, run.started[:19].replace("T", " "), escape(run.spec_name),
                      _verdict(run.design_verdict), met[run.expectations_met],
                      str(run.exit_code), escape(_scenario(run)),
                      escape(run.campaign_id or "–"))
    return table


def _pairs(title: str, rows: list[tuple[str, str]]) -> Table:
    table = Table(title=escape(title), title_justify="left", show_header=False)
    table.add_column("")
    table.add_column("", overflow="fold")
    for key, value in rows:
        table.add_row(escape(key), value)
    return table


def _certificate(evidence: CertificateEvidence) -> str:
    parts = [f"{evidence.method}: V = {evidence.V}" if evidence.V else evidence.method]
    if evidence.level is not None:
        parts.append(f"level {cell_text(evidence.level)}")
    if evidence.region:
        parts.append("region " + ", ".join(f"{k} in [{cell_text(lo)}, {cell_text(hi)}]"
                                           for k, (lo, hi) in evidence.region.items()))
    if evidence.rate is not None:
        parts.append(f"rate {cell_text(evidence.rate)}")
    parts += [f"{k} {cell_text(v)}" for k, v in {**evidence.bounds,
                                                  **evidence.margins}.items()]
    if evidence.solver:
        parts.append(f"{evidence.solver} {evidence.status}".strip())
    return "; ".join(parts)


def print_run(con: Console, detail: RunDetail, evidence: bool) -> None:
    """`results show`: the run, its verdicts, metrics, certificates, counterexamples."""
    run = detail.run
    met = {None: "no expect:", True: "every expectation held",
           False: "[red]an expectation did NOT hold[/]"}
    con.print(_pairs(f"run {run.id}", [
        ("spec", escape(f"{run.spec_name} ({run.spec_path or 'no file'})")),
        ("spec version", run.spec_hash[:16]), ("verdict", _verdict(run.design_verdict)),
        ("expectations", met[run.expectations_met]), ("exit code", str(run.exit_code)),
        ("--set", escape(_scenario(run))), ("seed", str(run.seed)),
        ("command", escape(run.command)),
        ("started", run.started), ("finished", run.finished),
        ("nlverify", run.tool_version), ("campaign", escape(run.campaign_id or "–"))]))
    table = Table(title="results", title_justify="left")
    for column in ("#", "check", "target", "verdict", "summary", "metrics"):
        table.add_column(column, overflow="fold")
    for i, r in enumerate(detail.results):
        table.add_row(str(i), escape(r.check), escape(r.target), _verdict(str(r.verdict)),
                      escape(r.summary), escape(", ".join(f"{k} {cell_text(v)}"
                                                          for k, v in r.metrics.items())))
    con.print(table)
    for r in detail.results:
        if isinstance(r.evidence, CertificateEvidence):
            con.print(f"certificate {escape(r.target)}: {escape(_certificate(r.evidence))}")
    for e in run.expectations:
        mark = "[green]as expected[/]" if e.get("met") else "[red]NOT as expected[/]"
        con.print(f"expect {escape(str(e.get('key')))}: {escape(str(e.get('expected')))}, "
                  f"got {escape(str(e.get('actual') or 'no result'))} ({mark})")
    if run.resolved:
        con.print("options as resolved:", escape(json.dumps(
            {"overrides": run.overrides, **run.resolved}, sort_keys=True)))
    if detail.counterexamples:
        cases = Table(title="counterexamples (replay with the command shown)",
                      title_justify="left")
        for column in ("case", "target", "drawn as", "kind", "disturbance", "initial",
                       "escape time", "sup |x|", "replay"):
            cases.add_column(column, overflow="fold")
        for c in detail.counterexamples:
            cases.add_row(str(c.number), escape(c.target),
                          escape(f"{c.stage} {c.family} draw #{c.index}"), escape(c.kind),
                          escape("; ".join(f"{k}: {v}" for k, v in c.channels.items())),
                          escape(", ".join(f"{k}(0) = {v:.6g}" for k, v in c.initial.items())
                                 or "–"),
                          cell_text(c.metrics.get("escape_time")),
                          cell_text(c.metrics.get("sup_state")), escape(c.replay))
        con.print(cases)
    if evidence:
        for i, r in enumerate(detail.results):
            con.print(f"evidence #{i} {escape(r.check)} {escape(r.target)}:",
                      escape(json.dumps(r.evidence.to_json(), sort_keys=True)))


def _change_rows(title: str, changes: list[Any], columns: tuple[str, str, str],
                 delta: bool = False) -> Table:
    table = Table(title=escape(title), title_justify="left")
    for column in (*columns, *(("change",) if delta else ())):
        table.add_column(column, overflow="fold")
    for c in changes:
        cells = [escape(c.what), escape(cell_text(c.before)), escape(cell_text(c.after))]
        if delta:
            before, after = c.before, c.after
            cells.append(cell_text(after - before) if isinstance(before, int | float)
                         and isinstance(after, int | float) else "–")
        table.add_row(*cells)
    return table


def print_comparison(con: Console, cmp: Comparison) -> None:
    """`results compare A B`."""
    con.print(f"run {cmp.a.id} ({escape(cmp.a.spec_name)}, {cmp.a.started[:19]}) -> run "
              f"{cmp.b.id} ({escape(cmp.b.spec_name)}, {cmp.b.started[:19]})")
    con.print(f"design verdict: {_verdict(cmp.a.design_verdict)} -> "
              f"{_verdict(cmp.b.design_verdict)}")
    if cmp.verdicts:
        table = Table(title="verdicts that changed", title_justify="left")
        for column in ("check:target", "before", "after"):
            table.add_column(column, overflow="fold")
        for c in cmp.verdicts:
            table.add_row(escape(c.what), _verdict(c.before), _verdict(c.after))
        con.print(table)
    else:
        con.print("every verdict is the same")
    for title, changes, columns, delta in (
            ("metrics that changed", cmp.metrics, ("check:target metric", "before", "after"),
             True),
            ("--set overrides that differ", cmp.overrides, ("parameter", "before", "after"),
             False),
            ("options that differ", cmp.options, ("option", "before", "after"), False)):
        if changes:
            con.print(_change_rows(title, changes, columns, delta))
    if cmp.spec_diff:
        con.print("spec text changed:")
        for line in cmp.spec_diff:
            style = "green" if line.startswith("+") else "red" if line.startswith("-") else ""
            con.print(f"[{style}]{escape(line)}[/]" if style else escape(line))
    else:
        con.print("same spec text" + (f" ({cmp.a.spec_hash[:16]})" if cmp.a.spec_hash else ""))


def print_schema(con: Console, schema: Schema) -> None:
    """`results schema`: tables, columns, evidence kinds, example queries."""
    con.print(f"nlverify results store, schema version {schema.version}")
    for name, (description, columns) in schema.tables.items():
        table = Table(title=f"{name}: {escape(description)}", title_justify="left")
        for column in ("column", "type", "holds"):
            table.add_column(column, overflow="fold")
        for c in columns:
            table.add_row(c.name, c.type, escape(c.description))
        con.print(table)
    kinds = Table(title="evidence kinds (check_results.evidence, by its \"kind\")",
                  title_justify="left")
    for column in ("kind", "what it holds", "fields"):
        kinds.add_column(column, overflow="fold")
    for kind, (description, fields) in schema.evidence.items():
        kinds.add_row(kind, escape(description), ", ".join(fields) or "–")
    con.print(kinds)
    con.print("example queries (nlverify query \"...\" [-p VALUE], or any SQLite tool):")
    for title, sql in schema.examples:
        con.print(f"\n-- {escape(title)}\n{escape(sql)};")
