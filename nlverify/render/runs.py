"""A check run on the terminal: the verdict table, the tables of `incremental`, `certify`
and `lambda`, what follows them, and the ranking of `rank`."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any, NoReturn, Protocol, TypeVar

from rich.console import Console, RenderableType
from rich.markup import escape
from rich.table import Table

from nlverify.evidence import CertificateEvidence, GrowthEvidence
from nlverify.render.base import STYLE, console, print_error, print_json, rows_table
from nlverify.render.progress import shown
from nlverify.verdicts import CheckResult, Expectation

if TYPE_CHECKING:
    from nlverify.app.lambda_program import LambdaRun
    from nlverify.app.rank import RankEntry
    from nlverify.pipeline import CheckRun
    from nlverify.progress import Progress


class _Run(Protocol):
    @property
    def exit_code(self) -> int: ...


R = TypeVar("R", bound=_Run)


def run_command(as_json: bool, start: Callable[[Progress], R],
                show: Callable[[R, bool], None]) -> NoReturn:
    """Every run command's tail: run under the progress bar, show the run, exit with its
    code (see :func:`~nlverify.render.progress.shown`)."""
    raise SystemExit(shown(as_json, start, show).exit_code)


READABLE_WIDTH = 120  # columns of a verdict table row: the evidence wraps, names do not


def verdict_table(results: list[CheckResult], expectations: list[Expectation]) -> Table:
    """One row per result (check, target, verdict, evidence), then one per expectation; the
    evidence wrapped at word boundaries so that a row fits :data:`READABLE_WIDTH`."""
    # Targets and summaries carry text of the spec: escaped, '[/x]' is not markup.
    rows = [(r.check, r.target,
             f"[{STYLE[r.verdict]}]{r.verdict}[/]" if r.counts else "[dim]not sought[/]",
             # a certificate not sought is listed, without a verdict that counts
             str(r.verdict) if r.counts else "not sought", r.summary) for r in results]
    rows += [("expect", e.key, "[green]as expected[/]" if e.met else "[red]NOT as expected[/]",
              "as expected" if e.met else "NOT as expected",
              f"expected {e.expected}, got {e.actual or 'no result'}") for e in expectations]
    names = [max(len(row[k]) for row in rows) for k in (0, 1, 3)]
    # 13: the borders and padding of four columns
    evidence = max(40, READABLE_WIDTH - 13 - sum(max(n, 7) for n in names))
    table = Table()
    table.add_column("check")
    table.add_column("target")
    table.add_column("verdict")
    table.add_column("evidence", overflow="fold", max_width=evidence)
    for check, target, verdict, _, summary in rows:
        table.add_row(escape(check), escape(target), verdict, escape(summary))
    return table


def print_run_end(con: Console, run: CheckRun) -> None:
    """What follows a run's tables: skipped checks, the override note, then the headline
    (design verdict, expectations, exit code) and where the run was stored (or why it
    could not be)."""
    for name, reason in run.skipped:
        con.print(f"skipped {escape(name)}: {escape(reason)}")
    if run.note:
        con.print(f"note: {escape(run.note)}")
    con.print(escape(run.headline))
    con.print(f"run {run.run_id} stored" if run.run_id else "not stored")
    if run.store_error is not None:  # the run's verdicts were not stored
        print_error(" ".join(f"{run.store_error} (the verdicts above were not "
                             "stored)".split()))


def show_check_run(run: CheckRun, as_json: bool, *, data: Mapping[str, Any] | None = None,
             title: str | None = None, before: Sequence[RenderableType] = (),
             after: Sequence[RenderableType] = ()) -> None:
    """Print a check run: its tables and what follows them, or its JSON.

    Parameters
    ----------
    run
        The run.
    as_json
        Print ``data`` (default: the run's JSON) instead of the tables.
    title
        The verdict table's title (default: the spec's name).
    before, after
        What to print before and after the verdict table.
    """
    if as_json:
        print_json(run.to_json() if data is None else data)
        return
    con = console()
    for item in before:
        con.print(item)
    title = title or run.prepared.loaded.spec.name
    # the title on its own line: as a table title it is padded to the table's width
    con.print(escape(title))
    if run.results or run.expectations:  # a run that checked nothing has no rows to show
        con.print(verdict_table(run.results, run.expectations))
    for item in after:
        con.print(item)
    print_run_end(con, run)


def show_check(run: CheckRun, as_json: bool) -> None:
    """`nlverify check`: the verdict table under the spec's name and title."""
    spec = run.prepared.loaded.spec
    show_check_run(run, as_json, title=f"{spec.name}: {spec.title}" if spec.title else None)


def _evidence(run: CheckRun) -> list[dict[str, Any]]:
    return [{"target": r.target, "evidence": r.evidence.to_json()} for r in run.results]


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


def show_incremental(run: CheckRun, as_json: bool) -> None:
    """`nlverify incremental`: each map's growth table, then the verdicts."""
    empty = ["nothing to analyse: this design has no algebraic map and no controller "
             "states"] if not run.results else []
    growth = [t for t in map(growth_table, run.results) if t is not None]
    show_check_run(run, as_json, data={**run.to_json(), "analysis": _evidence(run)},
             before=[*empty, *growth])


def certificate_table(result: CheckResult) -> Table | None:
    """The certificate of a ``lyapunov`` result: V, P, level, region, bounds, solver."""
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


def show_certify(run: CheckRun, as_json: bool) -> None:
    """`nlverify certify`: the verdicts, then each certificate in full."""
    tables = [t for t in map(certificate_table, run.results) if t is not None]
    show_check_run(run, as_json, data={**run.to_json(), "certificates": _evidence(run)},
             after=tables)


def show_lambda(result: LambdaRun, as_json: bool) -> None:
    """`nlverify lambda`: the convex–concave iterations (the first row is the start) and
    the consistency checkpoints, then the verdicts."""
    evidence = result.evidence
    iterations = [{"#": str(k), "objective": f"{it.objective:.8g}",
                   "solver status": it.status, "kept": "yes" if it.accepted else "no",
                   "solve time (s)": f"{it.solve_time_s:.3f}",
                   "λ": ", ".join(f"{v:.5g}" for v in it.lam)}
                  for k, it in enumerate(evidence.iterations)]
    checkpoints = [{"t": f"{c.t:g}", "‖η₁‖": f"{c.eta1_norm:.6g}",
                    "γ‖η₂(λ*)‖": f"{c.gamma_eta2_norm:.6g}",
                    "max over admissible λ": f"{c.reachable:.6g}",
                    "holds": "yes" if c.satisfied else "no"} for c in evidence.checkpoints]
    before = [rows_table("convex-concave iterations", iterations)] if iterations else []
    show_check_run(result.run, as_json, data=result.to_json(),
             before=[*before, rows_table("consistency checkpoints", checkpoints)])


def show_ranking(entries: list[RankEntry], as_json: bool) -> None:
    """`nlverify rank`: the designs, the most robust first."""
    if as_json:
        print_json({"ranking": [e.to_json() for e in entries]})
        return
    parameter = entries[0].parameter
    rows = [{"#": str(i + 1), "spec": e.spec,
             f"passing run of {parameter}": "-" if e.passing is None else
             f"{e.start:g} to {e.passing:g}",
             "first failure": "-" if e.first_failing is None else f"{e.first_failing:g}",
             "run": e.run_id or ""} for i, e in enumerate(entries)]
    console().print(rows_table(f"ranking by {parameter}", rows))
