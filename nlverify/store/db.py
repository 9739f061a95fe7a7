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
        if text != ":memory:":
            p = Path(text)
            if p.is_dir():
                raise UsageError(f"--db {text}: is a directory; give a file path such as "
                                 f"{p / DEFAULT_DB}")
            if p.exists() and p.stat().st_size > 0 and not _looks_like_sqlite(p):
                raise UsageError(f"--db {text}: is not an SQLite database; refusing to "
                                 "overwrite it")
            if not p.exists() and not os.access(p.parent if str(p.parent) else Path("."),
                                                os.W_OK):
                raise UsageError(f"--db {text}: cannot create the file (the folder is not "
                                 "writable)")
            if p.exists() and not os.access(p, os.W_OK):
                raise UsageError(f"--db {text}: the file is not writable")
        try:
            conn = sqlite3.connect(text, timeout=10.0)
            db = sqlite_utils.Database(conn)
            if text != ":memory:":
                db.enable_wal()
            migrate(db)
        except sqlite3.DatabaseError as exc:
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
            with self.db.conn:  # one transaction: all of the run or nothing
                self.db["specs"].insert(
                    {"hash": run.spec_hash, "name": run.spec_name, "text": run.spec_text,
                     "first_path": run.spec_path, "first_seen": run.started},
                    pk="hash", ignore=True)
                self.db["runs"].insert({
                    "id": run.run_id, "spec_hash": run.spec_hash, "spec_name": run.spec_name,
                    "command": run.command, "tool_version": run.tool_version,
                    "started": run.started, "finished": run.finished, "status": run.status,
                    "seed": run.seed, "exit_code": run.exit_code,
                    "expectations": json.dumps(run.expectations),
                }, pk="id")
                if rows:
                    self.db["check_results"].insert_all(rows)
        except sqlite3.OperationalError as exc:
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


__all__ = ["SCHEMA_VERSION", "Store", "RunRecord", "default_db_path", "now"]
