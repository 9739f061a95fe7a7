"""`nlverify results list | show | compare | schema`: what the store holds, read-only.

Every function opens the database read-only (an archived database on a read-only mount
can be inspected) and accepts run ids by unique prefix.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import difflib
import math
import re
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any

import numpy as np

from nlverify.errors import UsageError
from nlverify.evidence import EVIDENCE_KINDS, CaseEvidence, jsonable
from nlverify.store.db import Store, StoredCase, StoredRun
from nlverify.store.queries import EXAMPLES, TABLES
from nlverify.verdicts import CheckResult

if TYPE_CHECKING:
    from nlverify.model.system import System

VERDICTS = ("proved", "falsified", "no_counterexample", "inconclusive")


@contextmanager
def open_store(db_path: str) -> Iterator[Store]:
    """The store at ``db_path``, read-only; a missing file is a usage error (never created)."""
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
    """The stored runs, newest first, filtered as ``nlverify results list`` is
    (``campaign``: an id, a unique id prefix, or a name for the latest run of it)."""
    if verdict is not None and verdict not in VERDICTS:
        raise UsageError(f"--verdict {verdict}: expected one of {', '.join(VERDICTS)}")
    if limit is not None and limit < 1:
        raise UsageError(f"--limit {limit}: expected a positive number of runs")
    from nlverify.store.campaigns import campaign_id_of

    with open_store(db_path) as store:
        campaign_id = None if campaign is None else \
            campaign_id_of(store, campaign, "--campaign")
        return store.runs(spec=spec, verdict=verdict,
                          since=None if since is None else parse_since(since),
                          campaign=campaign_id, limit=limit)


def run_json(run: StoredRun) -> dict[str, Any]:
    """A stored run as JSON (every field of :class:`StoredRun`)."""
    return dataclasses.asdict(run)


@dataclasses.dataclass(frozen=True)
class Counterexample:
    """A stored case in words: where it came from, the disturbance on each channel, the
    initial values it set, what it did, and the command that replays it."""

    number: int  # the number `nlverify replay RUN --case K` takes
    target: str
    stage: str
    family: str
    index: int
    kind: str
    reason: str
    channels: dict[str, str]  # channel -> the signal in words
    initial: dict[str, float]  # generated-disturbance states -> their initial value
    metrics: dict[str, Any]
    replay: str

    def to_json(self) -> dict[str, Any]:
        return jsonable(dataclasses.asdict(self))


@dataclasses.dataclass(frozen=True)
class RunDetail:
    """Everything `nlverify results show` prints about one run."""

    run: StoredRun
    results: list[CheckResult]
    spec_text: str | None
    counterexamples: list[Counterexample]

    def to_json(self) -> dict[str, Any]:
        return {"run": self.run.to_json(), "results": [r.to_json() for r in self.results],
                "counterexamples": [c.to_json() for c in self.counterexamples],
                "spec_text": self.spec_text}


def _signal(values: np.ndarray, family: str) -> str:
    """One channel's signal over the horizon in words: a constant, or its range."""
    lo, hi = float(np.min(values)), float(np.max(values))
    if hi - lo <= 1e-12 * max(1.0, abs(hi)):
        return "0" if hi == 0 else f"constant {hi + 0.0:.6g}"
    return f"{family}, between {lo:.4g} and {hi:.4g}"


def describe_case(stored: StoredCase, system: System, horizon: float, run_id: str
                  ) -> Counterexample:
    """A stored case of ``system`` (the run's spec with the case's overrides) in words."""
    from nlverify.falsify.cases import from_records

    case = stored.case
    loop = system.loop
    batch = from_records([case.record()], len(loop.w))
    times = np.linspace(0.0, horizon, 401)
    w = np.array([batch.evaluate(float(t))[0] for t in times]).reshape(len(times), -1)
    channels = {name: _signal(w[:, i], case.family) for i, name in enumerate(loop.w_names)}
    initial = {loop.states[i].name: float(case.x0[i]) for i in loop.generated_states}
    return Counterexample(stored.number, stored.target, case.stage, case.family, case.index,
                          case.kind, case.reason, channels, initial, case.metrics.stored(),
                          f"nlverify replay {run_id} --case {stored.number}")


def show_run(db_path: str, run_id: str) -> RunDetail:
    """A run with its results, its spec text and its counterexamples described."""
    from nlverify.app.stored import stored_system

    with open_store(db_path) as store:
        run = find_run(store, run_id, db_path)
        results = store.results(run.id)
        text = store.spec_text(run.spec_hash)
        stored = store.stored_cases(run.id, "montecarlo")
    described = []
    for item in stored:
        evidence = item.result.evidence
        if text is None or not isinstance(evidence, CaseEvidence):
            continue
        options, system = stored_system(run, text, evidence)
        horizon = item.case.horizon or options.horizon
        described.append(describe_case(item, system, horizon, run.id))
    return RunDetail(run, results, text, described)


