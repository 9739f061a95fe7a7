"""Command-line interface: each command parses its arguments, calls one library function
(nlverify.app) and hands the result to one view (nlverify.render)."""

from __future__ import annotations

import os
import shlex
import sys
from collections.abc import Sequence

import click

from nlverify import __version__, render
from nlverify.certify.registry import CERTIFICATE_NAMES
from nlverify.sim.registry import ENGINE_NAMES, engine_help, family_help
from nlverify.spec.overrides import parse_sets


def _command() -> str:
    return "nlverify " + " ".join(shlex.quote(a) for a in sys.argv[1:])


def _help_when_alone(ctx: click.Context) -> None:
    if ctx.invoked_subcommand is None:  # the group alone: its help, not an error
        click.echo(ctx.get_help())


def _db(ctx: click.Context, param: click.Parameter, value: str | None) -> str:
    from nlverify.store.db import default_db_path

    return value or default_db_path()


SET_HELP = ("Override the spec (repeatable): a parameter (theta_hat=1.5), rate_hz=50, "
            "method=zoh, r=0.5 (the reference step), u2.bound=0.4, or a dotted path.")
DB_HELP = "Results database (default: $NLVERIFY_DB or ./nlverify.db)."
db_option = click.option("--db", "db_path", metavar="PATH", callback=_db, help=DB_HELP)
json_option = click.option("--json", "as_json", is_flag=True,
                           help="Print one JSON object instead of tables.")
set_option = click.option("--set", "sets", multiple=True, metavar="NAME=VALUE", help=SET_HELP)
no_store_option = click.option("--no-store", is_flag=True,
                               help="Do not write the run to the database.")
spec_argument = click.argument("spec", type=click.Path(dir_okay=False))
POSITIVE = click.FloatRange(min=0, min_open=True)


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
    render.specs.show_validation(checked, as_json)
    raise SystemExit(checked.exit_code)


@cli.command()
@spec_argument
@db_option
@json_option
@click.option("--only", metavar="CHECK", help="Run only this check.")
@set_option
@no_store_option
@click.option("--bisect", "bisect", metavar="CHANNEL",
              help="Run only the montecarlo check, adding the smallest falsifying constant "
                   "bias (or initial value) of CHANNEL, e.g. u2.")
