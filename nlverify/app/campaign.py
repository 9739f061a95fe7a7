"""`nlverify campaign FILE`: plan, run on an executor, store unit by unit, judge, JUnit.

Everything in the campaign and its specs is validated before the store is opened, so a
bad campaign writes nothing. The campaign row and its planned units are written first;
each finished unit is then committed on its own, so a campaign killed part-way is
finished by ``--resume ID``, which runs exactly the units without a stored result.
"""

from __future__ import annotations

import dataclasses
import os
import shlex
import time
import uuid
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

from nlverify.campaign.judge import CaseOutcome, Limit, judge_case, limits, summary
from nlverify.campaign.model import LoadedCampaign, load_campaign_file
from nlverify.campaign.plan import Plan, plan_campaign
from nlverify.campaign.run import CampaignProgress, ExecutorKind, no_progress, run_units
from nlverify.campaign.stopping import sigterm_as_interrupt
from nlverify.errors import Interrupted, Terminated, UsageError
from nlverify.verdicts import Outcome

if TYPE_CHECKING:
    from nlverify.store.db import Store

@dataclasses.dataclass(frozen=True)
class Settings:
    """Where and how a campaign runs: the flags, else the campaign file, else defaults."""

    executor: ExecutorKind
    workers: int
    scheduler: str | None
    db: str
    junit: str | None

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class CampaignRun:
    """The outcome of a campaign: every case judged on its stored results."""

    id: str
    name: str
    file: str
    settings: Settings
    outcomes: tuple[CaseOutcome, ...]
    limits: tuple[Limit, ...]
    units: int
    units_run: int  # in this session (the rest were committed before: --resume)
    seconds: float

    @property
    def exit_code(self) -> int:
        passed = all(o.status == "passed" for o in self.outcomes)
        return int(Outcome.PASSED if passed else Outcome.FAILED)

    def to_json(self) -> dict[str, Any]:
        return {"campaign_id": self.id, "name": self.name, "file": self.file,
                "settings": self.settings.to_json(), "exit_code": self.exit_code,
                "summary": dict(summary(self.outcomes)), "units": self.units,
                "units_run": self.units_run, "seconds": self.seconds,
                "limits": [limit.to_json() for limit in self.limits],
                "cases": [o.to_json() for o in self.outcomes]}


def resolve_settings(loaded: LoadedCampaign, *, executor: str | None, workers: int | None,
                     scheduler: str | None, db: str | None, junit: str | None) -> Settings:
    """Flags over the campaign file's ``executor``, ``db`` and ``junit`` over defaults.

    Raises
    ------
    UsageError
        For a scheduler without the dask executor, or a JUnit path that cannot be written.
    """
    from nlverify.store.db import default_db_path

    given = loaded.campaign.executor
    kind = cast(ExecutorKind, executor or given.kind)
    address = scheduler or (given.scheduler if kind == "dask" else None)
    if address is not None and kind != "dask":
        raise UsageError(f"--scheduler {address}: a scheduler needs --executor dask")
    count = 1 if kind == "serial" else workers or given.workers or os.cpu_count() or 1
    junit_path = junit or loaded.campaign.junit
    if junit_path is not None:
        folder = Path(junit_path).resolve().parent
        if Path(junit_path).is_dir() or not os.access(folder, os.W_OK):
            raise UsageError(f"--junit {junit_path}: cannot write the file there (a folder, "
                             "or a folder that does not exist or is not writable)")
    return Settings(kind, count, address, db or loaded.campaign.db or default_db_path(),
                    junit_path)


def run_campaign_file(path: str, *, command: str, executor: str | None = None,
                      workers: int | None = None, scheduler: str | None = None,
                      resume: str | None = None, junit: str | None = None,
                      db: str | None = None, progress: CampaignProgress = no_progress
                      ) -> CampaignRun:
    """Run (or resume) a campaign and judge every case; SIGTERM is Ctrl-C throughout.

    Raises
    ------
    SpecError, UsageError
        For anything wrong in the campaign, its specs or the arguments (nothing written).
    Interrupted
        On Ctrl-C (exit 130) or SIGTERM (143), after marking the campaign interrupted;
        every finished unit is kept, and the message gives the command that finishes it.
    """
    with sigterm_as_interrupt():
        return _run_campaign_file(path, command=command, executor=executor, workers=workers,
                                  scheduler=scheduler, resume=resume, junit=junit, db=db,
                                  progress=progress)


