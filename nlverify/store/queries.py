"""Read-only access to the results database: ad-hoc SQL that cannot change anything.

The connection is opened with ``mode=ro`` (``immutable=1`` on a read-only mount, where
SQLite cannot create the shared-memory file of a WAL database), and an authorizer lets
through only what reads: SELECT (with WITH and recursion), functions and the pragmas that
describe the schema. A write is refused before it runs, with the statement kind named.
"""

from __future__ import annotations

import contextlib
import dataclasses
import sqlite3
from collections.abc import Iterator, Sequence
from typing import TYPE_CHECKING, Any

from nlverify.errors import UsageError
from nlverify.store.db import connect_readonly

if TYPE_CHECKING:
    pass

# Pragmas that only describe the schema (with an argument: the table or index named).
_SCHEMA_PRAGMAS = frozenset({"table_info", "table_xinfo", "table_list", "index_list",
                             "index_info", "index_xinfo", "foreign_key_list"})
_READING = frozenset({sqlite3.SQLITE_SELECT, sqlite3.SQLITE_READ, sqlite3.SQLITE_FUNCTION,
                      sqlite3.SQLITE_RECURSIVE})
# The authorizer's action codes, by name (the sqlite3 module's SQLITE_* integers also hold
# result codes with the same values, so the names cannot be read back from the module).
_ACTIONS = ("create index", "create table", "create temp index", "create temp table",
            "create temp trigger", "create temp view", "create trigger", "create view",
            "delete from", "drop index", "drop table", "drop temp index", "drop temp table",
            "drop temp trigger", "drop temp view", "drop trigger", "drop view", "insert into",
            "pragma", "read", "select", "transaction", "update", "attach", "detach",
            "alter table", "reindex", "analyze", "create virtual table",
            "drop virtual table", "function", "savepoint", "recursive")


@dataclasses.dataclass(frozen=True)
class QueryResult:
    """The rows of a query and the names of its columns."""

    columns: list[str]
    rows: list[tuple[Any, ...]]

    def to_json(self) -> dict[str, Any]:
        return {"columns": self.columns,
                "rows": [dict(zip(self.columns, row, strict=True)) for row in self.rows]}


class _Guard:
    """The authorizer: allows reading, remembers the first thing it refused."""

    def __init__(self) -> None:
        self.refused: str | None = None

    def __call__(self, action: int, arg1: str | None, arg2: str | None, db: str | None,
                 trigger: str | None) -> int:
        if action in _READING:
            return sqlite3.SQLITE_OK
        if action == sqlite3.SQLITE_PRAGMA and (arg2 is None or arg1 in _SCHEMA_PRAGMAS) \
                and arg1 not in ("journal_mode", "wal_checkpoint", "optimize"):
            return sqlite3.SQLITE_OK
        if action == sqlite3.SQLITE_UPDATE and arg1 == "sqlite_master" and trigger is None \
                and db == "main":
            # SQLite's own parse of the schema (table-valued pragmas); a user's UPDATE of
            # sqlite_master still fails, on the read-only connection.
            return sqlite3.SQLITE_OK
        if self.refused is None:
            what = _ACTIONS[action - 1] if 1 <= action <= len(_ACTIONS) else f"action {action}"
            if action == sqlite3.SQLITE_PRAGMA:
                what += f" {arg1}" + (f" = {arg2}" if arg2 is not None else "")
            elif action in (sqlite3.SQLITE_TRANSACTION, sqlite3.SQLITE_SAVEPOINT):
                what = f"{arg1 or what}".lower() if action == sqlite3.SQLITE_TRANSACTION \
                    else f"savepoint {arg2 or ''}".strip()
            elif arg1:
                what += f" {arg1}"
            self.refused = what
        return sqlite3.SQLITE_DENY


@contextlib.contextmanager
def readonly(path: str) -> Iterator[sqlite3.Connection]:
    """A read-only connection to an existing results database, closed on exit.

    Raises
    ------
    UsageError
        When there is no database at ``path`` or it is not an SQLite database.
    """
    conn = connect_readonly(path)
    try:
        yield conn
    finally:
        conn.close()


