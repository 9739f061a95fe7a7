"""What the commands share: their options, the command line as typed, a group's help."""

from __future__ import annotations

import shlex
import sys

import click


def command_line() -> str:
    return "nlverify " + " ".join(shlex.quote(a) for a in sys.argv[1:])

def help_when_alone(ctx: click.Context) -> None:
    if ctx.invoked_subcommand is None:  # the group alone: its help, not an error
        click.echo(ctx.get_help())

def db_default(ctx: click.Context, param: click.Parameter, value: str | None) -> str:
    from nlverify.store.db import default_db_path

    return value or default_db_path()

SET_HELP = ("Override the spec (repeatable): a parameter (theta_hat=1.5), rate_hz=50, "
            "method=zoh, r=0.5 (the reference step), u2.bound=0.4, or a dotted path.")

DB_HELP = "Results database (default: $NLVERIFY_DB or ./nlverify.db)."

db_option = click.option("--db", "db_path", metavar="PATH", callback=db_default, help=DB_HELP)

json_option = click.option("--json", "as_json", is_flag=True,
                           help="Print one JSON object instead of tables.")

set_option = click.option("--set", "sets", multiple=True, metavar="NAME=VALUE", help=SET_HELP)

EXPECT_HELP = ("Judge the spec's expect: verdicts even when --set changes the design "
               "(by default a variant's exit code follows its design verdict, since the "
               "expectations were written for the spec as written).")

expect_option = click.option("--expect", is_flag=True, help=EXPECT_HELP)

no_store_option = click.option("--no-store", is_flag=True,
                               help="Do not write the run to the database.")

spec_argument = click.argument("spec", type=click.Path(dir_okay=False))

POSITIVE = click.FloatRange(min=0, min_open=True)
