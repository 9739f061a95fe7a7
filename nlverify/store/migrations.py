"""Schema of the results store, as numbered migrations applied in order."""

from __future__ import annotations

from collections.abc import Callable

import sqlite_utils

SCHEMA_VERSION = 2


def _v1(db: sqlite_utils.Database) -> None:
    db.table("specs").create({"hash": str, "name": str, "text": str, "first_path": str,
                        "first_seen": str}, pk="hash")
    db.table("runs").create({"id": str, "spec_hash": str, "spec_name": str, "command": str,
                       "tool_version": str, "started": str, "finished": str, "status": str,
                       "seed": int, "exit_code": int, "expectations": str}, pk="id",
                      foreign_keys=[("spec_hash", "specs", "hash")])
    db.table("check_results").create({"id": int, "run_id": str, "position": int, "check_name": str,
                                "target": str, "verdict": str, "summary": str, "metrics": str,
                                "evidence": str},
                               pk="id", foreign_keys=[("run_id", "runs", "id")])
    db.table("runs").create_index(["spec_hash"])
    db.table("check_results").create_index(["run_id"])


def _campaigns(db: sqlite_utils.Database) -> None:
    """Campaigns and their planned units: a unit's row gets its run when its results are
    committed, so a resumed campaign reruns exactly the units without one."""
    db.table("campaigns").create({"id": str, "name": str, "file": str, "hash": str,
                                  "text": str, "seed": int, "started": str, "finished": str,
                                  "status": str, "exit_code": int, "units": int,
                                  "settings": str}, pk="id")
    db.table("campaign_units").create(
        {"campaign_id": str, "key": str, "case_key": str, "case_id": str, "check_name": str,
         "position": int, "run_id": str, "error": str, "finished": str, "seconds": float},
        pk=("campaign_id", "key"),
        foreign_keys=[("campaign_id", "campaigns", "id"), ("run_id", "runs", "id")])
    db.table("campaign_units").create_index(["run_id"])


MIGRATIONS: list[Callable[[sqlite_utils.Database], None]] = [_v1, _campaigns]


def migrate(db: sqlite_utils.Database) -> None:
    """Bring the database to SCHEMA_VERSION, each migration in its own transaction."""
    # db.atomic() opens an explicit transaction: `with db.conn:` would let each CREATE
    # commit on its own, so an interrupted migration could leave half a schema.
    with db.atomic():
        db.execute("create table if not exists meta (key text primary key, value text)")
    row = db.execute("select value from meta where key = 'schema_version'").fetchone()
    version = int(row[0]) if row else 0
    for number, step in enumerate(MIGRATIONS[version:], start=version + 1):
        with db.atomic():
            step(db)
            db.execute("insert or replace into meta (key, value) values ('schema_version', ?)",
                       [str(number)])