@dataclasses.dataclass(frozen=True)
class Change:
    """One thing that differs between two runs: its name, before and after."""

    what: str
    before: Any
    after: Any

    def to_json(self) -> dict[str, Any]:
        return jsonable({"what": self.what, "before": self.before, "after": self.after})


@dataclasses.dataclass(frozen=True)
class Comparison:
    """`nlverify results compare A B`: what changed from run A to run B."""

    a: StoredRun
    b: StoredRun
    verdicts: list[Change]  # check:target -> verdict (None: no such result)
    metrics: list[Change]  # check:target metric -> value
    overrides: list[Change]
    options: list[Change]  # resolved options, by dotted path
    spec_diff: list[str]  # unified diff of the spec texts (empty: same spec text)

    def to_json(self) -> dict[str, Any]:
        return {"a": self.a.to_json(), "b": self.b.to_json(),
                "verdicts": [c.to_json() for c in self.verdicts],
                "metrics": [dict(c.to_json(), delta=_delta(c)) for c in self.metrics],
                "overrides": [c.to_json() for c in self.overrides],
                "options": [c.to_json() for c in self.options],
                "spec_diff": self.spec_diff}


def _delta(change: Change) -> float | None:
    """after - before, for two finite numbers."""
    a, b = change.before, change.after
    if isinstance(a, int | float) and isinstance(b, int | float) and \
            math.isfinite(a) and math.isfinite(b):
        return float(b - a)
    return None


def _flat(data: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in data.items():
        path = f"{prefix}{key}"
        if isinstance(value, Mapping) and value:
            out.update(_flat(value, path + "."))
        else:
            out[path] = value
    return out


def _changes(a: Mapping[str, Any], b: Mapping[str, Any]) -> list[Change]:
    def same(x: Any, y: Any) -> bool:
        both_nan = isinstance(x, float) and isinstance(y, float) and x != x and y != y
        return both_nan or x == y

    return [Change(k, a.get(k), b.get(k)) for k in sorted(set(a) | set(b), key=str)
            if not same(a.get(k), b.get(k))]


def compare_runs(db_path: str, run_a: str, run_b: str) -> Comparison:
    """Verdict changes, metric changes, parameter and option differences and the diff of
    the spec texts between two stored runs."""
    with open_store(db_path) as store:
        a, b = find_run(store, run_a, db_path), find_run(store, run_b, db_path)
        results = {run.id: {f"{r.check}:{r.target}": r for r in store.results(run.id)}
                   for run in (a, b)}
        texts = [store.spec_text(run.spec_hash) or "" for run in (a, b)]
    ra, rb = results[a.id], results[b.id]  # the same run twice: no change
    verdicts = _changes({k: str(r.verdict) for k, r in ra.items()},
                        {k: str(r.verdict) for k, r in rb.items()})
    metrics = _changes({f"{k} {m}": v for k, r in ra.items() for m, v in r.metrics.items()},
                       {f"{k} {m}": v for k, r in rb.items() for m, v in r.metrics.items()})
    diff = [] if a.spec_hash == b.spec_hash else [
        line.rstrip("\n") for line in difflib.unified_diff(
            texts[0].splitlines(keepends=True), texts[1].splitlines(keepends=True),
            f"{a.spec_path or a.spec_name} (run {a.id})",
            f"{b.spec_path or b.spec_name} (run {b.id})")]
    return Comparison(a, b, verdicts, metrics, _changes(a.overrides, b.overrides),
                      _changes(_flat(a.resolved), _flat(b.resolved)), diff)


@dataclasses.dataclass(frozen=True)
class Column:
    name: str
    type: str
    description: str


@dataclasses.dataclass(frozen=True)
class Schema:
    """The store's tables and columns, the evidence kinds and the example queries."""

    version: int
    tables: dict[str, tuple[str, list[Column]]]
    evidence: dict[str, tuple[str, list[str]]]  # kind -> (what it is, its fields)
    examples: tuple[tuple[str, str], ...]

    def to_json(self) -> dict[str, Any]:
        return {"schema_version": self.version,
                "tables": {t: {"description": d, "columns": [dataclasses.asdict(c)
                                                              for c in cols]}
                           for t, (d, cols) in self.tables.items()},
                "evidence_kinds": {k: {"description": d, "fields": f}
                                   for k, (d, f) in self.evidence.items()},
                "examples": [{"title": t, "sql": q} for t, q in self.examples]}


def schema() -> Schema:
    """The schema of a store as this version creates it, described."""
    store = Store.open(":memory:")
    try:
        tables = {}
        for table, (description, columns) in TABLES.items():
            info = store.db.execute(f"pragma table_info({table})").fetchall()
            tables[table] = (description, [Column(row[1], row[2] or "any",
                                                  columns.get(row[1], ""))
                                           for row in info])
        version = store.schema_version
    finally:
        store.close()
    evidence = {kind: ((cls.__doc__ or "").split("\n\n")[0].replace("\n", " ").strip(),
                       [f for f in cls.model_fields if f != "kind"])
                for kind, cls in EVIDENCE_KINDS.items()}
    return Schema(version, tables, evidence, EXAMPLES)
