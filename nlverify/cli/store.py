"""The commands that read the results store: replay, results, report, query."""

from __future__ import annotations

import click

from nlverify import render
from nlverify.cli.options import (
    db_option,
    help_when_alone,
    json_option,
)


@click.command()
@click.argument("run_id", metavar="RUN")
@click.option("--case", "case", type=int, metavar="K",
              help="Replay only stored case K (default: every stored case).")
@db_option
@json_option
def replay(run_id: str, case: int | None, db_path: str, as_json: bool) -> None:
    """Re-run a run's stored counterexamples and check they reproduce their metrics.

    Exit code 0 when every replayed case reproduces its stored metrics exactly, 1 when
    one does not.

    \b
    Example:
      nlverify replay 3f2a9c01d4e7 --case 0
    """
    from nlverify.app.replay import replay_run

    result = replay_run(db_path, run_id, case)
    render.store.show_replay(result, as_json)
    raise SystemExit(result.exit_code)


@click.group(invoke_without_command=True, no_args_is_help=False)
@click.pass_context
def results(ctx: click.Context) -> None:
    """Look at stored runs: list them, show one, compare two, describe the store.

    Every subcommand opens the database read-only; run ids may be given by a unique
    prefix.

    \b
    Example:
      nlverify results list --spec example11 --since 7d
      nlverify results show 3f2a
      nlverify results compare 3f2a 9c01
    """
    help_when_alone(ctx)


@results.command("list")
@click.option("--spec", metavar="NAME", help="Only runs of this spec (its name:).")
@click.option("--verdict", metavar="V",
              help="Only runs with this design verdict (proved, falsified, "
                   "no_counterexample, inconclusive) or outcome (passed, failed).")
@click.option("--since", metavar="DATE", help="Only runs started since DATE (2026-01-31, "
                                               "2026-01-31T14:00) or an age (7d, 12h, 2w).")
@click.option("--campaign", metavar="ID", help="Only runs of this campaign: its id, a unique "
              "id prefix, or its name (the latest run of it).")
@click.option("--limit", type=click.IntRange(1), metavar="N", help="The newest N runs.")
@db_option
@json_option
def results_list(spec: str | None, verdict: str | None, since: str | None,
                 campaign: str | None, limit: int | None, db_path: str,
                 as_json: bool) -> None:
    """List stored runs, oldest first.

    \b
    Example:
      nlverify results list --verdict falsified --since 7d
    """
    from nlverify.app.results import list_runs

    render.store.show_runs(list_runs(db_path, spec=spec, verdict=verdict, since=since,
                                     campaign=campaign, limit=limit), as_json)


@results.command("show")
@click.argument("run_id", metavar="RUN")
@click.option("--evidence", is_flag=True, help="Also print every result's evidence (JSON).")
@db_option
@json_option
def results_show(run_id: str, evidence: bool, db_path: str, as_json: bool) -> None:
    """Show a run: checks, verdicts, options, certificates and counterexamples.

    \b
    Example:
      nlverify results show 3f2a --evidence
    """
    from nlverify.app.results import show_run

    render.store.show_stored_run(show_run(db_path, run_id), evidence, as_json)


@results.command("compare")
@click.argument("run_a", metavar="RUN_A")
@click.argument("run_b", metavar="RUN_B")
@db_option
@json_option
def results_compare(run_a: str, run_b: str, db_path: str, as_json: bool) -> None:
    """Compare two runs: verdict changes, metric deltas, options, the spec diff.

    \b
    Example:
      nlverify results compare 3f2a 9c01
    """
    from nlverify.app.results import compare_runs

    render.store.show_comparison(compare_runs(db_path, run_a, run_b), as_json)


@results.command("schema")
@json_option
def results_schema(as_json: bool) -> None:
    """Describe the results store: tables, columns, evidence kinds, example queries.

    \b
    Example:
      nlverify results schema
    """
    from nlverify.app.results import schema as store_schema

    render.store.show_schema(store_schema(), as_json)


@click.command()
@click.argument("run_id", metavar="RUN", required=False)
@click.option("--campaign", "campaign", metavar="ID", help="Report a campaign (its id, a "
              "unique id prefix, or its name: the latest run of it): the spec × scenario "
              "matrix and its sweeps.")
@click.option("--index", "index", is_flag=True, help="Write the index of every stored run.")
@click.option("-o", "--output", "output", metavar="PATH", type=click.Path(dir_okay=False),
              help="The HTML file (default: reports/run-ID.html, reports/campaign-ID.html, "
                   "reports/index.html).")
@db_option
@json_option
def report(run_id: str | None, campaign: str | None, index: bool, output: str | None,
           db_path: str, as_json: bool) -> None:
    """Write a self-contained HTML report (no network needed to view it).

    A run's report holds its verdicts, the Monte Carlo envelope of y(t) re-simulated from
    the stored spec with the worst case and its disturbance, the growth plots ω(δ, R),
    certificates' level sets, the λ-program iterations and sweep curves.

    \b
    Example:
      nlverify report 3f2a
      nlverify report --campaign nightly -o reports/nightly.html
      nlverify report --index
    """
    from nlverify.app.report import write_report

    render.store.show_report(write_report(db_path, run_id, campaign, index, output), as_json)


@click.command()
@click.argument("sql")
@click.option("-p", "--param", "params", multiple=True, metavar="VALUE",
              help="A value for the next ? placeholder of SQL (repeatable).")
@db_option
@json_option
def query(sql: str, params: tuple[str, ...], db_path: str, as_json: bool) -> None:
    """Run one read-only SQL statement on the results database and print its rows.

    The database is opened read-only: a statement that would write is refused (exit 2).
    `nlverify results schema` documents the tables.

    \b
    Example:
      nlverify query "select spec_name, count(*) from runs group by spec_name"
      nlverify query "select * from runs where id like ?" -p 3f2a%
    """
    from nlverify.store.queries import run_query

    render.store.show_query(run_query(db_path, sql, params), as_json)


COMMANDS: tuple[click.Command, ...] = (replay, results, report, query,)
