"""Specs on the terminal: `validate`, the catalog of `specs` and the spec `design` wrote."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from rich.markup import escape
from rich.table import Table

from nlverify.render.base import console, print_error, print_json

if TYPE_CHECKING:
    from nlverify.app.design import WrittenDesign
    from nlverify.app.validate import Validated


def show_validation(checked: Validated, as_json: bool) -> None:
    """`nlverify validate`: ``ok FILE (NAME)`` per valid file, the error of each other."""
    if as_json:
        print_json(checked.to_json())
        return
    for v in checked.files:
        if v.error is None:
            console().print(f"[green]ok[/] {escape(v.file)} ({v.name})")
        else:
            print_error(" ".join(str(v.error).split()))


def show_catalog(entries: list[dict[str, str]], folder: Path, as_json: bool) -> None:
    """`nlverify specs`: file, title and source of each shipped spec; the caption says
    where ``specs/`` is."""
    if as_json:
        print_json(entries)
        return
    table = Table(title="nlverify catalog", caption=f"specs/ is {escape(str(folder))}")
    for col in ("file", "title", "source"):
        table.add_column(col, overflow="fold")
    for e in entries:
        table.add_row(escape(e["file"]), escape(e["title"]), escape(e["source"]))
    console().print(table)


def show_design(written: WrittenDesign, as_json: bool) -> None:
    """`nlverify design`: the comment header of the spec written, and where it went."""
    if as_json:
        print_json(written.to_json())
        return
    con = console()
    for line in written.header:
        con.print(escape(line), soft_wrap=True)
    con.print(f"written to {escape(written.output)}")
