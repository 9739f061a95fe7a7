"""Stored runs on the terminal: `results list/show/compare/schema`, `query`, `replay` and
`report`."""

from __future__ import annotations

import json
import textwrap
from typing import TYPE_CHECKING, Any

from rich.markup import escape
from rich.table import Table

from nlverify.evidence import CertificateEvidence
from nlverify.render.base import (
    MISSING,
    cell_text,
    console,
    plural,
    print_json,
    rows_table,
    verdict_style,
)

if TYPE_CHECKING:
    from nlverify.app.replay import Replay
    from nlverify.app.report import Written
    from nlverify.app.results import Comparison, RunDetail, Schema
    from nlverify.store.db import StoredRun
    from nlverify.store.queries import QueryResult


def _verdict(word: str | None) -> str:
    if word is None:
        return MISSING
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


def show_runs(runs: list[StoredRun], as_json: bool) -> None:
    """`results list`: the runs' table, or a line when none matches."""
    if as_json:
        print_json({"runs": [r.to_json() for r in runs]})
        return
    console().print(runs_table(runs, plural(len(runs), "run")) if runs else "no runs match")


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


def show_stored_run(detail: RunDetail, evidence: bool, as_json: bool) -> None:
    """`results show`: the run, its verdicts, metrics, certificates, counterexamples
    (and every result's evidence with ``evidence``)."""
    if as_json:
        print_json(detail.to_json())
        return
    con = console()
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
        verdict = _verdict(str(r.verdict)) if r.counts else "[dim]not sought[/]"
        table.add_row(str(i), escape(r.check), escape(r.target), verdict,
                      escape(r.summary), escape(", ".join(f"{k} {cell_text(v)}"
                                                          for k, v in r.metrics.items())))
    con.print(table)
    for r in detail.results:
        if isinstance(r.evidence, CertificateEvidence):
            con.print(f"certificate {escape(r.target)}: {escape(_certificate(r.evidence))}")
    for e in run.expectations:
        mark = "[green]as expected[/]" if e.met else "[red]NOT as expected[/]"
        con.print(f"expect {escape(e.key)}: {escape(str(e.expected))}, "
                  f"got {escape(str(e.actual or 'no result'))} ({mark})")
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
            con.print(f"evidence #{i} {escape(r.check)} {escape(r.target)}:")
            for line in evidence_lines(r.evidence.to_json()):
                con.print(escape(line))


EVIDENCE_WIDTH = 120  # columns of `results show --evidence`: a long list wraps


def _wrap(text: str, first: str, rest: str) -> list[str]:
    # numbers such as 1e-06 stay whole: no break after their hyphen
    return textwrap.wrap(text, EVIDENCE_WIDTH, initial_indent=first, subsequent_indent=rest,
                         break_on_hyphens=False)


def _scalar(value: Any) -> str:
    """A value on one line: numbers to 6 digits, a nested list in brackets."""
    if isinstance(value, list):
        return "[" + ", ".join(_scalar(v) for v in value) + "]"
    return json.dumps(value) if isinstance(value, dict) else cell_text(value)


def evidence_lines(data: Any, indent: int = 1) -> list[str]:
    """Evidence (its JSON form) as indented ``field: value`` lines: a mapping one field a
    line, a list of numbers or words on one wrapped line, a list of mappings one item a
    line (``- field: value; …``); fields without a value left out."""
    pad = "  " * indent
    if not isinstance(data, dict):
        return _wrap(_scalar(data), pad, pad + "  ")
    out: list[str] = []
    for key, value in data.items():
        if value is None:
            continue  # a field this evidence does not have (`--json` lists it as null)
        if isinstance(value, dict) and value:
            out += [f"{pad}{key}:", *evidence_lines(value, indent + 1)]
        elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            out.append(f"{pad}{key}: {len(value)}")
            for item in value:
                out += _wrap("; ".join(f"{k}: {_scalar(v)}" for k, v in item.items()),
                             f"{pad}  - ", f"{pad}    ")
        else:
            text = (", ".join(_scalar(v) for v in value) or "–" if isinstance(value, list)
                    else _scalar(value) if value != {} else "–")
            out += _wrap(f"{key}: {text}", pad, pad + "  ")
    return out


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


def _split(changes: list[Any]) -> tuple[list[Any], list[Any], list[Any]]:
    """Changes of value, things missing in B (after None) and things only in B."""
    return ([c for c in changes if c.before is not None and c.after is not None],
            [c for c in changes if c.after is None and c.before is not None],
            [c for c in changes if c.before is None and c.after is not None])


