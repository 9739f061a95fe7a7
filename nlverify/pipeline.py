"""The `check` pipeline: spec file -> System -> checks -> one stored run."""

from __future__ import annotations

import dataclasses
import difflib
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from nlverify import __version__
from nlverify.errors import ModelError, UsageError
from nlverify.spec.load import LoadedSpec, load_spec_file, validate_part
from nlverify.verdicts import CheckResult, Expectation, Outcome, judge

if TYPE_CHECKING:  # the model and check modules import scipy and sympy (seconds): see prepare
    from nlverify.checks.registry import Check, Progress, RunContext
    from nlverify.model.system import System


@dataclasses.dataclass(frozen=True)
class PlannedCheck:
    """A check to run with its validated options."""

    check: Check
    options: Any


@dataclasses.dataclass(frozen=True)
class Prepared:
    """A validated spec, its built system and the checks it asks for."""

    loaded: LoadedSpec
    system: System
    plan: tuple[PlannedCheck, ...]


@dataclasses.dataclass(frozen=True)
class CheckRun:
    """The outcome of `nlverify check` on one spec."""

    prepared: Prepared
    results: list[CheckResult]
    outcome: Outcome
    expectations: list[Expectation]
    run_id: str | None
    skipped: tuple[str, ...] = ()  # requested checks that do not apply to this design

    def to_json(self) -> dict[str, Any]:
        loaded = self.prepared.loaded
        return {
            "run_id": self.run_id,
            "spec": {"name": loaded.spec.name, "hash": loaded.hash, "file": loaded.file},
            "verdict": self.outcome.word,
            "exit_code": int(self.outcome),
            "checks": [r.to_json() for r in self.results],
            "expectations": [e.to_json() for e in self.expectations],
            "skipped": list(self.skipped),
        }


def prepare(path: str, overrides: Mapping[str, float] | None = None,
            only: str | None = None, only_options: Mapping[str, Any] | None = None
            ) -> Prepared:
    """Load, validate and build a spec and plan its checks (no check is run).

    Raises
    ------
    SpecError, UsageError
        For anything wrong in the spec or the arguments.
    """
    loaded = load_spec_file(path)
    plan = tuple(plan_checks(loaded, only, only_options))
    # Imported only now, so that a spec refused by the loader is answered before the
    # numerical stack (scipy, sympy: about two seconds) is even imported.
    from nlverify.model.build import build_system

    try:
        system = build_system(loaded, overrides)
    except ModelError as exc:
        raise loaded.error(exc.message, tuple(exc.field.split(".")) if exc.field else ()
                           ) from None
    return Prepared(loaded, system, plan)


def _merged(base: Mapping[str, Any], override: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` with ``override`` on top, nested option blocks merged key by key.

    ``--bisect u2`` sets the channel of the spec's ``bisect:`` block and keeps its sign and
    tolerance.
    """
    out = dict(base)
    for key, value in override.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = _merged(out[key], value)
        else:
            out[key] = value
    return out


def plan_checks(loaded: LoadedSpec, only: str | None = None,
                only_options: Mapping[str, Any] | None = None) -> list[PlannedCheck]:
    """Resolve the spec's check names and options against the registry.

    ``only_options`` (with ``only``) override the spec's options of that check, as a
    command's own flags do (``nlverify incremental --radius ...``).
    """
    from nlverify.checks.registry import load_all

    registry = load_all()
    requested = loaded.spec.check_options()
    for name in requested:
        if name not in registry:
            close = difflib.get_close_matches(name, list(registry), n=1)
            raise loaded.error(f"unknown check '{name}' (available: {', '.join(registry)})",
                               ("checks", name) if isinstance(loaded.spec.checks, dict)
                               else ("checks", list(requested).index(name)),
                               hint=f"did you mean '{close[0]}'?" if close else "")
    for key in loaded.spec.expect:
        name = key.partition(":")[0]
        if name not in requested:
            raise loaded.error(f"expects a verdict of '{name}', which the spec does not run "
                               f"(checks: {', '.join(requested)})", ("expect", key))
    if only is not None:
        if only not in registry:
            raise UsageError(f"--only {only}: no such check (available: {', '.join(registry)})")
        requested = {only: _merged(requested.get(only, {}), only_options or {})}
    plan = []
    for name, raw in requested.items():
        check = registry[name]
        # Located like any spec error: FILE:LINE:COL: checks.NAME.option: message (hint).
        options = validate_part(loaded, check.Options, raw, ("checks", name))
        plan.append(PlannedCheck(check, options))
    return plan


def run_checks(prepared: Prepared, context: RunContext
               ) -> tuple[list[CheckResult], tuple[str, ...]]:
    """Run every planned check that applies; results in plan order, and the names of the
    checks that do not apply (e.g. incremental on a design with no nonlinear map)."""
    results: list[CheckResult] = []
    skipped: list[str] = []
    for planned in prepared.plan:
        if planned.check.applies(prepared.system):
            results.extend(planned.check.run(prepared.system, planned.options, context))
        else:
            skipped.append(planned.check.name)
    return results, tuple(skipped)


def check_spec(path: str, *, db_path: str, command: str, only: str | None = None,
               overrides: Mapping[str, float] | None = None, progress: Progress | None = None,
               store_results: bool = True, only_options: Mapping[str, Any] | None = None
               ) -> CheckRun:
    """Run a spec's checks and store the run in one transaction.

    Nothing is written unless every check has finished: a bad spec, an exception inside a
    check or an interrupt leave the database as it was.
    """
    prepared = prepare(path, overrides, only, only_options)
    from nlverify.store.db import RunRecord, Store, check_db_path, now

    if store_results:
        check_db_path(db_path)  # fail early on a bad --db, but write nothing yet
    started = now()
    base = dict(overrides or {})
    from nlverify.checks.registry import RunContext, no_progress
    from nlverify.model.build import build_system

    context = RunContext(seed=prepared.loaded.spec.seed, progress=progress or no_progress,
                         overrides=base,
                         rebuild=lambda extra: build_system(prepared.loaded, {**base, **extra}))
    results, skipped = run_checks(prepared, context)
    expect = {k: v for k, v in prepared.loaded.spec.expect.items()
              if only is None or k.partition(":")[0] == only}
    outcome, expectations = judge(results, expect)
    run_id = None
    if store_results:
        # The store is opened (and created) only now: an exception or an interrupt in a
        # check above leaves the database, or its absence, exactly as it was.
        loaded = prepared.loaded
        record = RunRecord(
            spec_hash=loaded.hash, spec_name=loaded.spec.name, spec_text=loaded.text,
            spec_path=loaded.file, command=command, tool_version=__version__,
            started=started, finished=now(), status=outcome.word,
            seed=loaded.spec.seed, exit_code=int(outcome),
            expectations=[e.to_json() for e in expectations])
        store = Store.open(db_path)
        try:
            run_id = store.write_run(record, results)
        finally:
            store.close()
    return CheckRun(prepared, results, outcome, expectations, run_id, skipped)
