"""Command-line interface: parses arguments, calls one library function, renders."""

from __future__ import annotations

import json
import os
import shlex
import sys
import traceback
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import click
from rich.markup import escape

from nlverify import __version__, render
from nlverify.certify.registry import CERTIFICATE_NAMES
from nlverify.errors import NlverifyError, UsageError
from nlverify.sim.registry import ENGINE_NAMES, engine_help, family_help
from nlverify.verdicts import Outcome

if TYPE_CHECKING:
    from rich.console import Console

    from nlverify.pipeline import CheckRun


def _sets(values: Sequence[str]) -> tuple[tuple[str, float | str], ...]:
    from nlverify.spec.overrides import parse_sets

    return parse_sets(values)


def _command() -> str:
    return "nlverify " + " ".join(shlex.quote(a) for a in sys.argv[1:])


SET_HELP = ("Override the spec (repeatable): a parameter (theta_hat=1.5), rate_hz=50, "
            "method=zoh, r=0.5 (the reference step), u2.bound=0.4, or a dotted path.")


db_option = click.option(
    "--db", "db_path", metavar="PATH", default=None,
    help="Results database (default: $NLVERIFY_DB or ./nlverify.db).")
json_option = click.option("--json", "as_json", is_flag=True,
                           help="Print one JSON object instead of tables.")


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="nlverify")
@click.option("--debug", is_flag=True, help="Show tracebacks for errors.")
def cli(debug: bool) -> None:
    """Analyse and verify nonlinear feedback designs.

    A spec (YAML) describes a plant of the class L(M, P, F) or an ODE, the bounds on the
    actuator (u1) and sensor (u2) disturbances and a controller. `nlverify check` runs
    the spec's checks and stores the run in SQLite.

    \b
    Example:
      nlverify check specs/example11.yaml
      nlverify validate specs/*.yaml
    """


@cli.command()
@click.argument("specs", nargs=-1, required=True, type=click.Path(dir_okay=False))
@json_option
def validate(specs: tuple[str, ...], as_json: bool) -> None:
    """Validate spec files (YAML, schema, expressions, model) without running checks.

    \b
    Example:
      nlverify validate specs/*.yaml
    """
    from nlverify.app.validate import validate_specs

    checked = validate_specs(specs)
    if len(checked) == 1 and checked[0].error is not None:
        raise checked[0].error  # one file: its error, as every command reports one
    if as_json:
        render.print_json({"valid": [v.to_json() for v in checked if v.valid],
                           "invalid": [v.to_json() for v in checked if not v.valid]})
    else:
        for v in checked:
            if v.valid:
                render.console().print(f"[green]ok[/] {escape(v.file)} ({v.name})")
            else:
                assert v.error is not None
                render.print_error(" ".join(str(v.error).split()))
    if not all(v.valid for v in checked):
        raise SystemExit(int(Outcome.USER_ERROR))


@cli.command()
@click.argument("spec", type=click.Path(dir_okay=False))
@db_option
@json_option
@click.option("--only", metavar="CHECK", help="Run only this check.")
@click.option("--set", "sets", multiple=True, metavar="NAME=VALUE", help=SET_HELP)
@click.option("--no-store", is_flag=True, help="Do not write the run to the database.")
@click.option("--bisect", "bisect", metavar="CHANNEL", default=None,
              help="Run only the montecarlo check, adding the smallest falsifying constant "
                   "bias (or initial value) of CHANNEL, e.g. u2.")
def check(spec: str, db_path: str | None, as_json: bool, only: str | None,
          sets: tuple[str, ...], no_store: bool, bisect: str | None) -> None:
    """Run a spec's checks, print the verdict table and store the run.

    Exit codes: 0 every check passed (or every `expect:` held), 1 a check failed or an
    expectation did not hold, 2 bad spec or arguments, 3 inconclusive, 4 runtime failure.

    \b
    Example:
      nlverify check specs/example11.yaml
      nlverify check specs/appendixA-model-follower.yaml --set theta_hat=2 --json
      nlverify check specs/example11.yaml --bisect u2
    """
    from nlverify.app.check import check_spec
    from nlverify.store.db import default_db_path

    only_options = None
    if bisect is not None:
        if only not in (None, "montecarlo"):
            raise UsageError(f"--bisect runs the montecarlo check; it cannot go with --only "
                             f"{only}")
        only, only_options = "montecarlo", {"bisect": {"channel": bisect}}
    with render.progress_bar(not as_json and sys.stderr.isatty()) as progress:
        run = check_spec(spec, db_path=db_path or default_db_path(), command=_command(),
                         only=only, overrides=_sets(sets), store_results=not no_store,
                         only_options=only_options, progress=progress)
    if as_json:
        render.print_json(run.to_json())
    else:
        loaded = run.prepared.loaded
        title = f"{loaded.spec.name}: {loaded.spec.title}" if loaded.spec.title else \
            loaded.spec.name
        con = render.console()
        con.print(render.verdict_table(title, run.results, run.expectations))
        _print_run_end(con, run)
    raise SystemExit(run.exit_code)


