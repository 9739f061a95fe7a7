"""The commands that check a design: check, incremental, certify, lambda, rank, campaign."""

from __future__ import annotations

import sys

import click

from nlverify import render
from nlverify.certify.registry import CERTIFICATE_NAMES
from nlverify.cli.options import (
    DB_HELP,
    POSITIVE,
    command_line,
    db_option,
    expect_option,
    json_option,
    no_store_option,
    set_option,
    spec_argument,
)
from nlverify.spec.sets import parse_sets


@click.command()
@spec_argument
@db_option
@json_option
@click.option("--only", metavar="CHECK", help="Run only this check.")
@set_option
@expect_option
@no_store_option
@click.option("--bisect", "bisect", metavar="CHANNEL",
              help="Run only the montecarlo check, adding the smallest falsifying constant "
                   "bias (or initial value) of CHANNEL, e.g. u2.")
@click.option("--option", "options", multiple=True, metavar="NAME=VALUE",
              help="An option of the --only check (repeatable; VALUE is JSON, else text), "
                   "e.g. --only montecarlo --option samples=10.")
@click.option("--seed", type=click.IntRange(0, 2**63 - 1),
              help="The random seed, in place of the spec's seed: (a campaign unit's).")
def check(spec: str, db_path: str, as_json: bool, only: str | None,
          sets: tuple[str, ...], no_store: bool, bisect: str | None,
          options: tuple[str, ...], seed: int | None, expect: bool) -> None:
    """Run a spec's checks, print the verdict table and store the run.

    The last line gives the design's verdict, the expectations' outcome and the exit code.
    Exit codes: 0 every check passed (or every `expect:` held), 1 a check failed or an
    expectation did not hold, 2 bad spec or arguments, 3 inconclusive (or nothing checked:
    every check skipped), 4 runtime failure. With --set changing the design, the exit code
    follows the design verdict unless --expect.

    \b
    Example:
      nlverify check specs/example11.yaml
      nlverify check specs/appendixA-model-follower.yaml --set theta_hat=2 --json
      nlverify check specs/example11.yaml --bisect u2
    """
    from nlverify.app.check import bisect_only, check_spec, parse_options
    from nlverify.spec.options import merge_options

    only, only_options = bisect_only(only, bisect)
    given = parse_options(only, options)
    if given:
        only_options = merge_options(only_options or {}, given)
    render.runs.run_command(as_json, lambda progress: check_spec(
        spec, db_path=db_path, command=command_line(), only=only, overrides=parse_sets(sets),
        store_results=not no_store, only_options=only_options, progress=progress,
        seed=seed, expect=expect), render.runs.show_check)


@click.command()
@spec_argument
@click.option("--map", "maps", multiple=True, metavar="NAME",
              help="Analyse only this map (M, M_inverse, F, C_P, controller, a spec "
                   "function; repeatable).")
@click.option("--radius", "radii", multiple=True, metavar="R", type=POSITIVE,
              help="Radius ‖u‖ <= R of the growth table (repeatable; default 1 ... 1e4).")
@click.option("--delta", "deltas", multiple=True, metavar="D", type=POSITIVE,
              help="Deviation ‖v‖ <= δ (repeatable; default 0.1, 1, 10).")
@set_option
@expect_option
@db_option
@json_option
@no_store_option
def incremental(spec: str, maps: tuple[str, ...], radii: tuple[float, ...],
                deltas: tuple[float, ...], sets: tuple[str, ...], expect: bool, db_path: str,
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
        command=command_line(), store_results=not no_store, progress=progress, expect=expect),
        render.runs.show_incremental)


@click.command()
@spec_argument
@click.option("--certificate", "certificates", multiple=True, metavar="NAME",
              type=click.Choice(CERTIFICATE_NAMES),
              help="Seek this certificate (repeatable; default: the spec's lyapunov "
                   "options, else those sought by default where they apply, "
                   "docs/certificates.md).")
@set_option
@expect_option
@db_option
@json_option
@no_store_option
def certify(spec: str, certificates: tuple[str, ...], sets: tuple[str, ...], expect: bool,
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
        command=command_line(), store_results=not no_store, progress=progress,
        expect=expect), render.runs.show_certify)


@click.command()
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

    # one line per spec off a terminal: each is a whole sweep, minutes long
    render.progress.shown(as_json, lambda progress: rank_specs(
        list(specs), db_path=db_path, command=command_line(), progress=progress),
        render.runs.show_ranking, lines=True)


@click.command("lambda")
@spec_argument
@set_option
@expect_option
@db_option
@json_option
@no_store_option
def lambda_(spec: str, sets: tuple[str, ...], expect: bool, db_path: str, as_json: bool,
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
        spec, db_path=db_path, command=command_line(), overrides=parse_sets(sets),
        store_results=not no_store, progress=progress, expect=expect), render.runs.show_lambda)


@click.command()
@click.argument("campaign_file", metavar="FILE", type=click.Path(dir_okay=False))
@click.option("--workers", type=click.IntRange(1),
              help="Worker processes (default: the campaign's, else the CPU count).")
@click.option("--executor", type=click.Choice(["local", "dask", "serial"]),
              help="local: a process pool (default); dask: a Dask cluster (--scheduler, "
                   "else a LocalCluster of --workers processes); serial: this process.")
@click.option("--scheduler", metavar="ADDR",
              help="Dask scheduler address, e.g. tcp://10.0.0.5:8786 (with --executor dask).")
@click.option("--resume", metavar="CAMPAIGN",
              help="Finish an interrupted campaign (its id, a unique id prefix, or its name "
                   "for the latest run of it): run only its units not yet stored.")
@click.option("--junit", metavar="PATH", help="Write a JUnit XML report.")
@click.option("--db", "db_path", metavar="PATH", help=DB_HELP)
@json_option
def campaign(campaign_file: str, workers: int | None, executor: str | None,
             scheduler: str | None, resume: str | None, junit: str | None,
             db_path: str | None, as_json: bool) -> None:
    """Run a campaign: specs × scenario grids, in parallel, stored unit by unit.

    Exit codes: 0 every expectation held, 1 one did not, 2 bad campaign or arguments
    (or --resume of a campaign that is running), 4 the database cannot be written, 130
    interrupted, 143 terminated by SIGTERM (finished units are kept; finish with the
    printed --resume command).

    \b
    Example:
      nlverify campaign campaigns/report-catalog.yaml --workers 2 --junit junit.xml
      nlverify campaign campaigns/benchmark.yaml --executor dask --scheduler tcp://host:8786
    """
    from nlverify.app.campaign import run_campaign_file

    with render.progress.campaign_progress(sys.stderr.isatty()) as progress:
        run = run_campaign_file(campaign_file, command=command_line(), executor=executor,
                                workers=workers, scheduler=scheduler, resume=resume,
                                junit=junit, db=db_path, progress=progress)
    render.campaign.show_campaign(run, as_json)
    raise SystemExit(run.exit_code)


COMMANDS: tuple[click.Command, ...] = (check, incremental, certify, rank, lambda_, campaign,)
