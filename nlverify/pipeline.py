"""Spec file -> System -> planned checks -> work units -> one stored run.

The commands of :mod:`nlverify.app` are built from these steps: :func:`prepare` (load,
override, build, plan and vet every check before any runs), :func:`units_of` (the plan as
work units), :func:`run_prepared` (the units run in this process) and :func:`store_run`.
"""

from __future__ import annotations

import dataclasses
import difflib
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

from nlverify.errors import NlverifyError, UsageError
from nlverify.progress import Progress, no_progress
from nlverify.spec.load import LoadedSpec, load_spec_file, validate_part
from nlverify.spec.options import merge_options
from nlverify.spec.overrides import Value
from nlverify.verdicts import (
    CheckResult,
    Expectation,
    Outcome,
    deciding_checks,
    design_verdict,
)

if TYPE_CHECKING:  # the model and check modules import scipy and sympy (seconds): see prepare
    from nlverify.checks.registry import Check
    from nlverify.model.system import System
    from nlverify.units import WorkUnit

NOT_JUDGED_NOTE = ("--set changes the design: its expect: verdicts were written for the spec "
                   "as written and are not judged; the exit code follows the design verdict "
                   "(--expect judges them)")
JUDGED_NOTE = ("--set changes the design and --expect judges the expect: verdicts written "
               "for the spec as written")
# What a spec says about the design (the loop and what it must withstand), as opposed to how
# it is checked (checks, expect, seed) and what it is called.
DESIGN_FIELDS = ("parameters", "plant", "controller", "disturbances", "reference",
                 "lambda_program")


@dataclasses.dataclass(frozen=True)
class PlannedCheck:
    """A check to run with its validated options."""

    check: Check
    options: Any

    @property
    def resolved(self) -> dict[str, Any]:
        """The options with every default filled in (JSON data)."""
        return dict(self.options.model_dump(mode="json"))


@dataclasses.dataclass(frozen=True)
class Prepared:
    """A validated spec with its overrides, its built system, the checks to run and the
    ones that do not apply (with the reason)."""

    loaded: LoadedSpec  # as written: its text and hash are what the run stores
    overrides: tuple[tuple[str, Value], ...]
    system: System
    plan: tuple[PlannedCheck, ...]
    skipped: tuple[tuple[str, str], ...] = ()  # (check, why it does not apply)
    changes_design: bool = False  # the overrides change the design, not only its checking

    @property
    def resolved(self) -> dict[str, Any]:
        """The checks and options as resolved, for the stored run."""
        return {"checks": {p.check.name: p.resolved for p in self.plan}}


@dataclasses.dataclass(frozen=True)
class CheckRun:
    """The outcome of `nlverify check` on one spec."""

    prepared: Prepared
    results: list[CheckResult]
    outcome: Outcome
    expectations: list[Expectation]
    run_id: str | None
    store_error: NlverifyError | None = None  # the run could not be written (exit 4)
    expectations_judged: bool = True  # False: a variant's exit follows the design verdict

    @property
    def skipped(self) -> tuple[tuple[str, str], ...]:
        return self.prepared.skipped

    @property
    def design_verdict(self) -> str:
        return str(design_verdict(self.results))

    @property
    def note(self) -> str | None:
        if not (self.prepared.changes_design and self.prepared.loaded.spec.expect):
            return None
        return JUDGED_NOTE if self.expectations_judged else NOT_JUDGED_NOTE

    @property
    def headline(self) -> str:
        """The run's last line: the design's verdict, the expectations' outcome and the
        exit code, distinctly (``design: falsified (montecarlo); expectations: 4/4 held →
        exit 0``)."""
        checks = deciding_checks(self.results)
        design = (f"design: {self.design_verdict} ({', '.join(checks)})" if checks else
                  "design: nothing checked (no check produced a verdict)")
        if not self.expectations_judged:
            expected = "expectations: not judged (--set changed the design)"
        elif self.expectations:
            held = sum(e.met for e in self.expectations)
            expected = f"expectations: {held}/{len(self.expectations)} held"
        else:
            expected = "no expectations"
        return f"{design}; {expected} → exit {self.exit_code} ({self.outcome.word})"

    def to_json(self, *, evidence: bool = False) -> dict[str, Any]:
        loaded = self.prepared.loaded
        return {
            "run_id": self.run_id,
            "spec": {"name": loaded.spec.name, "hash": loaded.hash, "file": loaded.file},
            "overrides": dict(self.prepared.overrides),
            "verdict": self.outcome.word,
            "design_verdict": self.design_verdict,
            "design_checks": deciding_checks(self.results),
            "expectations_judged": self.expectations_judged,
            "headline": self.headline,
            "exit_code": self.exit_code,
            "checks": [r.to_json(evidence=evidence) for r in self.results],
            "expectations": [e.to_json() for e in self.expectations],
            "skipped": [{"check": c, "reason": why} for c, why in self.skipped],
            "note": self.note,
            "store_error": None if self.store_error is None else self.store_error.to_json(),
        }

    @property
    def exit_code(self) -> int:
        """The command's exit code: the outcome's, or the store error's when the run could
        not be written."""
        return self.store_error.exit_code if self.store_error else int(self.outcome)