@cli.command()
@click.argument("spec", type=click.Path(dir_okay=False))
@click.option("--map", "maps", multiple=True, metavar="NAME",
              help="Analyse only this map (M, M_inverse, F, C_P, controller, a spec "
                   "function; repeatable).")
@click.option("--radius", "radii", multiple=True, metavar="R",
              type=click.FloatRange(min=0, min_open=True),
              help="Radius ‖u‖ <= R of the growth table (repeatable; default 1 ... 1e4).")
@click.option("--delta", "deltas", multiple=True, metavar="D",
              type=click.FloatRange(min=0, min_open=True),
              help="Deviation ‖v‖ <= δ (repeatable; default 0.1, 1, 10).")
@click.option("--set", "sets", multiple=True, metavar="NAME=VALUE", help=SET_HELP)
@db_option
@json_option
@click.option("--no-store", is_flag=True, help="Do not write the run to the database.")
def incremental(spec: str, maps: tuple[str, ...], radii: tuple[float, ...],
                deltas: tuple[float, ...], sets: tuple[str, ...], db_path: str | None,
                as_json: bool, no_store: bool) -> None:
    """Incremental stability of the design's maps: growth table ω(δ, R) and verdicts.

    Runs the `incremental` check (also part of `nlverify check`) and stores the run.

    \b
    Example:
      nlverify incremental specs/example11.yaml --map F --radius 1 --radius 10 --radius 100
    """
    from nlverify.app.incremental import incremental_spec
    from nlverify.store.db import default_db_path

    with render.progress_bar(not as_json and sys.stderr.isatty()) as progress:
        run = incremental_spec(spec, maps=maps, radii=radii, deltas=deltas,
                               overrides=_sets(sets), db_path=db_path or default_db_path(),
                               command=_command(), store_results=not no_store,
                               progress=progress)
    if as_json:
        data = run.to_json()
        data["analysis"] = [{"target": r.target, "evidence": r.evidence.to_json()}
                            for r in run.results]
        render.print_json(data)
    else:
        con = render.console()
        if not run.results:
            con.print("nothing to analyse: this design has no algebraic map and no "
                      "controller states")
        for result in run.results:
            growth = render.growth_table(result)
            if growth is not None:
                con.print(growth)
        con.print(render.verdict_table(run.prepared.loaded.spec.name, run.results,
                                       run.expectations))
        _print_run_end(con, run)
    raise SystemExit(run.exit_code)


@cli.command()
@click.argument("spec", type=click.Path(dir_okay=False))
@click.option("--certificate", "certificates", multiple=True, metavar="NAME",
              type=click.Choice(CERTIFICATE_NAMES),
              help="Seek this certificate (repeatable; default: the spec's lyapunov "
                   "options, else the linearization and the ultimate bound).")
@click.option("--set", "sets", multiple=True, metavar="NAME=VALUE", help=SET_HELP)
@db_option
@json_option
@click.option("--no-store", is_flag=True, help="Do not write the run to the database.")
def certify(spec: str, certificates: tuple[str, ...], sets: tuple[str, ...],
            db_path: str | None, as_json: bool, no_store: bool) -> None:
    """Prove stability with Lyapunov, LMI and SOS certificates (the `lyapunov` check).

    Each certificate is re-verified in exact arithmetic before it is called proved;
    the run is stored as by `check`.

    \b
    Example:
      nlverify certify specs/example14.yaml
      nlverify certify specs/example2-observer-cubic.yaml --certificate region_of_attraction
    """
    from nlverify.app.certify import certify_spec
    from nlverify.store.db import default_db_path

    with render.progress_bar(not as_json and sys.stderr.isatty()) as progress:
        run = certify_spec(spec, certificates=certificates, overrides=_sets(sets),
                           db_path=db_path or default_db_path(), command=_command(),
                           store_results=not no_store, progress=progress)
    if as_json:
        data = run.to_json()
        data["certificates"] = [{"target": r.target, "evidence": r.evidence.to_json()}
                                for r in run.results]
        render.print_json(data)
    else:
        con = render.console()
        con.print(render.verdict_table(run.prepared.loaded.spec.name, run.results,
                                       run.expectations))
        for result in run.results:
            table = render.certificate_table(result)
            if table is not None:
                con.print(table)
        _print_run_end(con, run)
    raise SystemExit(run.exit_code)


