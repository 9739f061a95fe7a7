"""Rendering for the terminal (rich). The only module besides cli.py that knows about rich."""

from __future__ import annotations

import contextlib
import json
import math
import sys
import time
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any

from rich.console import Console
from rich.markup import escape
from rich.table import Table

from nlverify.evidence import GrowthEvidence
from nlverify.verdicts import CheckResult, Expectation, Verdict

if TYPE_CHECKING:
    from nlverify.app.campaign import CampaignRun
    from nlverify.campaign.run import ProgressState

_STYLE = {Verdict.PROVED: "green", Verdict.NO_COUNTEREXAMPLE: "green",
          Verdict.FALSIFIED: "red", Verdict.INCONCLUSIVE: "yellow"}


def console(stderr: bool = False) -> Console:
    # emoji off: "check:target:" in a summary is text, not an emoji code like ":loop:"
    return Console(stderr=stderr, highlight=False, soft_wrap=False, emoji=False)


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


def _clock(seconds: float | None) -> str:
    if seconds is None:
        return "?"
    minutes, secs = divmod(int(round(seconds)), 60)
    return f"{minutes // 60}:{minutes % 60:02d}:{secs:02d}" if minutes >= 60 else \
        f"{minutes}:{secs:02d}"


def progress_line(state: ProgressState) -> str:
    """One plain progress line: units done, failures so far, elapsed time and ETA."""
    return (f"campaign: {state.done}/{state.total} units done, {state.failures} failing, "
            f"{_clock(state.elapsed)} elapsed, ETA {_clock(state.eta)}")


@contextlib.contextmanager
def campaign_progress(terminal: bool, interval: float = 5.0
                      ) -> Iterator[Callable[[ProgressState], None]]:
    """A campaign's progress: a rich bar on a terminal; otherwise (a CI log) a plain line
    on stderr at the start, then at most every ``interval`` seconds, and at the end."""
    if terminal:
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeRemainingColumn,
        )

        columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                   TextColumn("{task.fields[failures]} failing"), TimeRemainingColumn())
        with Progress(*columns, console=console(stderr=True), transient=True) as bar:
            task = bar.add_task("campaign", total=None, failures=0)

            def update(state: ProgressState) -> None:
                bar.update(task, total=state.total, completed=state.done,
                           failures=state.failures)

            yield update
        return
    last = [-math.inf]

    def line(state: ProgressState) -> None:
        moment = time.monotonic()
        if moment - last[0] >= interval or state.done == state.total:
            last[0] = moment
            sys.stderr.write(progress_line(state) + "\n")
            sys.stderr.flush()

    yield line


def campaign_table(run: CampaignRun) -> Table:
    """One row per case: its status, its verdicts and what did not hold."""
    table = Table(title=escape(f"campaign {run.name} ({run.id})"), title_justify="left")
    for column in ("case", "status", "verdicts", "not as expected"):
        table.add_column(column, overflow="fold")
    style = {"passed": "green", "failed": "red", "error": "red"}
    for o in run.outcomes:
        verdicts = ", ".join(f"{r.check}:{r.target} {r.verdict}" for r in o.results)
        table.add_row(escape(o.case.id), f"[{style[o.status]}]{o.status}[/]", escape(verdicts),
                      escape("; ".join(o.problems())))
    return table


def limits_table(run: CampaignRun) -> Table | None:
    """Per spec with a one-axis grid: the passing run from the smallest value up."""
    if not run.limits:
        return None
    rows = [{"spec": limit.spec, "axis": limit.axis, "points": str(limit.points),
             "passes up to": "-" if limit.passing_up_to is None else f"{limit.passing_up_to:g}",
             "first failure": "-" if limit.first_failing is None else
             f"{limit.first_failing:g}"} for limit in run.limits]
    return rows_table("limits along the grid", rows)