def prepare(path: str, overrides: Sequence[tuple[str, Value]] = (),
            only: str | None = None, only_options: Mapping[str, Any] | None = None
            ) -> Prepared:
    """Load, override, validate and build a spec, plan its checks and ask each whether it
    applies (no check is run).

    Raises
    ------
    SpecError, UsageError
        For anything wrong in the spec, the overrides or the arguments.
    """
    return prepare_loaded(load_spec_file(path), overrides, only, only_options)


def prepare_loaded(loaded: LoadedSpec, overrides: Sequence[tuple[str, Value]] = (),
                   only: str | None = None, only_options: Mapping[str, Any] | None = None
                   ) -> Prepared:
    """:func:`prepare` of a spec already loaded."""
    # Imported only now, so that a spec refused by the loader is answered before the
    # numerical stack (scipy, sympy: about two seconds) is even imported.
    from nlverify.spec.overrides import apply_overrides

    applied = apply_overrides(loaded, overrides)
    written = {**loaded.spec.plant.parameters, **loaded.spec.parameters}
    changes_design = any(written.get(n) != v for n, v in applied.parameters.items()) or any(
        getattr(loaded.spec, f) != getattr(applied.loaded.spec, f) for f in DESIGN_FIELDS)
    plan = plan_checks(applied.loaded, only, only_options)
    from nlverify.units import built_system

    _, system = built_system(loaded.text, loaded.file, tuple(overrides))
    runnable, skipped = [], []
    for planned in plan:
        reason = planned.check.accepts(system, planned.options)
        if reason is None:
            runnable.append(planned)
        else:
            skipped.append((planned.check.name, reason))
    return Prepared(loaded, tuple(overrides), system, tuple(runnable), tuple(skipped),
                    changes_design)


def plan_checks(loaded: LoadedSpec, only: str | None = None,
                only_options: Mapping[str, Any] | None = None) -> list[PlannedCheck]:
    """Resolve the spec's check names and options against the registry.

    ``only_options`` (with ``only``) override the spec's options of that check, as a
    command's own flags do (``nlverify incremental --radius ...``).
    """
    from nlverify.checks.registry import check_names, get_check

    registry = check_names()  # only the checks planned are imported, below
    requested = loaded.spec.check_options()
    for name in requested:
        if name not in registry:
            close = difflib.get_close_matches(name, registry, n=1)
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
        requested = {only: merge_options(requested.get(only, {}), only_options or {})}
    plan = []
    for name, raw in requested.items():
        check = get_check(name)
        assert check is not None  # every name in check_names() registers its check
        # Located like any spec error: FILE:LINE:COL: checks.NAME.option: message (hint).
        options = validate_part(loaded, check.Options, raw, ("checks", name))
        plan.append(PlannedCheck(check, options))
    return plan


def units_of(prepared: Prepared) -> list[WorkUnit]:
    """The planned checks as work units, in plan order."""
    from nlverify.units import WorkUnit

    loaded = prepared.loaded
    return [WorkUnit(loaded.text, loaded.hash, loaded.file, prepared.overrides,
                     p.check.name, p.resolved, loaded.spec.seed) for p in prepared.plan]


def run_prepared(prepared: Prepared, progress: Progress = no_progress) -> list[CheckResult]:
    """Run every planned check as a work unit in this process; results in plan order."""
    from nlverify.units import run_unit

    units = units_of(prepared)
    _compile_ahead(units)
    results: list[CheckResult] = []
    for k, unit in enumerate(units):
        def scaled(message: str, fraction: float, k: int = k) -> None:
            progress(message, (k + fraction) / len(units))

        results.extend(run_unit(unit, scaled))
    return results


def _compile_ahead(units: list[WorkUnit]) -> None:
    """Start compiling the simulation kernel of the first check that simulates in a
    second process, when other checks run before it or a child started early waits for
    the model (:mod:`nlverify.sim.background`); that child is stopped if none simulates."""
    from nlverify.checks.registry import get_check
    from nlverify.sim import background

    first = next((k for k, unit in enumerate(units)
                  if getattr(get_check(unit.check), "simulates", False)), None)
    if first is None:
        background.stop_early()
    elif first > 0 or background.started_early():
        from nlverify.units import built_system

        unit = units[first]
        background.start(built_system(unit.spec_text, unit.spec_file, unit.overrides)[1])


def store_run(db_path: str, prepared: Prepared, results: list[CheckResult],
              outcome: Outcome, expectations: list[Expectation], *, command: str,
              started: str, campaign_id: str | None = None) -> str:
    """Write one run with its results in one transaction; its id."""
    from nlverify.store.db import RunRecord, Store, now

    loaded = prepared.loaded
    record = RunRecord.of(
        spec_hash=loaded.hash, spec_name=loaded.spec.name, spec_text=loaded.text,
        spec_path=loaded.file, command=command, started=started, finished=now(),
        outcome=outcome, seed=loaded.spec.seed, results=results, expectations=expectations,
        overrides=dict(prepared.overrides), resolved=prepared.resolved, campaign_id=campaign_id)
    store = Store.open(db_path)
    try:
        return store.write_run(record, results)
    finally:
        store.close()