@cli.command()
@json_option
def specs(as_json: bool) -> None:
    """List the shipped catalog of specs (specs/*.yaml) with titles and sources; the
    caption says where the files are (in the package when nlverify is installed).

    \b
    Example:
      nlverify specs
      nlverify specs --json
    """
    from nlverify.catalog import catalog
    from nlverify.spec.package_data import SPECS_DIR

    entries = catalog()
    if as_json:
        render.print_json(entries)
        return
    from rich.table import Table

    table = Table(title="nlverify catalog", caption=f"specs/ is {escape(str(SPECS_DIR))}")
    for col in ("file", "title", "source"):
        table.add_column(col, overflow="fold")
    for e in entries:
        table.add_row(escape(e["file"]), escape(e["title"]), escape(e["source"]))
    render.console().print(table)


@cli.command()
@click.argument("specs", nargs=-1, required=True, type=click.Path(dir_okay=False))
@db_option
@json_option
def rank(specs: tuple[str, ...], db_path: str | None, as_json: bool) -> None:
    """Rank designs by their montecarlo sweeps: the most robust first.

    Each spec's montecarlo check must sweep the same parameter (e.g. theta_hat); every
    run is stored as by `check`.

    \b
    Example:
      nlverify rank specs/appendixA-*.yaml
    """
    from nlverify.app.rank import rank_specs
    from nlverify.store.db import default_db_path

    entries = rank_specs(list(specs), db_path=db_path or default_db_path(), command=_command())
    if as_json:
        render.print_json({"ranking": [e.to_json() for e in entries]})
        return
    parameter = entries[0].parameter
    rows = [{"#": str(i + 1), "spec": e.spec,
             f"passing run of {parameter}": "-" if e.passing is None else
             f"{e.start:g} to {e.passing:g}",
             "first failure": "-" if e.first_failing is None else f"{e.first_failing:g}",
             "run": e.run_id or ""} for i, e in enumerate(entries)]
    render.console().print(render.rows_table(f"ranking by {parameter}", rows))


@cli.command()
@click.argument("run_id", metavar="RUN")
@click.option("--case", "case", type=int, default=None, metavar="K",
              help="Replay only stored case K (default: every stored case).")
@db_option
@json_option
def replay(run_id: str, case: int | None, db_path: str | None, as_json: bool) -> None:
    """Re-run a run's stored counterexamples and check they reproduce their metrics.

    Exit code 0 when every replayed case reproduces its stored metrics exactly, 1 when
    one does not.

    \b
    Example:
      nlverify replay 3f2a9c01d4e7 --case 0
    """
    from nlverify.app.replay import replay_run
    from nlverify.store.db import default_db_path

    result = replay_run(db_path or default_db_path(), run_id, case)
    if as_json:
        render.print_json(result.to_json())
    else:
        from rich.table import Table

        table = Table(title=f"replay of run {result.run_id} ({result.spec_name})")
        for col in ("case", "target", "drawn as", "kind", "escape time", "sup |x|", "r(T)-y(T)",
                    "reproduced"):
            table.add_column(col, overflow="fold")
        for c in result.cases:
            m = c.replayed
            table.add_row(str(c.number), c.target, f"{c.case['stage']} draw #{c.case['index']}",
                          render.cell_text(c.case.get("kind")),
                          render.cell_text(m["escape_time"]), render.cell_text(m["sup_state"]),
                          render.cell_text(m["final_error"]),
                          "[green]exactly[/]" if c.exact else "[red]NO[/]")
        con = render.console()
        con.print(table)
        con.print("every stored metric reproduced exactly" if result.exact else
                  "[red]some stored metrics were not reproduced[/]")
    raise SystemExit(0 if result.exact else 1)


@cli.command()
@click.argument("spec", type=click.Path(dir_okay=False))
@click.option("--disturbance", "disturbance", default="zero", show_default=True,
              metavar="FAMILY[:k=v,...]",
              help="Disturbance family inside the spec's bounds, with its options and "
                   f"their defaults: {family_help()}; every family takes scale=1 (e.g. "
                   "piecewise:hold=0.5,scale=0.8).")
@click.option("-n", "--trajectories", "n", type=click.IntRange(1, 50), default=None,
              help="Number of trajectories (default 1 for zero, else 3).")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the draws.")
@click.option("--set", "sets", multiple=True, metavar="NAME=VALUE", help=SET_HELP)
@click.option("--engine", type=click.Choice(ENGINE_NAMES), default="fast",
              show_default=True, help=engine_help())
@click.option("--horizon", type=click.FloatRange(min=0, min_open=True), default=20.0,
              show_default=True, help="Final time.")
