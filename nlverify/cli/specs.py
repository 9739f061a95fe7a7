"""The commands about specs and simulation: validate, specs, schema, simulate, bench, design."""

from __future__ import annotations

import click

from nlverify import render
from nlverify.cli.options import (
    POSITIVE,
    help_when_alone,
    json_option,
    set_option,
    spec_argument,
)
from nlverify.sim.registry import ENGINE_NAMES, engine_help, family_help
from nlverify.spec.sets import parse_sets


@click.command()
@click.argument("specs", nargs=-1, required=True, type=click.Path(dir_okay=False))
@json_option
def validate(specs: tuple[str, ...], as_json: bool) -> None:
    """Validate spec files (YAML, schema, expressions, model) without running checks.

    A spec found valid before, with the same content under the same nlverify and
    libraries, is answered without building its model again (a memo kept in
    $NLVERIFY_CACHE_DIR, else $XDG_CACHE_HOME/nlverify or ~/.cache/nlverify).

    \b
    Example:
      nlverify validate specs/*.yaml
    """
    from nlverify.app.validate import validate_specs

    checked = validate_specs(specs)
    render.specs.show_validation(checked, as_json)
    raise SystemExit(checked.exit_code)


@click.command()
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


@click.command()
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


@click.command()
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
@click.option("--campaign", "campaign", metavar="FILE",
              type=click.Path(exists=True, dir_okay=False),
              help="Instead: time this campaign file serial, on a process pool and on a "
                   "Dask LocalCluster (--rounds rounds, interleaved).")
@click.option("--workers", type=click.IntRange(2), default=2, show_default=True,
              help="With --campaign: workers of the pool and of the LocalCluster.")
@json_option
def bench(n: int, reference_n: int, plain_n: int, rounds: int, scaling: bool, horizons: bool,
          seed: int, campaign: str | None, workers: int, as_json: bool) -> None:
    """Benchmark the fast engine on the Appendix A campaign against plain solve_ivp, a
    hand-written numba kernel and the reference engine, in one process.

    θ̂ ~ U[1, 3] per trajectory, 20 s, 400 Hz RK4 controller, 10 plant substeps.

    \b
    Example:
      nlverify bench --n 2000 --scaling --horizons
      nlverify bench --campaign campaigns/benchmark.yaml --workers 2 --rounds 1
    """
    if campaign is not None:
        from nlverify.app.bench_campaign import run_campaign_bench

        render.progress.shown(as_json, lambda progress: run_campaign_bench(
            campaign, workers, rounds, progress), render.simulate.show_campaign_bench)
        return
    from nlverify.app.bench import run_bench

    render.progress.shown(as_json, lambda progress: run_bench(
        n, reference_n, seed, progress, plain_n, rounds, scaling, horizons),
        render.simulate.show_bench)


@click.command()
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


@click.group(invoke_without_command=True)
@click.pass_context
def design(ctx: click.Context) -> None:
    """Design controllers from a spec's plant and write them into a new spec.

    \b
    Example:
      nlverify design damping specs/sec233-nonlinear-damping.yaml -o damped.yaml
    """
    help_when_alone(ctx)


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


COMMANDS: tuple[click.Command, ...] = (validate, specs, simulate, bench, schema, design,)
