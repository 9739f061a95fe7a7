"""The command about the linear parts of a loop: linear."""

from __future__ import annotations

import click

from nlverify import render
from nlverify.cli.options import json_option, set_option, spec_argument
from nlverify.spec.sets import parse_sets


@click.command()
@spec_argument
@set_option
@click.option("--plot", "plot", type=click.Path(dir_okay=False), metavar="OUT.svg",
              help="Write the Bode and Nyquist plots of L as an SVG.")
@click.option("--export", "export", type=click.Path(dir_okay=False), metavar="OUT.json",
              help="Write the linearization (plant, controller, loop, closed loop) as "
                   "python-control StateSpace data (docs/linear.md).")
@json_option
def linear(spec: str, sets: tuple[str, ...], plot: str | None, export: str | None,
           as_json: bool) -> None:
    """Linearize the loop at its nominal equilibrium and print python-control's margins
    (gain, phase, delay, disk), the sensitivity peak, the bandwidth and the step response.

    \b
    Example:
      nlverify linear specs/example1-nmp.yaml --plot loop.svg --export loop.json
    """
    from nlverify.app.linear import linear_analysis

    analysis = linear_analysis(spec, parse_sets(sets), plot, export)
    render.linear.show_linear(analysis, as_json)
    raise SystemExit(analysis.exit_code)


COMMANDS: tuple[click.Command, ...] = (linear,)
