"""A report page as plain data (sections of text, tables and plots) and its HTML.

Pages are rendered by jinja2 templates shipped in ``nlverify/report/templates`` with
autoescape on: every text of a spec (names, titles, summaries) is escaped; only the SVG
that matplotlib draws (:mod:`nlverify.report.plots`, and python-control's Bode/Nyquist
figure of :mod:`nlverify.app.linear_plot`) is inserted as markup. A Content-Security-Policy
forbids every script and every load from outside the file.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

from nlverify import __version__


@dataclasses.dataclass(frozen=True)
class Cell:
    """One table cell: its text, an optional link and a CSS class (e.g. a verdict)."""

    text: str
    href: str | None = None
    css: str | None = None


def cell(value: object, *, href: str | None = None, css: str | None = None) -> Cell:
    """A cell of any value: a Cell as it is, anything else as its text."""
    return value if isinstance(value, Cell) else Cell(str(value), href, css)


def verdict_cell(verdict: str, href: str | None = None) -> Cell:
    """A verdict word, coloured by its class (proved, falsified, ...)."""
    return Cell(verdict, href, f"verdict {verdict}")


def held_cell(text: str, held: bool | None, href: str | None = None) -> Cell:
    """A cell coloured by whether an expectation held (None: nothing was expected), not
    by the verdict it shows: a falsified design that was expected falsified is green."""
    state = {True: "held", False: "not-held", None: "unjudged"}[held]
    return Cell(text, href, f"verdict {state}")


def id_cell(text: str, href: str | None = None) -> Cell:
    """An identifier (run id, spec name, key): never broken across lines."""
    return Cell(text, href, "id")


@dataclasses.dataclass(frozen=True)
class Table:
    """A table: column headers and rows of cells."""

    columns: Sequence[str]
    rows: Sequence[Sequence[Cell]]
    caption: str = ""

    @classmethod
    def of(cls, columns: Sequence[str], rows: Sequence[Sequence[object]], caption: str = ""
           ) -> Table:
        return cls(list(columns), [[cell(v) for v in row] for row in rows], caption)


@dataclasses.dataclass(frozen=True)
class Plot:
    """An inline SVG (drawn by :mod:`nlverify.report.plots`) and its caption."""

    svg: str
    caption: str


@dataclasses.dataclass(frozen=True)
class Section:
    """A titled part of a page: paragraphs, then tables, then plots."""

    title: str
    paragraphs: Sequence[str] = ()
    tables: Sequence[Table] = ()
    plots: Sequence[Plot] = ()
    code: Sequence[str] = ()  # preformatted blocks (spec text, commands)
    collapsed: bool = False  # shown closed (<details>): reference, not the answer
    headline: bool = False  # its first paragraph is the page's answer, in bold


@dataclasses.dataclass(frozen=True)
class Page:
    """One self-contained HTML report."""

    title: str
    subtitle: str
    sections: Sequence[Section]
    generated: str


def render(page: Page) -> str:
    """The page as one HTML document (no external resource, no script)."""
    import jinja2
    from markupsafe import Markup

    env = jinja2.Environment(loader=jinja2.PackageLoader("nlverify.report", "templates"),
                             autoescape=True, undefined=jinja2.StrictUndefined)
    env.filters["svg"] = Markup  # the only markup not escaped: plots drawn by matplotlib
    return env.get_template("page.html").render(page=page, version=__version__)


__all__ = ["Cell", "Page", "Plot", "Section", "Table", "cell", "held_cell", "id_cell", "render",
           "verdict_cell"]
