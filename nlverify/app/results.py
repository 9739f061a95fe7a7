"""`nlverify results list | show | compare | schema`: what the store holds, read-only.

Every function opens the database read-only (an archived database on a read-only mount
can be inspected) and accepts run ids by unique prefix.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import difflib
import json
import math
import re
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from nlverify.errors import UsageError
from nlverify.store.db import Store, StoredRun
from nlverify.verdicts import CheckResult

VERDICTS = ("proved", "falsified", "no_counterexample", "inconclusive")


@contextmanager
def open_store(db_path: str) -> Iterator[Store]:
    """The store at ``db_path``, read-only; a missing file is a usage error (never created)."""
    if db_path != ":memory:" and not Path(db_path).is_file():
        raise UsageError(f"no results database at {db_path} (run `nlverify check` first, or "
                         "give --db PATH)")
    store = Store.open(db_path, readonly=True)
    try:
        yield store
    finally:
        store.close()


def find_run(store: Store, run_id: str, db_path: str) -> StoredRun:
    """The run whose id is ``run_id`` or starts with it.

    Raises
    ------
    UsageError
        When no run matches (or, from the store, when the prefix is ambiguous).
    """
    run = store.run(run_id)
    if run is None:
        raise UsageError(f"no run '{run_id}' in {db_path} (give a run id, or a unique prefix "
                         "of one; `nlverify results list` shows them)")
    return run


_RELATIVE = re.compile(r"^(\d+)\s*([dhw])$")


def parse_since(text: str, now: dt.datetime | None = None) -> str:
    """``--since``: an ISO date or time (UTC unless it says otherwise), or ``7d``, ``12h``,
    ``2w`` before now; returned as the ISO text the store's timestamps compare with.

    Example
    -------
    >>> parse_since("2026-01-31")
    '2026-01-31T00:00:00.000+00:00'
    >>> parse_since("2d", dt.datetime(2026, 3, 3, 12, tzinfo=dt.UTC))
    '2026-03-01T12:00:00.000+00:00'
    """
    relative = _RELATIVE.match(text.strip())
    if relative:
        count, unit = int(relative[1]), relative[2]
        delta = {"d": dt.timedelta(days=count), "h": dt.timedelta(hours=count),
                 "w": dt.timedelta(weeks=count)}[unit]
        moment = (now or dt.datetime.now(dt.UTC)) - delta
    else:
        try:
            moment = dt.datetime.fromisoformat(text.strip())
        except ValueError:
            raise UsageError(f"--since {text}: expected a date such as 2026-01-31, a time "
                             "such as 2026-01-31T14:00, or an age such as 7d, 12h, 2w"
                             ) from None
        if moment.tzinfo is None:
            moment = moment.replace(tzinfo=dt.UTC)
    return moment.astimezone(dt.UTC).isoformat(timespec="milliseconds")


def list_runs(db_path: str, *, spec: str | None = None, verdict: str | None = None,
              since: str | None = None, campaign: str | None = None,
              limit: int | None = None) -> list[StoredRun]:
    """The stored runs, newest first, filtered as ``nlverify results list`` is."""
    if verdict is not None and verdict not in VERDICTS:
        raise UsageError(f"--verdict {verdict}: expected one of {', '.join(VERDICTS)}")
    if limit is not None and limit < 1:
        raise UsageError(f"--limit {limit}: expected a positive number of runs")
    with open_store(db_path) as store:
        return store.runs(spec=spec, verdict=verdict,
                          since=None if since is None else parse_since(since),
                          campaign=campaign, limit=limit)


def run_json(run: StoredRun) -> dict[str, Any]:
    """A stored run as JSON (every field of :class:`StoredRun`)."""
    return dataclasses.asdict(run)
