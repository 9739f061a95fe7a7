"""Run a campaign's units on an executor; the calling process alone writes the store.

Executors: ``serial`` (this process), ``local`` (a pool of spawned worker processes) and
``dask`` (a ``distributed`` scheduler, or a LocalCluster of worker processes). Workers
only compute (:func:`compute`); every finished unit comes back here and is committed in
one transaction before the next is taken, so an interrupt or a kill loses at most the
units still running. Units are handed out longest first (:mod:`~nlverify.campaign.cost`),
a worker of this machine taking the next unit of the model it has just run when one is
left (:class:`Handout`), and units that run side by side share the cores, the units still
running taking those of idle workers (:mod:`~nlverify.campaign.threads`).
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import os
import queue
import time
from collections.abc import Callable, Generator, Mapping, Sequence
from typing import TYPE_CHECKING, Literal

from nlverify.campaign.cost import longest_first
from nlverify.campaign.plan import Case, PlannedUnit
from nlverify.campaign.stopping import worker_started
from nlverify.campaign.threads import (
    CoreShare,
    library_environment,
    running_share,
    unit_threads,
    use_threads,
    worker_environment,
)
from nlverify.store.campaigns import commit_unit, recorded_seconds
from nlverify.store.db import RunRecord, Store, now
from nlverify.verdicts import CheckResult, Expectation, Outcome, Verdict, judge

if TYPE_CHECKING:
    from nlverify.units import WorkUnit

ExecutorKind = Literal["serial", "local", "dask"]


@dataclasses.dataclass(frozen=True)
class UnitOutcome:
    """What a worker sends back: the unit's results or the error that stopped it."""

    key: str
    results: list[CheckResult]
    error: str | None
    started: str
    finished: str
    seconds: float
    skipped: str | None = None  # why the check does not apply to this design


@dataclasses.dataclass(frozen=True)
class ProgressState:
    """Where a campaign stands: units done (this session and before), failures, time."""

    done: int
    total: int
    failures: int
    elapsed: float  # seconds since this session started
    done_before: int = 0  # committed by an earlier session (--resume)

    @property
    def eta(self) -> float | None:
        """Seconds left at this session's rate; None before the first unit."""
        here = self.done - self.done_before
        return None if here <= 0 else self.elapsed / here * (self.total - self.done)


CampaignProgress = Callable[[ProgressState], None]


def no_progress(state: ProgressState) -> None:
    """The default progress callback: does nothing."""


def compute(unit: PlannedUnit, threads: int | None = None, share: str | None = None
            ) -> UnitOutcome:
    """Run one unit in a worker on ``threads`` compute threads (None: every core), or
    on the campaign's share of the cores as it changes (``share``, a
    :class:`~nlverify.campaign.threads.CoreShare`'s path); an exception becomes the
    unit's error, not a crash, and a check that does not apply to the design is skipped
    with the reason."""
    from nlverify.units import run_unit  # the model stack: imported in the worker

    use_threads(threads, share)
    started, clock = now(), time.perf_counter()
    results: list[CheckResult] = []
    error = skipped = None
    try:
        skipped = _not_applicable(unit.work)
        if skipped is None:
            results = run_unit(unit.work)
    except Exception as exc:  # noqa: BLE001 - reported per unit; the campaign goes on
        error = " ".join(f"{type(exc).__name__}: {exc}".split())
    return UnitOutcome(unit.key, results, error, started, now(), time.perf_counter() - clock,
                       skipped)


def _not_applicable(work: WorkUnit) -> str | None:
    # The System is built here (and cached in this process for run_unit), not when the
    # campaign is planned: planning stays fast, building is the workers' job.
    from nlverify.checks.registry import get_check
    from nlverify.units import built_system

    check = get_check(work.check)
    assert check is not None  # planned units name registered checks
    _, system = built_system(work.spec_text, work.spec_file, work.overrides)
    return check.accepts(system, check.Options.model_validate(dict(work.options)))