def check(spec: str, db_path: str, as_json: bool, only: str | None,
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
    from nlverify.app.check import bisect_only, check_spec

    only, only_options = bisect_only(only, bisect)
    render.runs.run_command(as_json, lambda progress: check_spec(
        spec, db_path=db_path, command=_command(), only=only, overrides=parse_sets(sets),
        store_results=not no_store, only_options=only_options, progress=progress),
        render.runs.show_check)


@cli.command()
@spec_argument
@click.option("--map", "maps", multiple=True, metavar="NAME",
              help="Analyse only this map (M, M_inverse, F, C_P, controller, a spec "
                   "function; repeatable).")
@click.option("--radius", "radii", multiple=True, metavar="R", type=POSITIVE,
              help="Radius ‖u‖ <= R of the growth table (repeatable; default 1 ... 1e4).")
@click.option("--delta", "deltas", multiple=True, metavar="D", type=POSITIVE,
              help="Deviation ‖v‖ <= δ (repeatable; default 0.1, 1, 10).")
@set_option
@db_option
@json_option
@no_store_option
def incremental(spec: str, maps: tuple[str, ...], radii: tuple[float, ...],
                deltas: tuple[float, ...], sets: tuple[str, ...], db_path: str,
                as_json: bool, no_store: bool) -> None:
    """Incremental stability of the design's maps: growth table ω(δ, R) and verdicts.

    Runs the `incremental` check (also part of `nlverify check`) and stores the run.

    \b
    Example:
      nlverify incremental specs/example11.yaml --map F --radius 1 --radius 10 --radius 100
    """
    from nlverify.app.incremental import incremental_spec

    render.runs.run_command(as_json, lambda progress: incremental_spec(
        spec, maps=maps, radii=radii, deltas=deltas, overrides=parse_sets(sets), db_path=db_path,
        command=_command(), store_results=not no_store, progress=progress),
        render.runs.show_incremental)


@cli.command()
@spec_argument
@click.option("--certificate", "certificates", multiple=True, metavar="NAME",
              type=click.Choice(CERTIFICATE_NAMES),
              help="Seek this certificate (repeatable; default: the spec's lyapunov "
                   "options, else the linearization and the ultimate bound).")
@set_option
@db_option
@json_option
@no_store_option
def certify(spec: str, certificates: tuple[str, ...], sets: tuple[str, ...],
            db_path: str, as_json: bool, no_store: bool) -> None:
    """Prove stability with Lyapunov, LMI and SOS certificates (the `lyapunov` check).

    Each certificate is re-verified in exact arithmetic before it is called proved;
    the run is stored as by `check`.

    \b
    Example:
      nlverify certify specs/example14.yaml
      nlverify certify specs/example2-observer-cubic.yaml --certificate region_of_attraction
    """
    from nlverify.app.certify import certify_spec

    render.runs.run_command(as_json, lambda progress: certify_spec(
        spec, certificates=certificates, overrides=parse_sets(sets), db_path=db_path,
        command=_command(), store_results=not no_store, progress=progress),
        render.runs.show_certify)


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

    render.specs.show_catalog(catalog(), SPECS_DIR, as_json)


@cli.command()
@click.argument("specs", nargs=-1, required=True, type=click.Path(dir_okay=False))
@db_option
@json_option
def rank(specs: tuple[str, ...], db_path: str, as_json: bool) -> None:
    """Rank designs by their montecarlo sweeps: the most robust first.

    Each spec's montecarlo check must sweep the same parameter (e.g. theta_hat); every
    run is stored as by `check`.

    \b
    Example:
      nlverify rank specs/appendixA-*.yaml
    """
    from nlverify.app.rank import rank_specs

    render.runs.show_ranking(rank_specs(list(specs), db_path=db_path, command=_command()),
                             as_json)


@cli.command()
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


@cli.command()
@spec_argument
@click.option("--disturbance", "disturbance", default="zero", show_default=True,
              metavar="FAMILY[:k=v,...]",
              help="Disturbance family inside the spec's bounds, with its options and "
                   f"their defaults: {family_help()}; every family takes scale=1 (e.g. "
                   "piecewise:hold=0.5,scale=0.8).")
@click.option("-n", "--trajectories", "n", type=click.IntRange(1, 50),
              help="Number of trajectories (default 1 for zero, else 3).")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the draws.")
@set_option
@click.option("--engine", type=click.Choice(ENGINE_NAMES), default="fast",
              show_default=True, help=engine_help())
@click.option("--horizon", type=POSITIVE, default=20.0, show_default=True, help="Final time.")
@click.option("--dt", "dt", type=POSITIVE,
              help="Plant step of the fixed-step engines (default 1e-3, or the sample "
                   "period / 10 for a sampled controller).")
@click.option("--plot", "plot", type=click.Path(dir_okay=False),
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
    from nlverify.app.simulate import check_plot, simulate_spec
    from nlverify.sim.disturbances import parse_family

    family, options = parse_family(disturbance)
    check_plot(plot)
    render.progress.shown(as_json, lambda progress: simulate_spec(
        spec, family, options, n=n, seed=seed, overrides=parse_sets(sets), engine=engine,
        horizon=horizon, dt=dt, plot=plot, progress=progress), render.simulate.show_simulation)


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
    from nlverify.app.bench import run_bench

    render.progress.shown(as_json, lambda progress: run_bench(
        n, reference_n, seed, progress, plain_n, rounds, scaling, horizons),
        render.simulate.show_bench)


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
    _help_when_alone(ctx)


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


@cli.command()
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


@cli.command("lambda")
@spec_argument
@set_option
@db_option
@json_option
@no_store_option
def lambda_(spec: str, sets: tuple[str, ...], db_path: str, as_json: bool,
            no_store: bool) -> None:
    """Solve a spec's λ program (lambda_program block) and re-simulate C(λ*).

    Prints λ*, the small-gain margin, each iteration's objective and solver status, the
    checkpoints and the predicted and measured tracking errors; stores the run.

    \b
    Example:
      nlverify lambda specs/sec241-lambda.yaml
    """
    from nlverify.app.lambda_program import lambda_spec

    render.runs.run_command(as_json, lambda progress: lambda_spec(
        spec, db_path=db_path, command=_command(), overrides=parse_sets(sets),
        store_results=not no_store, progress=progress), render.runs.show_lambda)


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
    from nlverify.app.schema import schema_of

    render.base.print_json(schema_of(what))


@cli.group(invoke_without_command=True)
@click.pass_context
def design(ctx: click.Context) -> None:
    """Design controllers from a spec's plant and write them into a new spec.

    \b
    Example:
      nlverify design damping specs/sec233-nonlinear-damping.yaml -o damped.yaml
    """
    _help_when_alone(ctx)


@design.command("damping")
@spec_argument
@click.option("-o", "--output", "output", required=True, metavar="NEW.yaml",
              type=click.Path(dir_okay=False), help="The spec to write (never the input).")
@click.option("--poles", metavar="P1,P2,...",
              help="Place the poles of A - BK here (n values, conjugate pairs as "
                   "-1+2j,-1-2j); write --poles=-1,-2.")
@click.option("--lqr-q", "lqr_q", metavar="Q1[,Q2,...]",
              help="LQR state weight: the diagonal of Q, or one value for that times I "
                   "(the default is LQR with Q = I, R = 1).")
@click.option("--lqr-r", "lqr_r", type=POSITIVE, help="LQR input weight R > 0 (default 1).")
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
    from nlverify.app.design import design_damping_file, gain_choice

    render.specs.show_design(design_damping_file(
        spec, output, gain_choice(poles, lqr_q, lqr_r), gain_name=gain_name, force=force),
        as_json)


@cli.command()
@click.argument("campaign_file", metavar="FILE", type=click.Path(dir_okay=False))
@click.option("--workers", type=click.IntRange(1),
              help="Worker processes (default: the campaign's, else the CPU count).")
@click.option("--executor", type=click.Choice(["local", "dask", "serial"]),
              help="local: a process pool (default); dask: a Dask cluster (--scheduler, "
                   "else a LocalCluster of --workers processes); serial: this process.")
@click.option("--scheduler", metavar="ADDR",
              help="Dask scheduler address, e.g. tcp://10.0.0.5:8786 (with --executor dask).")
@click.option("--resume", metavar="RUN",
              help="Finish an interrupted campaign: run only its units not yet stored.")
@click.option("--junit", metavar="PATH", help="Write a JUnit XML report.")
@click.option("--db", "db_path", metavar="PATH", help=DB_HELP)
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

    with render.progress.campaign_progress(sys.stderr.isatty()) as progress:
        run = run_campaign_file(campaign_file, command=_command(), executor=executor,
                                workers=workers, scheduler=scheduler, resume=resume,
                                junit=junit, db=db_path, progress=progress)
    render.campaign.show_campaign(run, as_json)
    raise SystemExit(run.exit_code)


def main(argv: Sequence[str] | None = None) -> None:
    """Entry point: every error ends here, reported as one line (or one JSON object) with
    its exit code by :func:`nlverify.render.base.report_failure`."""
    args = list(sys.argv[1:] if argv is None else argv)
    try:
        cli.main(args=args, prog_name="nlverify", standalone_mode=False)
    except SystemExit as exc:
        raise SystemExit(exc.code) from None
    except (Exception, KeyboardInterrupt) as exc:  # noqa: BLE001 - each as one line, its code
        debug = "--debug" in args or bool(os.environ.get("NLVERIFY_DEBUG"))
        raise SystemExit(render.base.report_failure(exc, as_json="--json" in args,
                                                    debug=debug)) from None