def show_comparison(cmp: Comparison, as_json: bool) -> None:
    """`results compare A B`: the verdicts, metrics, overrides and options that changed,
    and the spec diff."""
    if as_json:
        print_json(cmp.to_json())
        return
    con = console()
    con.print(f"run {cmp.a.id} ({escape(cmp.a.spec_name)}, {cmp.a.started[:19]}) -> run "
              f"{cmp.b.id} ({escape(cmp.b.spec_name)}, {cmp.b.started[:19]})")
    con.print(f"design verdict: {_verdict(cmp.a.design_verdict)} -> "
              f"{_verdict(cmp.b.design_verdict)}")
    changed, missing, added = _split(cmp.verdicts)
    if changed:
        table = Table(title="verdicts that changed", title_justify="left")
        for column in ("check:target", "before", "after"):
            table.add_column(column, overflow="fold")
        for c in changed:
            table.add_row(escape(c.what), _verdict(c.before), _verdict(c.after))
        con.print(table)
    elif not (missing or added):
        con.print("every verdict is the same")
    # a metric of a result that only one run has comes with it: not listed on its own
    alone = [c.what + " " for c in (*missing, *added)]
    metrics_changed, metrics_missing, metrics_added = _split(
        [c for c in cmp.metrics if not c.what.startswith(tuple(alone))])
    for title, changes, columns, delta in (
            ("metrics that changed", metrics_changed,
             ("check:target metric", "before", "after"), True),
            ("--set overrides that differ", cmp.overrides, ("parameter", "before", "after"),
             False),
            ("options that differ", cmp.options, ("option", "before", "after"), False)):
        if changes:
            con.print(_change_rows(title, changes, columns, delta))
    # what one run has and the other has not is not a change of value: listed apart
    for what, gone, new, value in (("results", missing, added, _verdict),
                                   ("metrics", metrics_missing, metrics_added,
                                    lambda v: escape(cell_text(v)))):
        if gone:
            con.print(f"{what} missing in B (run {cmp.b.id}): "
                      + ", ".join(f"{escape(c.what)} ({value(c.before)})" for c in gone))
        if new:
            con.print(f"{what} only in B (run {cmp.b.id}): "
                      + ", ".join(f"{escape(c.what)} ({value(c.after)})" for c in new))
    if cmp.spec_diff:
        con.print("spec text changed:")
        for line in cmp.spec_diff:
            style = "green" if line.startswith("+") else "red" if line.startswith("-") else ""
            con.print(f"[{style}]{escape(line)}[/]" if style else escape(line))
    else:
        con.print("same spec text" + (f" ({cmp.a.spec_hash[:16]})" if cmp.a.spec_hash else ""))


def show_schema(schema: Schema, as_json: bool) -> None:
    """`results schema`: tables, columns, evidence kinds, example queries."""
    if as_json:
        print_json(schema.to_json())
        return
    con = console()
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


def show_query(result: QueryResult, as_json: bool) -> None:
    """`nlverify query`: the rows, or the columns when there are none."""
    if as_json:
        print_json(result.to_json())
        return
    rows = [{c: cell_text(v) for c, v in zip(result.columns, row, strict=True)}
            for row in result.rows]
    # numbers right-aligned, text left: a column is numeric when each value is a number
    numeric = [c for i, c in enumerate(result.columns)
               if all(v[i] is None or (isinstance(v[i], int | float)
                                       and not isinstance(v[i], bool)) for v in result.rows)]
    console().print(rows_table(plural(len(rows), "row"), rows, numeric) if rows else
                    f"no rows ({', '.join(result.columns) or 'no columns'})")


def show_replay(result: Replay, as_json: bool) -> None:
    """`nlverify replay`: each case replayed, its metrics and whether they reproduced."""
    if as_json:
        print_json(result.to_json())
        return
    table = Table(title=f"replay of run {result.run_id} ({result.spec_name})")
    for col in ("case", "target", "drawn as", "kind", "escape time", "sup |x|", "r(T)-y(T)",
                "reproduced"):
        table.add_column(col, overflow="fold")
    for c in result.cases:
        m = c.replayed
        table.add_row(str(c.number), c.target, f"{c.case.stage} draw #{c.case.index}",
                      cell_text(c.case.kind or None), cell_text(m["escape_time"]),
                      cell_text(m["sup_state"]), cell_text(m["final_error"]),
                      "[green]exactly[/]" if c.exact else "[red]NO[/]")
    con = console()
    con.print(table)
    con.print("every stored metric reproduced exactly" if result.exact else
              "[red]some stored metrics were not reproduced[/]")


def show_report(written: Written, as_json: bool) -> None:
    """`nlverify report`: where the page was written and how many plots it holds."""
    if as_json:
        print_json(written.to_json())
        return
    console().print(f"report written to {escape(str(written.path))} "
                    f"({plural(written.plots, 'plot')})")
