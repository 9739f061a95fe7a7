"""One small class over sqlite-utils: schema migrations, runs written in one transaction,
and typed reading: :class:`StoredRun` and :class:`~nlverify.verdicts.CheckResult` objects,
never raw rows. The tables and columns are documented in docs/store.md."""

from __future__ import annotations

import dataclasses
import datetime as dt
import json
import os
import shutil
import sqlite3
import uuid
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, TypeVar

import sqlite_utils

from nlverify import __version__
from nlverify.errors import StoreError, UsageError
from nlverify.evidence import KeptCase
from nlverify.store.locking import BUSY_TIMEOUT_S, immediate, retrying
from nlverify.store.migrations import SCHEMA_VERSION, migrate, schema_version
from nlverify.verdicts import CheckResult, Expectation, Outcome, design_verdict

DEFAULT_DB = "nlverify.db"
T = TypeVar("T")


def default_db_path() -> str:
    """``$NLVERIFY_DB`` when set, else ``./nlverify.db``."""
    return os.environ.get("NLVERIFY_DB") or DEFAULT_DB


def now() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="milliseconds")


# The JSON-encoded columns of ``runs`` and the value an empty one decodes to.
_JSON_COLUMNS = {"overrides": "{}", "resolved": "{}", "expectations": "[]"}


@dataclasses.dataclass(frozen=True, kw_only=True)
class StoredRun:
    """A row of ``runs``, decoded: its fields are the table's columns, one for one (a test
    holds them, the live schema, ``queries.TABLES`` and docs/store.md together)."""

    id: str
    spec_hash: str
    spec_name: str
    spec_path: str
    command: str
    tool_version: str
    started: str
    finished: str
    status: str  # the outcome word of the exit code: passed | failed | inconclusive
    design_verdict: str  # the combined verdict of the checks, whatever was expected
    expectations_met: bool | None  # whether every expect: held (None: the spec states none)
    exit_code: int
    seed: int
    overrides: dict[str, Any]
    resolved: dict[str, Any]
    expectations: list[Expectation]
    campaign_id: str | None

    @classmethod
    def from_row(cls, row: Mapping[str, Any]) -> StoredRun:
        """The run of a ``runs`` row (a mapping of column to stored value)."""
        values = {f.name: row[f.name] for f in dataclasses.fields(cls)}
        for name, empty in _JSON_COLUMNS.items():
            values[name] = json.loads(values[name] or empty)
        met = values["expectations_met"]
        values.update(expectations=[Expectation.from_json(e) for e in values["expectations"]],
                      spec_path=values["spec_path"] or "",
                      expectations_met=None if met is None else bool(met),
                      exit_code=int(values["exit_code"]), seed=int(values["seed"]))
        return cls(**values)

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self) | {"expectations": [e.to_json()
                                                            for e in self.expectations]}


@dataclasses.dataclass(frozen=True, kw_only=True)
class RunRecord(StoredRun):
    """A run as it is written: its ``runs`` row and the spec text it was computed from."""

    spec_text: str
    id: str = dataclasses.field(default_factory=lambda: uuid.uuid4().hex[:12])

    @classmethod
    def of(cls, *, spec_hash: str, spec_name: str, spec_text: str, spec_path: str,
           command: str, started: str, finished: str, outcome: Outcome, seed: int,
           results: Sequence[CheckResult], expectations: Sequence[Expectation] = (),
           overrides: Mapping[str, Any], resolved: Mapping[str, Any],
           campaign_id: str | None = None) -> RunRecord:
        """The record of a run that ended with ``outcome`` after computing ``results``:
        the one constructor of ``check`` and of a campaign's units."""
        listed = list(expectations)
        return cls(spec_hash=spec_hash, spec_name=spec_name, spec_text=spec_text,
                   spec_path=spec_path, command=command, tool_version=__version__,
                   started=started, finished=finished, status=outcome.word,
                   design_verdict=str(design_verdict(results)),
                   expectations_met=all(e.met for e in listed) if listed else None,
                   exit_code=int(outcome), seed=seed, overrides=dict(overrides),
                   resolved=dict(resolved), expectations=listed, campaign_id=campaign_id)

    def row(self) -> dict[str, Any]:
        """The ``runs`` row: every column of :class:`StoredRun`, JSON columns encoded."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(StoredRun)}
        out["expectations"] = [e.to_json() for e in self.expectations]
        for name in _JSON_COLUMNS:
            out[name] = json.dumps(out[name], default=_json_default)
        met = self.expectations_met
        out["expectations_met"] = None if met is None else int(met)
        return out


@dataclasses.dataclass(frozen=True)
class StoredCase:
    """A replayable case stored in a result's evidence, numbered across the run."""

    number: int
    position: int  # of the result in the run
    target: str
    case: KeptCase
    result: CheckResult

