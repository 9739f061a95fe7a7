"""A campaign on the terminal: one row per case, the limits along one-axis grids, the
counts."""

from __future__ import annotations

from typing import TYPE_CHECKING

from rich.console import RenderableType
from rich.markup import escape
from rich.table import Table

from nlverify.render.base import console, print_json, rows_table

if TYPE_CHECKING:
    from nlverify.app.campaign import CampaignRun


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


def limits_table(run: CampaignRun) -> RenderableType | None:
    """Per spec with a one-axis grid: the passing run from its first value, the passing
    set."""
    if not run.limits:
        return None
    rows = [{"spec": limit.spec, "axis": limit.axis, "points": str(limit.points),
             "passes up to": "-" if limit.passing_up_to is None else f"{limit.passing_up_to:g}",
             "first failure": "-" if limit.first_failing is None else
             f"{limit.first_failing:g}", "passing set": limit.passing}
            for limit in run.limits]
    return rows_table("limits along the grid", rows)


def show_campaign(run: CampaignRun, as_json: bool) -> None:
    """`nlverify campaign`: the cases, the limits and one line of counts and settings."""
    if as_json:
        print_json(run.to_json())
        return
    con = console()
    con.print(campaign_table(run))
    limits = limits_table(run)
    if limits is not None:
        con.print(limits)
    counts = run.to_json()["summary"]
    con.print(f"{counts['passed']} of {counts['cases']} cases as expected, "
              f"{counts['failed']} failed, {counts['error']} errors; {run.units_run} of "
              f"{run.units} units run in {run.seconds:.1f} s (campaign {run.id}, "
              f"{run.settings.executor} executor, {run.settings.workers} workers)")
