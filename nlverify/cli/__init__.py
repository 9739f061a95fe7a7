"""Command-line interface: each command parses its arguments, calls one library function
(nlverify.app) and hands the result to one view (nlverify.render).

The commands live in modules by what they do (:mod:`~nlverify.cli.checks`,
:mod:`~nlverify.cli.specs`, :mod:`~nlverify.cli.linear`, :mod:`~nlverify.cli.store`); their
shared options in :mod:`~nlverify.cli.options`. This module is the group and the entry point.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence

import click

from nlverify import __version__, render
from nlverify.cli import checks, linear, specs, store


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


def main(argv: Sequence[str] | None = None) -> None:
    """Entry point: every error ends here, reported as one line (or one JSON object) with
    its exit code by :func:`nlverify.render.base.report_failure`."""
    args = list(sys.argv[1:] if argv is None else argv)
    try:
        cli.main(args=args, prog_name="nlverify", standalone_mode=False)
    except SystemExit as exc:
        raise SystemExit(exc.code) from None
    except BaseException as exc:  # noqa: BLE001 - each as one line with its code (a solver's
        # panic is a BaseException too)
        debug = "--debug" in args or bool(os.environ.get("NLVERIFY_DEBUG"))
        raise SystemExit(render.base.report_failure(exc, as_json="--json" in args,
                                                    debug=debug)) from None


for _command in (*checks.COMMANDS, *specs.COMMANDS, *linear.COMMANDS, *store.COMMANDS):
    cli.add_command(_command)
