"""`nlverify check`: run a spec's checks, judge its expectations, store the run."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping, Sequence
from typing import Any

from nlverify.checks.registry import get_check
from nlverify.errors import StoreError, UsageError
from nlverify.pipeline import CheckRun, prepare, run_prepared, store_run
from nlverify.progress import Progress, no_progress
from nlverify.sim import background
from nlverify.spec.overrides import Value
from nlverify.verdicts import judge


def bisect_only(only: str | None, bisect: str | None
                ) -> tuple[str | None, dict[str, Any] | None]:
    """The check to run and its options for ``--only`` and ``--bisect CHANNEL``: bisecting
    runs the montecarlo check alone.

    Raises
    ------
    UsageError
        When ``--bisect`` goes with ``--only`` another check.
    """
    if bisect is None:
        return only, None
    if only not in (None, "montecarlo"):
        raise UsageError(f"--bisect runs the montecarlo check; it cannot go with --only "
                         f"{only}")
    return "montecarlo", {"bisect": {"channel": bisect}}


def parse_options(only: str | None, items: Sequence[str]) -> dict[str, Any]:
    """``--option NAME=VALUE`` items as options of the ``--only`` check: VALUE is read as
    JSON (``10``, ``0.25``, ``[1, 2]``, ``{"channel": "u2"}``), else taken as text
    (``rk4``); never evaluated.

    Raises
    ------
    UsageError
        For an item without ``=``, or ``--option`` without ``--only``.
    """
    if items and only is None:
        raise UsageError("--option sets an option of the --only check; give --only CHECK")
    out: dict[str, Any] = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or not name.strip().isidentifier() or not text.strip():
            raise UsageError(f"--option {item}: expected NAME=VALUE, e.g. --option samples=10")
        try:
            out[name.strip()] = json.loads(text, parse_constant=_not_finite)
        except ValueError:
            out[name.strip()] = text.strip()
    return out


def _not_finite(text: str) -> Any:
    raise UsageError(f"--option: {text} is not a finite number")


def check_spec(path: str, *, db_path: str, command: str, only: str | None = None,
               overrides: Sequence[tuple[str, Value]] = (), progress: Progress | None = None,
               store_results: bool = True, only_options: Mapping[str, Any] | None = None,
               seed: int | None = None, expect: bool = False) -> CheckRun:
    """Run a spec's checks and store the run in one transaction.

    ``seed`` replaces the spec's ``seed:`` (what a campaign's reproduce command gives: the
    unit's seed). When the overrides change the design, the spec's ``expect:`` verdicts
    (written for the spec as written) are judged only with ``expect``; otherwise the exit
    code follows the design verdict. Nothing is written unless every check has finished:
    a bad spec, an exception inside a check or an interrupt leave the database as it was.
    """
    # A first run ever: a child starts compiling the simulation kernel while this prepares
    # (not for one check that never simulates, as certify and lambda run)
    if only is None or getattr(get_check(only), "simulates", False):
        background.start_early()
    try:
        prepared = prepare(path, overrides, only, only_options)
        if seed is not None:
            spec = prepared.loaded.spec.model_copy(update={"seed": seed})
            prepared = dataclasses.replace(
                prepared, loaded=dataclasses.replace(prepared.loaded, spec=spec))
        from nlverify.store.db import check_db_path, now

        if store_results:
            check_db_path(db_path)  # fail early on a bad --db, but write nothing yet
        started = now()
        results = run_prepared(prepared, progress or no_progress)
    finally:
        background.stop_early()  # not handed over: the spec or --db was refused
    judged = expect or not prepared.changes_design
    expected = {k: v for k, v in prepared.loaded.spec.expect.items()
                if judged and (only is None or k.partition(":")[0] == only)}
    outcome, expectations = judge(results, expected)
    run_id, failed = None, None
    if store_results:
        # The store is opened (and created) only now: an exception or an interrupt in a
        # check above leaves the database, or its absence, exactly as it was.
        try:
            run_id = store_run(db_path, prepared, results, outcome, expectations,
                               command=command, started=started)
        except StoreError as exc:  # disk full, read-only: the verdicts are still shown
            failed = exc
    return CheckRun(prepared, results, outcome, expectations, run_id, failed, judged)

