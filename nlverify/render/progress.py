"""Progress on stderr: a transient bar on a terminal, plain lines in a CI log."""

from __future__ import annotations

import contextlib
import math
import sys
import time
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, TypeVar

from rich.markup import escape

from nlverify.render.base import console

if TYPE_CHECKING:
    from nlverify.campaign.run import ProgressState
    from nlverify.progress import Progress

T = TypeVar("T")


@contextlib.contextmanager
def progress_bar(enabled: bool, lines: bool = False) -> Iterator[Callable[[str, float], None]]:
    """A ``progress(message, fraction)`` callback drawing a transient bar on stderr.

    Disabled (a no-op callback) with ``--json`` or when stderr is not a terminal; there,
    with ``lines`` (a command of few long steps, such as `rank`), each message is a line.
    """
    if not enabled:
        con = console(stderr=True)
        yield ((lambda message, fraction: con.print(f"{escape(message)} "
                                                    f"({fraction:.0%} done)"))
               if lines else (lambda message, fraction: None))
        return
    from rich.progress import Progress

    with Progress(console=console(stderr=True), transient=True) as bar:
        task = bar.add_task("", total=1.0)

        def update(message: str, fraction: float) -> None:
            bar.update(task, completed=min(max(fraction, 0.0), 1.0), description=message)

        yield update


def shown(as_json: bool, start: Callable[[Progress], T], show: Callable[[T, bool], None],
          lines: bool = False) -> T:
    """Run ``start`` under a progress bar (on a terminal, not with ``--json``; off one,
    with ``lines``, a line per message), then ``show`` what it returned.

    Parameters
    ----------
    as_json
        ``--json`` was given: no bar, and ``show`` prints JSON.
    start
        The command's call, given the progress callback.
    show
        The command's view of the result.
    lines
        Off a terminal, print each progress message as a line on stderr.

    Returns
    -------
    T
        What ``start`` returned.
    """
    with progress_bar(not as_json and sys.stderr.isatty(), lines and not as_json) as progress:
        result = start(progress)
    show(result, as_json)
    return result


def _clock(seconds: float | None) -> str:
    if seconds is None:
        return "?"
    minutes, secs = divmod(int(round(seconds)), 60)
    return f"{minutes // 60}:{minutes % 60:02d}:{secs:02d}" if minutes >= 60 else \
        f"{minutes}:{secs:02d}"


def progress_line(state: ProgressState) -> str:
    """One plain progress line: units done, failures so far, elapsed time and ETA."""
    return (f"campaign: {state.done}/{state.total} units done, {state.failures} failing, "
            f"{_clock(state.elapsed)} elapsed, ETA {_clock(state.eta)}")


@contextlib.contextmanager
def campaign_progress(terminal: bool, interval: float = 5.0
                      ) -> Iterator[Callable[[ProgressState], None]]:
    """A campaign's progress: a rich bar on a terminal; otherwise (a CI log) a plain line
    on stderr at the start, then at most every ``interval`` seconds, and at the end."""
    if terminal:
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeRemainingColumn,
        )

        columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                   TextColumn("{task.fields[failures]} failing"), TimeRemainingColumn())
        with Progress(*columns, console=console(stderr=True), transient=True) as bar:
            task = bar.add_task("campaign", total=None, failures=0)

            def update(state: ProgressState) -> None:
                bar.update(task, total=state.total, completed=state.done,
                           failures=state.failures)

            yield update
        return
    last = [-math.inf]

    def line(state: ProgressState) -> None:
        moment = time.monotonic()
        if moment - last[0] >= interval or state.done == state.total:
            last[0] = moment
            sys.stderr.write(progress_line(state) + "\n")
            sys.stderr.flush()

    yield line