# Free space below which a failed write is put down to a full disk.
FULL_DISK_BYTES = 1 << 20


class Store:
    """The results database.

    Example
    -------
    >>> store = Store.open(":memory:")
    >>> store.schema_version
    4
    """

    def __init__(self, db: sqlite_utils.Database) -> None:
        self.db = db

    @classmethod
    def open(cls, path: str | os.PathLike[str], *, readonly: bool = False) -> Store:
        """Open (creating if needed) the store at ``path``, migrating its schema.

        ``readonly``: open an existing database without writing to it (it may sit on a
        read-only mount); one of an older schema is migrated in a private in-memory copy.

        Raises
        ------
        UsageError
            When ``path`` is a directory, not an SQLite file, or cannot be written (or,
            read-only, does not exist).
        """
        text = str(path)
        if readonly:
            return cls._open_readonly(text)
        check_db_path(text)
        try:
            conn = sqlite3.connect(text, timeout=BUSY_TIMEOUT_S)
            db = sqlite_utils.Database(conn)
            if text != ":memory:":  # switching to WAL needs the lock another writer holds
                retrying(db.enable_wal)
            retrying(lambda: migrate(db))
        except sqlite3.Error as exc:
            raise StoreError(f"cannot open the results database {text}: {exc}") from None
        return cls(db)

    @classmethod
    def _open_readonly(cls, text: str) -> Store:
        p = Path(text)
        if p.is_file() and p.stat().st_size > 0 and not _looks_like_sqlite(p):
            raise UsageError(f"--db {text}: is not an SQLite database")
        conn = connect_readonly(text)
        try:
            db = sqlite_utils.Database(conn)
            if schema_version(db) < SCHEMA_VERSION:
                memory = sqlite3.connect(":memory:")
                conn.backup(memory)
                conn.close()
                db = sqlite_utils.Database(memory)
                migrate(db)
        except sqlite3.DatabaseError as exc:
            raise UsageError(f"--db {text}: is not a usable SQLite database ({exc})") from None
        return cls(db)

    @property
    def schema_version(self) -> int:
        return schema_version(self.db)

    def write(self, step: Callable[[], T], what: str) -> T:
        """``step()`` in one transaction that holds the write lock from its start, run
        again while another writer holds the lock (at most ``locking.WRITE_WAIT_S``
        seconds): all of it is written, or nothing.

        Raises
        ------
        StoreError
            When the database cannot be written (nothing of ``step`` is kept).
        """
        def attempt() -> T:
            with immediate(self.db.conn):
                return step()

        try:
            return retrying(attempt)
        except sqlite3.Error as exc:
            raise self.write_error(what, exc) from None

    def write_run(self, run: RunRecord, results: Iterable[CheckResult]) -> str:
        """Write the run, its spec and every check result in one transaction.

        Raises
        ------
        StoreError
            When the database cannot be written (nothing of the run is kept).
        """
        return self.write(lambda: self.insert_run(run, results), "the run")

    def insert_run(self, run: RunRecord, results: Iterable[CheckResult]) -> str:
        """Insert the run, its spec and its results within the caller's transaction
        (:meth:`write`)."""
        # sqlite-utils commits each insert on its own unless a transaction is open;
        # within write()'s it only adds rows
        self.db.table("specs").insert(
            {"hash": run.spec_hash, "name": run.spec_name, "text": run.spec_text,
             "first_path": run.spec_path, "first_seen": run.started}, pk="hash", ignore=True)
        self.db.table("runs").insert(run.row(), pk="id")
        rows = [_result_row(run.id, i, r) for i, r in enumerate(results)]
        if rows:
            self.db.table("check_results").insert_all(rows)
        return run.id

    def write_error(self, what: str, exc: sqlite3.Error) -> StoreError:
        """The error of a failed write of ``what``, naming a full disk as such: SQLite says
        "disk I/O error" when its ``-shm`` or ``-wal`` file cannot grow."""
        reason = str(exc)
        path = next((row[2] for row in self.db.execute("pragma database_list")
                     if row[1] == "main" and row[2]), None)
        if path is not None:
            free = shutil.disk_usage(Path(path).parent).free
            if free < FULL_DISK_BYTES:
                reason += f" (the disk holding {path} is full: {free} bytes free)"
        return StoreError(f"cannot write {what} to the results database: {reason}")

    def runs(self, *, spec: str | None = None, verdict: str | None = None,
             since: str | None = None, campaign: str | None = None,
             limit: int | None = None) -> list[StoredRun]:
        """Stored runs, oldest first (the newest ``limit`` of them when given).

        ``spec``: the spec's name; ``verdict``: the design verdict or the outcome word
        (passed, failed, inconclusive); ``since``: an ISO date or time, inclusive;
        ``campaign``: a campaign id.
        """
        where, args = [], []
        if spec is not None:
            where.append("spec_name = ?")
            args.append(spec)
        if verdict is not None:
            where.append("(design_verdict = ? or status = ?)")
            args += [verdict, verdict]
        if since is not None:
            where.append("started >= ?")
            args.append(since)
        if campaign is not None:
            where.append("campaign_id = ?")
            args.append(campaign)
        sql = "select * from runs" + (f" where {' and '.join(where)}" if where else "")
        sql += " order by started desc, id desc"
        if limit is not None:
            sql += f" limit {int(limit)}"
        rows = [dict(zip([c[0] for c in cur.description], r, strict=True))
                for cur in [self.db.execute(sql, args)] for r in cur.fetchall()]
        return [StoredRun.from_row(r) for r in reversed(rows)]

    def run(self, run_id: str) -> StoredRun | None:
        """The run with this id or unique id prefix (None: no such run).

        Raises
        ------
        UsageError
            When the prefix matches several runs.
        """
        rows = list(self.db["runs"].rows_where("id = ?", [run_id]))
        if not rows and run_id:
            rows = list(self.db["runs"].rows_where("id like ? escape '\\'",
                                                   [like_prefix(run_id)], limit=10))
        if len(rows) > 1:
            listed = ", ".join(sorted(r["id"] for r in rows))
            raise UsageError(f"run id prefix '{run_id}' is ambiguous: it matches {listed}; "
                             "give more characters")
        return StoredRun.from_row(rows[0]) if rows else None

    def results(self, run_id: str) -> list[CheckResult]:
        """A run's check results in order, with their typed evidence."""
        return [CheckResult.from_json({
            "check": row["check_name"], "target": row["target"], "verdict": row["verdict"],
            "summary": row["summary"], "metrics": json.loads(row["metrics"]),
            "evidence": json.loads(row["evidence"])})
            for row in self.db["check_results"].rows_where("run_id = ?", [run_id],
                                                           order_by="position")]

    def stored_cases(self, run_id: str, check: str) -> list[StoredCase]:
        """The replayable cases stored in a run's results of one check, numbered in
        order across the run (the numbers ``replay --case`` takes)."""
        out: list[StoredCase] = []
        for position, result in enumerate(self.results(run_id)):
            if result.check != check:
                continue
            for case in result.evidence.stored_cases():
                out.append(StoredCase(len(out), position, result.target, case, result))
        return out

    def spec_text(self, spec_hash: str) -> str | None:
        row = self.db.execute("select text from specs where hash = ?", [spec_hash]).fetchone()
        return None if row is None else str(row[0])

    def close(self) -> None:
        self.db.conn.close()


