"""Rendering for the terminal (rich). The only module besides cli.py that knows about rich."""

from __future__ import annotations

import contextlib
import json
import sys
from collections.abc import Callable, Iterator
from typing import Any

from rich.console import Console
from rich.markup import escape
from rich.table import Table

from nlverify.evidence import GrowthEvidence
from nlverify.verdicts import CheckResult, Expectation, Verdict

_STYLE = {Verdict.PROVED: "green", Verdict.NO_COUNTEREXAMPLE: "green",
          Verdict.FALSIFIED: "red", Verdict.INCONCLUSIVE: "yellow"}


def console(stderr: bool = False) -> Console:
    return Console(stderr=stderr, highlight=False, soft_wrap=False)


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
