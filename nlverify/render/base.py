"""The pieces every view uses: consoles, JSON, errors, cells and plain tables."""

from __future__ import annotations

import json
import os
import sys
import traceback
from collections.abc import Collection
from typing import Any

import click
from rich.console import Console, Group
from rich.markup import escape
from rich.table import Table
from rich.text import Text

from nlverify.errors import NlverifyError, Terminated, UsageError
from nlverify.verdicts import Outcome, Verdict

STYLE = {Verdict.PROVED: "green", Verdict.NO_COUNTEREXAMPLE: "green",
         Verdict.FALSIFIED: "red", Verdict.INCONCLUSIVE: "yellow"}

# Off a terminal (a CI log, a pipe) nothing needs to fit 80 columns: tables take the
# width their content needs, so names and file names are never cut or folded.
LOG_WIDTH = 1000

MISSING = "–"  # a value that is not there (NULL, NaN, no escape), in every table


def console(stderr: bool = False) -> Console:
    """The console of one output stream; off a terminal (and without ``$COLUMNS``) as
    wide as the content. Emoji codes off: "check:target:" in a summary is text, not an
    emoji code like ":loop:"."""
    con = Console(stderr=stderr, highlight=False, soft_wrap=False, emoji=False)
    if not con.is_terminal and not os.environ.get("COLUMNS"):
        con.width = LOG_WIDTH
    return con


def print_json(data: Any) -> None:
    """Print one JSON object (indented; what JSON cannot hold as its text)."""
    sys.stdout.write(json.dumps(data, indent=2, default=str) + "\n")


def rows_table(title: str, rows: list[dict[str, str]],
               numeric: Collection[str] | None = None) -> Group:
    """A plain table of string rows (the keys of the first row are the columns) under its
    title; the ``numeric`` columns right-aligned, text left (default: all but ``""`` and
    ``#`` right)."""
    table = Table()
    for column in (rows[0] if rows else {}):
        right = column not in ("", "#") if numeric is None else column in numeric
        table.add_column(escape(column), justify="right" if right else "left")
    for row in rows:
        table.add_row(*(escape(str(v)) for v in row.values()))
    # the title on its own line: as a table title it is padded to the table's width
    return Group(Text(title), table)


def plural(count: int, word: str) -> str:
    """``1 run``, ``2 runs``."""
    return f"{count} {word}{'s' if count != 1 else ''}"


def verdict_style(word: str) -> str:
    """The colour of a verdict or outcome word ("" for any other word)."""
    styles = {str(v): style for v, style in STYLE.items()}
    return styles.get(word) or {"passed": "green", "failed": "red",
                                "inconclusive": "yellow"}.get(word, "")


def cell_text(value: Any, digits: int = 6) -> str:
    """A value for a table cell: numbers to ``digits`` significant digits, None and NaN as
    ``–``, text as it is."""
    if value is None or (isinstance(value, float) and value != value):
        return MISSING
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return f"{value:.{digits}g}"
    return str(value)


def print_error(message: str) -> None:
    """``error: MESSAGE`` on stderr (the message escaped: it is text from the spec, and
    '[/x]' in a key would be markup)."""
    console(stderr=True).print(f"[red]error:[/] {escape(message)}", markup=True,
                               highlight=False, soft_wrap=True)


def report(exc: NlverifyError, as_json: bool, kind: str = "") -> None:
    """Print an error as one line on stderr, or as one JSON object under ``--json``."""
    if as_json:
        data = exc.to_json()
        if kind:
            data["error"] = kind
        print_json(data)
    else:
        print_error(" ".join(str(exc).split()))  # one line, whatever the message holds


def report_failure(exc: BaseException, *, as_json: bool, debug: bool) -> int:
    """Report what stopped a command (one line, or one JSON object) and give its exit code.

    Parameters
    ----------
    exc
        The exception: an interrupt, a click usage error, an :class:`NlverifyError` or
        anything else (an internal error, exit 4).
    as_json
        ``--json`` was given.
    debug
        Also print the traceback of an error of nlverify or an internal error.

    Returns
    -------
    int
        The exit code of the error.
    """
    if isinstance(exc, Terminated):  # SIGTERM before a command had anything to keep
        report(NlverifyError("terminated (SIGTERM); nothing of this run was stored"),
               as_json, "Interrupted")
        return Terminated.exit_code
    if isinstance(exc, click.exceptions.Abort | KeyboardInterrupt):
        report(NlverifyError("interrupted; nothing of this run was stored"), as_json,
               "Interrupted")
        return int(Outcome.INTERRUPTED)
    if isinstance(exc, click.ClickException):
        # One line like every other error (click's own display is a usage block).
        command = exc.ctx.command_path if isinstance(exc, click.UsageError) and exc.ctx else ""
        hint = f" (see '{command} --help')" if command else ""
        report(UsageError(exc.format_message() + hint), as_json)
        return int(Outcome.USER_ERROR)
    if debug:
        traceback.print_exception(exc)
    if isinstance(exc, NlverifyError):
        report(exc, as_json)
        return exc.exit_code
    text = " ".join(f"internal error: {type(exc).__name__}: {exc}".split())
    report(NlverifyError(f"{text} (rerun with --debug for the traceback)"), as_json,
           "InternalError")
    return int(Outcome.RUNTIME_ERROR)