@click.option("--dt", "dt", type=click.FloatRange(min=0, min_open=True), default=None,
              help="Plant step of the fixed-step engines (default 1e-3, or the sample "
                   "period / 10 for a sampled controller).")
@click.option("--plot", "plot", type=click.Path(dir_okay=False), default=None,
              metavar="OUT.svg", help="Write an SVG plot of y, u and the states.")
@json_option
def simulate(spec: str, disturbance: str, n: int | None, seed: int, sets: tuple[str, ...],
             engine: str, horizon: float, dt: float | None, plot: str | None,
             as_json: bool) -> None:
    """Simulate a few closed-loop trajectories of a spec; print their metrics.

    \b
    Example:
      nlverify simulate specs/example11.yaml --disturbance constant -n 5 --plot ex11.svg
      nlverify simulate specs/appendixC-discrete-model-follower.yaml --set theta_hat=3
    """
    from nlverify.app.simulate import metrics_rows, plot_run, simulate_spec
    from nlverify.sim.disturbances import parse_family

    family, options = parse_family(disturbance)
    if plot is not None and not plot.endswith(".svg"):
        raise UsageError(f"--plot {plot}: the plot is an SVG file; name it *.svg")
    if plot is not None and not os.access(Path(plot).resolve().parent, os.W_OK):
        raise UsageError(f"--plot {plot}: the folder {Path(plot).resolve().parent} does not "
                         "exist or is not writable")
    with render.progress_bar(not as_json and sys.stderr.isatty()) as progress:
        run = simulate_spec(spec, family, options, n=n, seed=seed, overrides=_sets(sets),
                            engine=engine, horizon=horizon, dt=dt, progress=progress)
    if plot is not None:
        plot_run(run, plot)
    if as_json:
        data = run.to_json()
        data["plot"] = plot
        render.print_json(data)
        return
    for warning in run.warnings:
        click.echo(f"warning: {warning}", err=True)
    r = run.result
    title = (f"{run.system.name}: {family} disturbance, {r.engine} engine, T = "
             f"{r.grid.horizon if r.grid else horizon:g}")
    con = render.console()
    con.print(render.rows_table(title, metrics_rows(run)))
    note = f"{r.elapsed_s:.2f} s simulating"
    if r.compile_s > 0.05:
        note += f", {r.compile_s:.2f} s compiling"
    if r.step_halving_error is not None:
        note += f"; step-halving error estimate {r.step_halving_error:.2g}"
    con.print(note + (f"; plot written to {plot}" if plot else ""))


@cli.command()
@click.option("--n", "n", type=click.IntRange(1), default=2_000, show_default=True,
              help="Trajectories on the fast engine and the hand-written kernel.")
@click.option("--reference-n", "reference_n", type=click.IntRange(0), default=2,
              show_default=True, help="Trajectories (the first ones) on the reference engine.")
@click.option("--plain-n", "plain_n", type=click.IntRange(0), default=2, show_default=True,
              help="Trajectories (the first ones) on the plain solve_ivp loop.")
@click.option("--rounds", type=click.IntRange(1), default=3, show_default=True,
              help="Interleaved rounds of the fast engine and the hand-written kernel.")
@click.option("--scaling", is_flag=True, help="Also N = 1e3, 1e4, 1e5 (throughput, memory).")
@click.option("--horizons", is_flag=True, help="Also horizons 10, 20, 40 s at N.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the θ̂ draws.")
@json_option
def bench(n: int, reference_n: int, plain_n: int, rounds: int, scaling: bool, horizons: bool,
          seed: int, as_json: bool) -> None:
    """Benchmark the fast engine on the Appendix A campaign against plain solve_ivp, a
    hand-written numba kernel and the reference engine, in one process.

    θ̂ ~ U[1, 3] per trajectory, 20 s, 400 Hz RK4 controller, 10 plant substeps.

    \b
    Example:
      nlverify bench --n 2000 --scaling --horizons
    """
    from nlverify.app.bench import CAMPAIGN, run_bench

    with render.progress_bar(not as_json and sys.stderr.isatty()) as progress:
        result = run_bench(n, reference_n, seed, progress, plain_n, rounds, scaling,
                           horizons)
    if as_json:
        render.print_json(result.to_json())
        return
    con = render.console()
    labels = {"fast": "fast engine (generated kernel)",
              "handwritten": "hand-written numba kernel (benchmarks/)",
              "plain_solve_ivp": "plain solve_ivp per trajectory (benchmarks/)",
              "reference": "reference engine (solve_ivp)"}
    rows = [{"": labels[key], "trajectories": str(row.n), "horizon": f"{row.horizon:g}",
             "seconds": f"{row.seconds:.3g}", "trajectories/s": f"{row.per_second:.4g}",
             "fast engine ratio": f"{result.ratio(key):.3g}x"}
            for key, row in result.rows.items()]
    con.print(render.rows_table(CAMPAIGN, rows))
    con.print(f"fast engine: {result.ratio('plain_solve_ivp'):.4g}x plain solve_ivp, "
              f"{result.ratio('handwritten'):.3g}x the hand-written kernel; compile "
              f"{result.compile_seconds:.2f} s")
    extra = [{"": "fast engine", "trajectories": str(r.n), "horizon": f"{r.horizon:g}",
              "seconds": f"{r.seconds:.3g}", "trajectories/s": f"{r.per_second:.4g}",
              "peak traced MiB": f"{r.peak_traced_mib or 0:.1f}",
              "peak RSS MiB": f"{r.peak_rss_mib or 0:.0f}"}
             for r in (*result.scaling, *result.horizons)]
    if extra:
        con.print(render.rows_table("scaling in N and in the horizon", extra))
    agreement = ", ".join(f"{k} {v:.3g}" for k, v in result.agreement.items())
    con.print(f"agreement: {agreement}")
    con.print(f"{result.tracking} of {n} track (|y(20) - 1| < 0.05), {result.diverged} "
              "diverged")