def execute(units: Sequence[PlannedUnit], kind: ExecutorKind, workers: int,
            scheduler: str | None = None) -> Generator[UnitOutcome, None, None]:
    """The units' outcomes in the order they finish (serial: in order); handed out in
    the order given, except that a worker of this machine that finishes a unit takes the
    next unit of the same model when one is left (:class:`Handout`), each on its share of
    the cores (:func:`unit_threads`, raised as workers run out of units).

    Closing the iterator (or an exception in the consumer) stops the executor: the pool
    is terminated, Dask futures cancelled and a LocalCluster shut down.
    """
    if not units:
        return
    running = min(workers, len(units))
    threads = unit_threads(kind, running, remote=scheduler is not None)
    if kind == "serial":
        for unit in units:
            yield compute(unit)
        return
    if scheduler is not None:
        yield from _remote(units, scheduler, threads)
        return
    share = CoreShare.create(threads) if threads is not None else None  # None: no temp dir
    try:
        if kind == "local":
            yield from _pool(units, running, threads, share)
        else:
            yield from _local_cluster(units, running, threads, share)
    finally:
        if share is not None:
            share.close()


class Handout:
    """Which unit a worker takes next: the longest left (the order given), unless a unit
    of the model it has just run is left; then that one, since the model is built and
    its kernels are loaded in that worker's process (a case's units then build its
    model once, not once in every worker)."""

    def __init__(self, units: Sequence[PlannedUnit]) -> None:
        self._left = list(units)

    def take(self, after: PlannedUnit | None = None) -> PlannedUnit | None:
        """The next unit for the worker that has just run ``after`` (None: a worker that
        has run none); None when every unit is handed out."""
        if not self._left:
            return None
        if after is not None:
            model = _model(after)
            for k, unit in enumerate(self._left):
                if _model(unit) == model:
                    return self._left.pop(k)
        return self._left.pop(0)


def _model(unit: PlannedUnit) -> tuple[str, tuple[tuple[str, object], ...]]:
    """What the unit's System is built from (:func:`nlverify.units.built_system`)."""
    return unit.work.spec_text, tuple(unit.work.overrides)


def _handed_out(units: Sequence[PlannedUnit], running: int,
                submit: Callable[[PlannedUnit], None], finished: Callable[[], UnitOutcome],
                share: CoreShare | None) -> Generator[UnitOutcome, None, None]:
    """The outcomes of ``running`` workers of this machine as they finish, each worker
    handed one unit at a time by :class:`Handout`, so that the one unit in flight is
    taken by the one worker left idle (the one that has just finished); the share of
    the cores is raised as workers run out of units."""
    handout = Handout(units)
    by_key = {u.key: u for u in units}
    for _ in range(running):
        first = handout.take()
        assert first is not None  # running <= len(units)
        submit(first)
    for done in range(1, len(units) + 1):
        outcome = finished()
        following = handout.take(by_key[outcome.key])
        if following is not None:
            submit(following)
        if share is not None:
            share.set(running_share(running, len(units) - done))
        yield outcome


def _pool(units: Sequence[PlannedUnit], running: int, threads: int | None,
          share: CoreShare | None) -> Generator[UnitOutcome, None, None]:
    # spawn, not fork: workers start clean (no copy of the parent's threads or state),
    # and with the environment as it is when they start.
    context = multiprocessing.get_context("spawn")
    with worker_environment(threads):
        pool = context.Pool(running, initializer=worker_started, initargs=(os.getpid(),))
    done: queue.SimpleQueue[UnitOutcome | BaseException] = queue.SimpleQueue()
    path = None if share is None else share.path

    def submit(unit: PlannedUnit) -> None:
        pool.apply_async(compute, (unit, threads, path), callback=done.put,
                         error_callback=done.put)

    def finished() -> UnitOutcome:
        outcome = done.get()
        if isinstance(outcome, BaseException):
            raise outcome  # compute reports a unit's own errors: this is the pool's
        return outcome

    with pool:
        yield from _handed_out(units, running, submit, finished, share)