def connect_readonly(path: str) -> sqlite3.Connection:
    """A read-only connection to an existing database: ``mode=ro``, or ``immutable=1``
    where ``mode=ro`` cannot open it (a WAL database on a read-only mount, where SQLite
    cannot create the shared-memory file).

    Raises
    ------
    UsageError
        When there is no database at ``path``, or it is not a usable SQLite database.
    """
    p = Path(path)
    if not p.is_file():
        raise UsageError(f"no results database at {path} (run `nlverify check` first, or "
                         "give --db PATH)")
    uri = p.resolve().as_uri()
    for mode in ("mode=ro", "immutable=1"):
        conn = sqlite3.connect(f"{uri}?{mode}", uri=True, timeout=10.0)
        try:
            conn.execute("select count(*) from sqlite_master").fetchone()
            return conn
        except sqlite3.OperationalError:
            conn.close()
        except sqlite3.DatabaseError as exc:
            conn.close()
            raise UsageError(f"{path}: is not a usable SQLite database ({exc})") from None
    raise UsageError(f"{path}: cannot be opened for reading")


def check_db_path(text: str) -> None:
    """Refuse a ``--db`` path that cannot hold the results store, without writing anything.

    Raises
    ------
    UsageError
        When the path is a directory or another non-regular file, a file that is not an
        SQLite database (or a damaged one), a file that cannot be opened for writing or
        lies in a folder that cannot be written (SQLite writes its journal there), or a
        new file in a folder that does not exist or cannot be written.
    """
    if text == ":memory:":
        return
    p = Path(text)
    if p.is_dir():
        raise UsageError(f"--db {text}: is a directory; give a file path such as "
                         f"{p / DEFAULT_DB}")
    if p.exists():
        if not p.is_file():
            raise UsageError(f"--db {text}: is not a regular file")
        if p.stat().st_size > 0 and not _looks_like_sqlite(p):
            raise UsageError(f"--db {text}: is not an SQLite database; refusing to "
                             "overwrite it")
        if not os.access(p.parent, os.W_OK | os.X_OK):
            raise UsageError(f"--db {text}: the folder {p.parent} is read-only, and SQLite "
                             "writes its journal beside the database; give --db a file in "
                             "a writable folder (the runs stored there can still be read: "
                             "`nlverify results`, `nlverify query` open it read-only)")
        try:  # opening for writing changes nothing; root passes permission bits, so try it
            os.close(os.open(p, os.O_RDWR))
        except OSError as exc:
            raise UsageError(f"--db {text}: the file cannot be written ({exc.strerror})"
                             ) from None
        if p.stat().st_size > 0:
            _probe_readable(p, text)
        return
    parent = p.parent
    if not parent.exists():
        raise UsageError(f"--db {text}: the folder {parent} does not exist")
    if not parent.is_dir():
        raise UsageError(f"--db {text}: {parent} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UsageError(f"--db {text}: cannot create the file (the folder {parent} is not "
                         "writable)")


def _probe_readable(path: Path, text: str) -> None:
    # A read-only connection writes nothing; a damaged file fails here, before the run.
    try:
        conn = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True, timeout=10.0)
        try:
            conn.execute("select count(*) from sqlite_master").fetchone()
        finally:
            conn.close()
    except sqlite3.DatabaseError as exc:
        raise UsageError(f"--db {text}: is not a usable SQLite database ({exc})") from None


def _looks_like_sqlite(path: Path) -> bool:
    with path.open("rb") as fh:
        return fh.read(16) == b"SQLite format 3\x00"


def like_prefix(prefix: str) -> str:
    escaped = prefix.replace("\\", "\\\\").replace("%", "\\%").replace("_", "\\_")
    return escaped + "%"


def _result_row(run_id: str, position: int, result: CheckResult) -> dict[str, Any]:
    data = result.to_json()
    return {
        "run_id": run_id,
        "position": position,
        "check_name": result.check,
        "target": result.target,
        "verdict": str(result.verdict),
        "summary": result.summary,
        "metrics": json.dumps(data["metrics"]),
        "evidence": json.dumps(data["evidence"]),
    }


def _json_default(value: Any) -> Any:
    import numpy as np

    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serializable: {type(value).__name__}")


__all__ = ["SCHEMA_VERSION", "Store", "StoredCase", "StoredRun", "RunRecord", "check_db_path",
           "default_db_path", "now"]