@cli.group(invoke_without_command=True, no_args_is_help=False)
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
    if ctx.invoked_subcommand is None:  # `nlverify results` alone: its help, not an error
        click.echo(ctx.get_help())


@results.command("list")
@click.option("--spec", metavar="NAME", help="Only runs of this spec (its name:).")
@click.option("--verdict", metavar="V",
              help="Only runs with this design verdict (proved, falsified, "
                   "no_counterexample, inconclusive) or outcome (passed, failed).")
@click.option("--since", metavar="DATE", help="Only runs started since DATE (2026-01-31, "
                                               "2026-01-31T14:00) or an age (7d, 12h, 2w).")
@click.option("--campaign", metavar="ID", help="Only runs of this campaign.")
@click.option("--limit", type=click.IntRange(1), metavar="N", help="The newest N runs.")
@db_option
@json_option
def results_list(spec: str | None, verdict: str | None, since: str | None,
                 campaign: str | None, limit: int | None, db_path: str | None,
                 as_json: bool) -> None:
    """List stored runs, oldest first.

    \b
    Example:
      nlverify results list --verdict falsified --since 7d
    """
    from nlverify.app.results import list_runs
    from nlverify.store.db import default_db_path

    runs = list_runs(db_path or default_db_path(), spec=spec, verdict=verdict, since=since,
                     campaign=campaign, limit=limit)
    if as_json:
        render.print_json({"runs": [r.to_json() for r in runs]})
        return
    con = render.console()
    con.print(render.runs_table(runs, f"{len(runs)} run{'s' if len(runs) != 1 else ''}") if runs
              else "no runs match")


@results.command("show")
@click.argument("run_id", metavar="RUN")
@click.option("--evidence", is_flag=True, help="Also print every result's evidence (JSON).")
@db_option
@json_option
def results_show(run_id: str, evidence: bool, db_path: str | None, as_json: bool) -> None:
    """Show a run: checks, verdicts, options, certificates and counterexamples.

    \b
    Example:
      nlverify results show 3f2a --evidence
    """
    from nlverify.app.results import show_run
    from nlverify.store.db import default_db_path

    detail = show_run(db_path or default_db_path(), run_id)
    if as_json:
        render.print_json(detail.to_json())
        return
    render.print_run(render.console(), detail, evidence)


@results.command("compare")
@click.argument("run_a", metavar="RUN_A")
@click.argument("run_b", metavar="RUN_B")
@db_option
@json_option
def results_compare(run_a: str, run_b: str, db_path: str | None, as_json: bool) -> None:
    """Compare two runs: verdict changes, metric deltas, options, the spec diff.

    \b
    Example:
      nlverify results compare 3f2a 9c01
    """
    from nlverify.app.results import compare_runs
    from nlverify.store.db import default_db_path

    comparison = compare_runs(db_path or default_db_path(), run_a, run_b)
    if as_json:
        render.print_json(comparison.to_json())
        return
    render.print_comparison(render.console(), comparison)


@results.command("schema")
@json_option
def results_schema(as_json: bool) -> None:
    """Describe the results store: tables, columns, evidence kinds, example queries.

    \b
    Example:
      nlverify results schema
    """
    from nlverify.app.results import schema as store_schema

    described = store_schema()
    if as_json:
        render.print_json(described.to_json())
        return
    render.print_schema(render.console(), described)