def run_query(path: str, sql: str, parameters: Sequence[Any] = ()) -> QueryResult:
    """Run one reading SQL statement on the database at ``path``.

    Raises
    ------
    UsageError
        When the statement would write (INSERT, UPDATE, DELETE, CREATE, DROP, ATTACH, a
        setting pragma, ...), is not one statement, or is not valid SQL.

    Example
    -------
    >>> run_query("nlverify.db", "select id, spec_name from runs limit 1")  # doctest: +SKIP
    """
    with readonly(path) as conn:
        guard = _Guard()
        conn.set_authorizer(guard)
        try:
            cursor = conn.execute(sql, tuple(parameters))
            rows = cursor.fetchall()
        except sqlite3.DatabaseError as exc:
            if guard.refused is not None or "readonly" in str(exc):
                detail = f" (it would {guard.refused})" if guard.refused else ""
                raise UsageError(f"query: statement refused{detail}: the database is "
                                 "opened read-only; only reading statements (SELECT, WITH ... "
                                 "SELECT, schema pragmas) run") from None
            raise UsageError(f"query: {exc}") from None
        except sqlite3.ProgrammingError as exc:
            raise UsageError(f"query: {exc} (give one statement)") from None
        except sqlite3.Warning as exc:  # several statements in one string
            raise UsageError(f"query: {exc} (give one statement)") from None
        columns = [d[0] for d in cursor.description or ()]
    return QueryResult(columns, rows)




# What each table and column holds, in the words of `nlverify results schema` and the
# docs/store.md; a test fails when the database has a column that is not described here.
TABLES: dict[str, tuple[str, dict[str, str]]] = {
    "meta": ("settings of the store itself", {
        "key": "setting name (schema_version)",
        "value": "its value, as text",
    }),
    "specs": ("every spec text a run was computed from, once, by content hash", {
        "hash": "SHA-256 of the spec text (primary key)",
        "name": "the spec's name:",
        "text": "the spec file's exact text (what replay and report rebuild from)",
        "first_path": "the file it was first read from",
        "first_seen": "when it was first stored (ISO 8601, UTC)",
    }),
    "runs": ("one row per stored run of check, incremental, rank or a campaign unit", {
        "id": "run id (12 hex digits; every command accepts a unique prefix)",
        "spec_hash": "the spec text it ran on (specs.hash)",
        "spec_name": "the spec's name:",
        "spec_path": "the file given on the command line",
        "command": "the command line",
        "tool_version": "nlverify version",
        "started": "start time (ISO 8601, UTC, milliseconds)",
        "finished": "end time (ISO 8601, UTC, milliseconds)",
        "status": "passed | failed | inconclusive (the exit outcome)",
        "design_verdict": "combined verdict of the checks: proved | falsified | "
                          "no_counterexample | inconclusive",
        "expectations_met": "1 when every expect: held, 0 when one did not, NULL without "
                            "expect:",
        "exit_code": "the exit code the run ended with (0, 1, 3)",
        "seed": "the spec's seed",
        "overrides": "JSON object: --set NAME=VALUE as applied",
        "resolved": "JSON object: {\"checks\": {name: options with the defaults filled}}",
        "expectations": "JSON list: {key, expected, actual, met} per expect: entry",
        "campaign_id": "the campaign the run belongs to (NULL for a single check)",
    }),
    "check_results": ("one row per result: a check on one target", {
        "id": "row id",
        "run_id": "the run (runs.id)",
        "position": "order of the result within its run",
        "check_name": "the check (structure, incremental, montecarlo, ...)",
        "target": "what it judged (loop, a map such as F, theta_hat=1.5, bisect:u2-)",
        "verdict": "proved | falsified | no_counterexample | inconclusive",
        "summary": "the result in one sentence",
        "metrics": "JSON object of numbers (samples, failures, worst_margin, ...)",
        "evidence": "JSON object with a \"kind\" (see the evidence kinds below)",
    }),
}

# Example queries (`nlverify results schema`, docs/reports.md); a test runs each of them.
EXAMPLES: tuple[tuple[str, str], ...] = (
    ("specs that failed (exit 1) in the last 7 days",
     "select spec_name, count(*) as runs, max(started) as last\n"
     "from runs\n"
     "where exit_code = 1\n"
     "  and started >= strftime('%Y-%m-%dT%H:%M:%f', 'now', '-7 days')\n"
     "group by spec_name order by last desc"),
    ("the counterexamples of a run (its id, or a prefix, as the parameter), numbered as "
     "replay --case numbers them",
     "select row_number() over (order by r.position, c.key) - 1 as number, r.target,\n"
     "       json_extract(c.value, '$.family') as family,\n"
     "       json_extract(c.value, '$.kind') as kind,\n"
     "       json_extract(c.value, '$.metrics.escape_time') as escape_time,\n"
     "       json_extract(c.value, '$.disturbance') as disturbance\n"
     "from check_results r, json_each(r.evidence, '$.cases') c\n"
     "where r.run_id like ? || '%' and r.check_name = 'montecarlo'\n"
     "order by number"),
    ("two runs compared: the results whose verdict changed",
     "select a.check_name, a.target, a.verdict as before, b.verdict as after\n"
     "from check_results a join check_results b\n"
     "  on a.check_name = b.check_name and a.target = b.target\n"
     "where a.run_id like ? || '%' and b.run_id like ? || '%' and a.verdict <> b.verdict"),
)


__all__ = ["EXAMPLES", "TABLES", "QueryResult", "readonly", "run_query"]