def _local_cluster(units: Sequence[PlannedUnit], running: int, threads: int | None,
                   share: CoreShare | None) -> Generator[UnitOutcome, None, None]:
    import logging

    from distributed import Client, LocalCluster, as_completed

    cluster = LocalCluster(n_workers=running, threads_per_worker=1, processes=True,
                           dashboard_address=None, silence_logs=logging.ERROR,
                           env=library_environment(threads) if threads else None)
    client = Client(cluster)
    done = as_completed()
    futures = []
    path = None if share is None else share.path

    def submit(unit: PlannedUnit) -> None:
        futures.append(client.submit(compute, unit, threads, path, pure=False))
        done.add(futures[-1])

    try:
        yield from _handed_out(units, running, submit, lambda: next(done).result(), share)
    finally:
        client.cancel(futures)
        client.close()
        cluster.close()


def _remote(units: Sequence[PlannedUnit], scheduler: str, threads: int | None
            ) -> Generator[UnitOutcome, None, None]:
    from distributed import Client, as_completed

    client = Client(scheduler)
    # Every unit submitted at once, earliest first: the scheduler hands queued tasks out
    # by priority to however many workers it has, so the units start in the order given
    # (client.map's keys would not keep it).
    futures = [client.submit(compute, unit, threads, pure=False, priority=len(units) - i)
               for i, unit in enumerate(units)]
    try:
        for future in as_completed(futures):
            yield future.result()
    finally:
        client.cancel(futures)
        client.close()


def unit_outcome(results: list[CheckResult], expect: Mapping[str, Verdict], check: str
                 ) -> tuple[Outcome, list[Expectation]]:
    """A unit's outcome under the case's expectations of its check, and those
    expectations judged (stored with the unit's run, as ``check`` stores its own)."""
    mine = {k: v for k, v in expect.items() if k.partition(":")[0] == check}
    return judge(results, dict(mine))


def run_units(store: Store, campaign_id: str, units: Sequence[PlannedUnit],
              cases: Mapping[str, Case], *, kind: ExecutorKind,
              workers: int, scheduler: str | None, command: str, total: int,
              progress: CampaignProgress = no_progress) -> None:
    """Run ``units`` and commit each as it finishes (one transaction per unit).

    ``cases`` maps a case key to its case (whose expectations give the unit's run status
    and the failure count); ``total`` counts every unit of the campaign, done before or
    not.
    """
    by_key = {u.key: u for u in units}
    done_before = total - len(units)
    failures, done = 0, done_before
    clock = time.perf_counter()
    progress(ProgressState(done, total, failures, 0.0, done_before))
    order = longest_first(units, recorded_seconds(store, by_key))
    outcomes = execute(order, kind, workers, scheduler)
    try:
        for outcome in outcomes:
            unit = by_key[outcome.key]
            record = None
            if outcome.error is None and outcome.skipped is None:
                case = cases[unit.case_key]
                status, expectations = unit_outcome(outcome.results, case.expect,
                                                    unit.work.check)
                failures += status is not Outcome.PASSED
                record = _run_record(case, unit, outcome, status, expectations, command,
                                     campaign_id)
            else:
                failures += outcome.error is not None
            commit_unit(store, campaign_id, unit.key, record, outcome.results, outcome.error,
                        outcome.skipped, outcome.seconds)
            done += 1
            progress(ProgressState(done, total, failures, time.perf_counter() - clock,
                                   done_before))
    finally:
        outcomes.close()  # on an interrupt, stops the executor now (the generator's cleanup)


def _run_record(case: Case, unit: PlannedUnit, outcome: UnitOutcome, status: Outcome,
                expectations: list[Expectation], command: str, campaign_id: str
                ) -> RunRecord:
    work = unit.work
    return RunRecord.of(spec_hash=work.spec_hash, spec_name=case.spec_name,
                        spec_text=work.spec_text, spec_path=work.spec_file, command=command,
                        started=outcome.started, finished=outcome.finished, outcome=status,
                        seed=work.seed, results=outcome.results, expectations=expectations,
                        overrides=dict(work.overrides),
                        resolved={"checks": {work.check: dict(work.options)},
                                  "index_range": None if work.index_range is None
                                  else list(work.index_range)},
                        campaign_id=campaign_id)