@cli.command()
@click.argument("run_id", metavar="RUN", required=False)
@click.option("--campaign", "campaign", metavar="ID", help="Report a campaign: the spec × "
              "scenario matrix and its sweeps.")
@click.option("--index", "index", is_flag=True, help="Write the index of every stored run.")
@click.option("-o", "--output", "output", metavar="PATH", type=click.Path(dir_okay=False),
              help="The HTML file (default: reports/run-ID.html, reports/campaign-ID.html, "
                   "reports/index.html).")
@db_option
@json_option
def report(run_id: str | None, campaign: str | None, index: bool, output: str | None,
           db_path: str | None, as_json: bool) -> None:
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
    from nlverify.app.report import report_campaign, report_index, report_run
    from nlverify.store.db import default_db_path

    if sum((run_id is not None, campaign is not None, index)) != 1:
        raise UsageError("give one of RUN, --campaign ID or --index")
    db = db_path or default_db_path()
    if run_id is not None:
        written = report_run(db, run_id, output)
    elif campaign is not None:
        written = report_campaign(db, campaign, output)
    else:
        written = report_index(db, output)
    if as_json:
        render.print_json(written.to_json())
    else:
        render.console().print(f"report written to {escape(str(written.path))} "
                               f"({written.plots} plot{'s' if written.plots != 1 else ''})")


@cli.command()
@click.argument("sql")
@click.option("-p", "--param", "params", multiple=True, metavar="VALUE",
              help="A value for the next ? placeholder of SQL (repeatable).")
@db_option
@json_option
def query(sql: str, params: tuple[str, ...], db_path: str | None, as_json: bool) -> None:
    """Run one read-only SQL statement on the results database and print its rows.

    The database is opened read-only: a statement that would write is refused (exit 2).
    `nlverify results schema` documents the tables.

    \b
    Example:
      nlverify query "select spec_name, count(*) from runs group by spec_name"
      nlverify query "select * from runs where id like ?" -p 3f2a%
    """
    from nlverify.store.db import default_db_path
    from nlverify.store.queries import run_query

    result = run_query(db_path or default_db_path(), sql, params)
    if as_json:
        render.print_json(result.to_json())
        return
    rows = [{c: render.cell_text(v) for c, v in zip(result.columns, row, strict=True)}
            for row in result.rows]
    con = render.console()
    con.print(render.rows_table(f"{len(rows)} row{'s' if len(rows) != 1 else ''}", rows)
              if rows else f"no rows ({', '.join(result.columns) or 'no columns'})")


@cli.command("lambda")
@click.argument("spec", type=click.Path(dir_okay=False))
@click.option("--set", "sets", multiple=True, metavar="NAME=VALUE", help=SET_HELP)
@db_option
@json_option
@click.option("--no-store", is_flag=True, help="Do not write the run to the database.")
def lambda_(spec: str, sets: tuple[str, ...], db_path: str | None, as_json: bool,
            no_store: bool) -> None:
    """Solve a spec's λ program (lambda_program block) and re-simulate C(λ*).

    Prints λ*, the small-gain margin, each iteration's objective and solver status, the
    checkpoints and the predicted and measured tracking errors; stores the run.

    \b
    Example:
      nlverify lambda specs/sec241-lambda.yaml
    """
    from nlverify.app.lambda_program import lambda_spec
    from nlverify.store.db import default_db_path

    with render.progress_bar(not as_json and sys.stderr.isatty()) as progress:
        result = lambda_spec(spec, db_path=db_path or default_db_path(), command=_command(),
                             overrides=_sets(sets), store_results=not no_store,
                             progress=progress)
    run = result.run
    if as_json:
        render.print_json(result.to_json())
    else:
        con = render.console()
        if result.evidence.iterations:
            con.print(render.rows_table("convex-concave iterations", result.iteration_rows()))
        con.print(render.rows_table("consistency checkpoints", result.checkpoint_rows()))
        con.print(render.verdict_table(run.prepared.loaded.spec.name, run.results,
                                       run.expectations))
        _print_run_end(con, run)
    raise SystemExit(run.exit_code)


@cli.command()
@click.argument("what", type=click.Choice(["spec", "campaign"]), default="spec")
def schema(what: str) -> None:
    """Print the JSON Schema of the spec format, every check's options included (or of
    the campaign format), for editors with a YAML language server.

    \b
    Example:
      nlverify schema > nlverify.schema.json
      nlverify schema campaign > campaign.schema.json
    """
    if what == "campaign":
        from nlverify.campaign.model import campaign_schema

        data = campaign_schema()
    else:
        from nlverify.app.schema import spec_schema

        data = spec_schema()
    sys.stdout.write(json.dumps(data, indent=2) + "\n")