def _run_campaign_file(path: str, *, command: str, executor: str | None,
                       workers: int | None, scheduler: str | None, resume: str | None,
                       junit: str | None, db: str | None, progress: CampaignProgress
                       ) -> CampaignRun:
    from nlverify.store.campaigns import (
        CampaignRecord,
        UnitRow,
        finish_campaign,
        resume_campaign,
        start_campaign,
        unit_rows,
    )
    from nlverify.store.db import Store, check_db_path, now
    from nlverify.store.lease import Heartbeat

    loaded = load_campaign_file(path)
    plan = plan_campaign(loaded)
    settings = resolve_settings(loaded, executor=executor, workers=workers,
                                scheduler=scheduler, db=db, junit=junit)
    check_db_path(settings.db)
    if resume is not None and not Path(settings.db).is_file():
        raise UsageError(f"--resume {resume}: no such campaign: there is no results "
                         f"database at {settings.db} (give the --db the campaign ran with)")
    clock = time.perf_counter()
    store = Store.open(settings.db)
    try:
        if resume is not None:
            campaign_id, started = _resumable(store, plan, resume)
            lease = resume_campaign(store, campaign_id, f"--resume {resume}")
        else:
            campaign_id, started = uuid.uuid4().hex[:12], now()
            lease = start_campaign(store, CampaignRecord(
                campaign_id, loaded.campaign.campaign, loaded.file, loaded.hash, loaded.text,
                loaded.campaign.seed, started, settings.to_json()),
                [UnitRow(u.key, u.case_key, case.id, u.work.check, u.position)
                 for case in plan.cases for u in case.units])
        try:
            with Heartbeat(settings.db, lease):
                done = {row.key for row in unit_rows(store, campaign_id) if row.done}
                todo = [u for u in plan.units if u.key not in done]
                run_units(store, campaign_id, todo, {c.key: c for c in plan.cases},
                          kind=settings.executor, workers=settings.workers,
                          scheduler=settings.scheduler, command=command,
                          total=len(plan.units), progress=progress)
                outcomes = _judge(store, plan, campaign_id)
        except KeyboardInterrupt as exc:
            sigterm = isinstance(exc, Terminated)
            code = Terminated.exit_code if sigterm else int(Outcome.INTERRUPTED)
            kept = sum(row.done for row in unit_rows(store, campaign_id))
            finish_campaign(store, lease, "interrupted", code)
            what = "terminated (SIGTERM)" if sigterm else "interrupted"
            raise Interrupted(f"{what}; {kept} of {len(plan.units)} units are stored: finish "
                              f"with {resume_command(path, settings.db, campaign_id)}",
                              exit_code=code) from None
        run = CampaignRun(campaign_id, loaded.campaign.campaign, loaded.file, settings,
                          outcomes, tuple(limits(outcomes)), len(plan.units), len(todo),
                          time.perf_counter() - clock)
        if settings.junit is not None:
            from nlverify.campaign.junit import junit_tree, write_junit

            write_junit(settings.junit, junit_tree(run.name, outcomes, db=settings.db,
                                                   started=started, seconds=run.seconds))
        finish_campaign(store, lease, "passed" if run.exit_code == 0 else "failed",
                        run.exit_code)
    finally:
        store.close()
    return run


def resume_command(path: str, db: str, campaign_id: str) -> str:
    """The command that finishes the campaign: only its units not yet stored."""
    return (f"nlverify campaign {shlex.quote(path)} --db {shlex.quote(db)} "
            f"--resume {campaign_id}")


def _resumable(store: Store, plan: Plan, resume: str) -> tuple[str, str]:
    """The id and start of the campaign to resume, refused if its plan differs."""
    from nlverify.store.campaigns import find_campaign, unit_rows

    row = find_campaign(store, resume, "--resume")
    if row["hash"] != plan.loaded.hash:
        raise UsageError(f"--resume {resume}: {plan.loaded.file} is not the campaign file "
                         f"that run started from ({row['file']}, changed since?); start a new "
                         "campaign without --resume")
    stored = {r.key for r in unit_rows(store, row["id"])}
    if stored != {u.key for u in plan.units}:
        raise UsageError(f"--resume {resume}: the specs of the campaign changed since it "
                         "started (its units differ); start a new campaign without --resume")
    return str(row["id"]), str(row["started"])


def _judge(store: Store, plan: Plan, campaign_id: str) -> tuple[CaseOutcome, ...]:
    from nlverify.store.campaigns import unit_rows

    rows = {row.key: row for row in unit_rows(store, campaign_id)}
    outcomes = []
    for case in plan.cases:
        mine = [rows[u.key] for u in case.units]
        runs = [(r.run_id, store.results(r.run_id)) for r in mine if r.run_id is not None]
        errors = [f"{r.check}: {r.error}" for r in mine if r.error is not None]
        skipped = [f"{r.check}: {r.skipped}" for r in mine if r.skipped is not None]
        outcomes.append(judge_case(case, runs, errors, skipped,
                                   sum(r.seconds or 0.0 for r in mine)))
    return tuple(outcomes)
