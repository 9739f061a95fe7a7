"""One small class over sqlite-utils: schema migrations, runs written in one transaction."""

from __future__ import annotations

import dataclasses
import datetime as dt
import json
import os
import sqlite3
import uuid
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import sqlite_utils

from nlverify.errors import StoreError, UsageError
from nlverify.store.migrations import SCHEMA_VERSION, migrate
from nlverify.verdicts import CheckResult

DEFAULT_DB = "nlverify.db"


def default_db_path() -> str:
    """``$NLVERIFY_DB`` when set, else ``./nlverify.db``."""
    return os.environ.get("NLVERIFY_DB") or DEFAULT_DB


def now() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="milliseconds")


@dataclasses.dataclass(frozen=True)
class RunRecord:
    """A run as it is written: what ran, on which spec, when, and how it ended."""

    spec_hash: str
    spec_name: str
    spec_text: str
    spec_path: str
    command: str
    tool_version: str
    started: str
    finished: str
    status: str  # passed | failed | inconclusive
    seed: int
    exit_code: int
    expectations: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    run_id: str = dataclasses.field(default_factory=lambda: uuid.uuid4().hex[:12])


class Store:
    """The results database.

    Example
    -------
    >>> store = Store.open(":memory:")
    >>> store.schema_version
    1
    """

    def __init__(self, db: sqlite_utils.Database) -> None:
        self.db = db

    @classmethod
    def open(cls, path: str | os.PathLike[str]) -> Store:
        """Open (creating if needed) the store at ``path``, migrating its schema.

        Raises
        ------
        UsageError
            When ``path`` is a directory, not an SQLite file, or cannot be written.
        """
        text = str(path)
        check_db_path(text)
        try:
            conn = sqlite3.connect(text, timeout=10.0)
            db = sqlite_utils.Database(conn)
            if text != ":memory:":
                db.enable_wal()
            migrate(db)
        except sqlite3.Error as exc:
            raise StoreError(f"cannot open the results database {text}: {exc}") from None
        return cls(db)

    @property
    def schema_version(self) -> int:
        row = self.db.execute("select value from meta where key = 'schema_version'").fetchone()
        return int(row[0])

    def write_run(self, run: RunRecord, results: Iterable[CheckResult]) -> str:
        """Write the run, its spec and every check result in one transaction.

        Raises
        ------
        StoreError
            When the database cannot be written (nothing of the run is kept).
        """
        rows = [_result_row(run.run_id, i, r) for i, r in enumerate(results)]
        try:
            # db.atomic(), not `with conn:` — sqlite-utils commits each insert on its own
            # unless a transaction is already open, which `with conn:` does not do.
            with self.db.atomic():  # one transaction: all of the run or nothing
                self.db.table("specs").insert(
                    {"hash": run.spec_hash, "name": run.spec_name, "text": run.spec_text,
                     "first_path": run.spec_path, "first_seen": run.started},
                    pk="hash", ignore=True)
                self.db.table("runs").insert({
                    "id": run.run_id, "spec_hash": run.spec_hash, "spec_name": run.spec_name,
                    "command": run.command, "tool_version": run.tool_version,
                    "started": run.started, "finished": run.finished, "status": run.status,
                    "seed": run.seed, "exit_code": run.exit_code,
                    "expectations": json.dumps(run.expectations),
                }, pk="id")
                if rows:
                    self.db.table("check_results").insert_all(rows)
        except sqlite3.Error as exc:
            raise StoreError(f"cannot write the run to the results database: {exc}") from None
        return run.run_id

    def runs(self) -> list[dict[str, Any]]:
        return list(self.db["runs"].rows_where(order_by="started"))

    def run(self, run_id: str) -> dict[str, Any] | None:
        rows = list(self.db["runs"].rows_where("id = ? or id like ?", [run_id, f"{run_id}%"]))
        return rows[0] if len(rows) == 1 else None

    def results(self, run_id: str) -> list[dict[str, Any]]:
        rows = list(self.db["check_results"].rows_where("run_id = ?", [run_id],
                                                        order_by="position"))
        for row in rows:
            for key in ("metrics", "evidence"):
                row[key] = json.loads(row[key])
        return rows

    def stored_cases(self, run_id: str, check: str) -> list[dict[str, Any]]:
        """The cases stored in the evidence of a run's results of one check, numbered in
        order: ``{"number", "position", "target", "case", "evidence"}`` (``evidence``
        without its ``cases``)."""
        out: list[dict[str, Any]] = []
        for row in self.results(run_id):
            if row["check_name"] != check:
                continue
            evidence = dict(row["evidence"])
            for case in evidence.pop("cases", None) or []:
                out.append({"number": len(out), "position": row["position"],
                            "target": row["target"], "case": case, "evidence": evidence})
        return out

    def spec_text(self, spec_hash: str) -> str | None:
        row = self.db.execute("select text from specs where hash = ?", [spec_hash]).fetchone()
        return None if row is None else str(row[0])

    def close(self) -> None:
        self.db.conn.close()


def check_db_path(text: str) -> None:
    """Refuse a ``--db`` path that cannot hold the results store, without writing anything.

    Raises
    ------
    UsageError
        When the path is a directory or another non-regular file, a file that is not an
        SQLite database (or a damaged one), a file that cannot be opened for writing, or
        a new file in a folder that does not exist or cannot be written.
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
        "evidence": json.dumps(result.evidence, default=_json_default),
    }


def _json_default(value: Any) -> Any:
    import numpy as np

    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serializable: {type(value).__name__}")


__all__ = ["SCHEMA_VERSION", "Store", "RunRecord", "check_db_path", "default_db_path", "now"]