@cli.group(invoke_without_command=True)
@click.pass_context
def design(ctx: click.Context) -> None:
    """Design controllers from a spec's plant and write them into a new spec.

    \b
    Example:
      nlverify design damping specs/sec233-nonlinear-damping.yaml -o damped.yaml
    """
    if ctx.invoked_subcommand is None:
        click.echo(ctx.get_help())


@design.command("damping")
@click.argument("spec", type=click.Path(dir_okay=False))
@click.option("-o", "--output", "output", required=True, metavar="NEW.yaml",
              type=click.Path(dir_okay=False), help="The spec to write (never the input).")
@click.option("--poles", metavar="P1,P2,...", default=None,
              help="Place the poles of A - BK here (n values, conjugate pairs as "
                   "-1+2j,-1-2j); write --poles=-1,-2.")
@click.option("--lqr-q", "lqr_q", metavar="Q1[,Q2,...]", default=None,
              help="LQR state weight: the diagonal of Q, or one value for that times I "
                   "(the default is LQR with Q = I, R = 1).")
@click.option("--lqr-r", "lqr_r", type=click.FloatRange(min=0, min_open=True), default=None,
              help="LQR input weight R > 0 (default 1).")
@click.option("--gain-parameter", "gain_name", default="delta", show_default=True,
              metavar="NAME", help="Spec parameter scaling the damping term (1 as designed; "
                                   "--set NAME=0 gives the undamped law).")
@click.option("--force", is_flag=True, help="Replace NEW.yaml if it exists.")
@json_option
def design_damping(spec: str, output: str, poles: str | None, lqr_q: str | None,
                   lqr_r: float | None, gain_name: str, force: bool, as_json: bool) -> None:
    """Nonlinear-damping controller (report §2.3.3) for a plant in controllable canonical
    form with bounded disturbances inside its nonlinearities.

    The plant must read x' = A x + B[alpha(x, d) + beta(x, d)(u + u1)] + d4(d): one
    input entering one state equation, the others linear in the states, every state
    measured (an output equal to it), the disturbances d free signals with bounds, a
    step reference (or none) on the first output's state. With xi = x - x_r the law is

    \b
      u = -(alpha(x) + K xi)/beta(x) + v,
      v = -delta sgn(beta) sgn(xi' P B) phi(x),

    K from pole placement (--poles) or LQR (default Q = I, R = 1), P from
    (A - BK)' P + P (A - BK) + I = 0, and phi >= |Delta(x, d)| for every admissible d,
    built symbolically from the mismatch Delta and re-checked on dense samples. Then
    V = xi' P xi decreases along the loop wherever xi' Q xi > 2 xi' P d4.

    NEW.yaml is the input spec with this controller (a `map`), a parameter `delta` = 1,
    no expect: block, and a comment header with A, B, K, the poles, P, Delta and phi.
    Check it with `nlverify check NEW.yaml`, and the undamped law with
    `--set delta=0`. A plant outside the form is refused with the form expected (exit 2).

    \b
    Example:
      nlverify design damping specs/sec233-nonlinear-damping.yaml -o damped.yaml
      nlverify design damping plant.yaml -o damped.yaml --poles=-2,-3
      nlverify check damped.yaml --only montecarlo --set delta=0
    """
    from nlverify.app.design import design_damping_file
    from nlverify.design.gain import GainChoice, parse_poles, parse_weights

    if poles is not None and (lqr_q is not None or lqr_r is not None):
        raise UsageError("give --poles or the LQR weights (--lqr-q, --lqr-r), not both")
    choice = GainChoice(poles=parse_poles(poles)) if poles is not None else GainChoice(
        lqr_q=parse_weights(lqr_q) if lqr_q is not None else None,
        lqr_r=1.0 if lqr_r is None else lqr_r)
    written = design_damping_file(spec, output, choice, gain_name=gain_name, force=force)
    if as_json:
        render.print_json(written.to_json())
        return
    con = render.console()
    for line in written.header:
        con.print(escape(line), soft_wrap=True)
    con.print(f"written to {escape(written.output)}")


def _print_store_error(run: CheckRun) -> None:
    """After the verdicts: the store's failure (the run's verdicts were not stored)."""
    if run.store_error is not None:
        render.print_error(" ".join(f"{run.store_error} (the verdicts above were not "
                                    "stored)".split()))


def _print_run_end(con: Console, run: CheckRun) -> None:
    """What follows a run's tables: skipped checks, the override note, the verdict and
    where it was stored (or why it could not be)."""
    for name, reason in run.skipped:
        con.print(f"skipped {escape(name)}: {escape(reason)}")
    if run.note:
        con.print(f"note: {escape(run.note)}")
    stored = f"run {run.run_id} stored" if run.run_id else "not stored"
    con.print(f"verdict: {run.outcome.word} ({stored})")
    _print_store_error(run)


@cli.command()
@click.argument("campaign_file", metavar="FILE", type=click.Path(dir_okay=False))
@click.option("--workers", type=click.IntRange(1), default=None,
              help="Worker processes (default: the campaign's, else the CPU count).")
@click.option("--executor", type=click.Choice(["local", "dask", "serial"]), default=None,
              help="local: a process pool (default); dask: a Dask cluster (--scheduler, "
                   "else a LocalCluster of --workers processes); serial: this process.")
@click.option("--scheduler", metavar="ADDR", default=None,
              help="Dask scheduler address, e.g. tcp://10.0.0.5:8786 (with --executor dask).")
@click.option("--resume", metavar="RUN", default=None,
              help="Finish an interrupted campaign: run only its units not yet stored.")
@click.option("--junit", metavar="PATH", default=None, help="Write a JUnit XML report.")
@db_option
@json_option
def campaign(campaign_file: str, workers: int | None, executor: str | None,
             scheduler: str | None, resume: str | None, junit: str | None,
             db_path: str | None, as_json: bool) -> None:
    """Run a campaign: specs × scenario grids, in parallel, stored unit by unit.

    Exit codes: 0 every expectation held, 1 one did not, 2 bad campaign or arguments,
    130 interrupted (finished units are kept; finish with --resume).

    \b
    Example:
      nlverify campaign campaigns/report-catalog.yaml --workers 2 --junit junit.xml
      nlverify campaign campaigns/benchmark.yaml --executor dask --scheduler tcp://host:8786
    """
    from nlverify.app.campaign import run_campaign_file

    with render.campaign_progress(sys.stderr.isatty()) as progress:
        run = run_campaign_file(campaign_file, command=_command(), executor=executor,
                                workers=workers, scheduler=scheduler, resume=resume,
                                junit=junit, db=db_path, progress=progress)
    if as_json:
        render.print_json(run.to_json())
    else:
        con = render.console()
        con.print(render.campaign_table(run))
        limits = render.limits_table(run)
        if limits is not None:
            con.print(limits)
        counts = run.to_json()["summary"]
        con.print(f"{counts['passed']} of {counts['cases']} cases as expected, "
                  f"{counts['failed']} failed, {counts['error']} errors; {run.units_run} of "
                  f"{run.units} units run in {run.seconds:.1f} s (campaign {run.id}, "
                  f"{run.settings.executor} executor, {run.settings.workers} workers)")
    raise SystemExit(run.exit_code)


def main(argv: Sequence[str] | None = None) -> None:
    """Entry point: maps every error to its exit code in one place."""
    args = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in args or bool(os.environ.get("NLVERIFY_DEBUG"))
    as_json = "--json" in args
    try:
        cli.main(args=args, prog_name="nlverify", standalone_mode=False)
    except SystemExit as exc:
        raise SystemExit(exc.code) from None
    except click.exceptions.Abort:
        _report(NlverifyError("interrupted; nothing of this run was stored"), as_json,
                "Interrupted")
        raise SystemExit(int(Outcome.INTERRUPTED)) from None
    except click.ClickException as exc:
        # One line like every other error (click's own display is a usage block).
        message = exc.format_message()
        command = exc.ctx.command_path if isinstance(exc, click.UsageError) and exc.ctx else ""
        hint = f" (see '{command} --help')" if command else ""
        _report(UsageError(message + hint), as_json)
        raise SystemExit(int(Outcome.USER_ERROR)) from None
    except NlverifyError as exc:
        if debug:
            traceback.print_exc()
        _report(exc, as_json)
        raise SystemExit(exc.exit_code) from None
    except KeyboardInterrupt:
        _report(NlverifyError("interrupted; nothing of this run was stored"), as_json,
                "Interrupted")
        raise SystemExit(int(Outcome.INTERRUPTED)) from None
    except Exception as exc:  # noqa: BLE001 - the last line of defence: one line, exit 4
        if debug:
            traceback.print_exc()
        text = " ".join(f"internal error: {type(exc).__name__}: {exc}".split())
        _report(NlverifyError(f"{text} (rerun with --debug for the traceback)"), as_json,
                "InternalError")
        raise SystemExit(int(Outcome.RUNTIME_ERROR)) from None


def _report(exc: NlverifyError, as_json: bool, kind: str = "") -> None:
    """Print an error as one line on stderr, or as one JSON object under ``--json``."""
    if as_json:
        data = exc.to_json()
        if kind:
            data["error"] = kind
        render.print_json(data)
    else:
        render.print_error(" ".join(str(exc).split()))  # one line, whatever the message holds
