"""Schema of the results store, as numbered migrations applied in order.

Version 1: specs, runs, check_results. Version 2: what a run was (parameter overrides,
the checks and options as resolved, the design verdict apart from whether the spec's
``expect:`` held, the campaign a run belongs to) and typed evidence (a ``kind`` tag on
every stored evidence object; rows written by version 1 are converted). Version 3:
campaigns and their planned work units (``campaigns``, ``campaign_units``). Version 4: the
lease of a running campaign (``campaign_leases``).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from typing import Any

import sqlite_utils

from nlverify.evidence import Evidence, NoteEvidence
from nlverify.store.locking import immediate
from nlverify.verdicts import Verdict, combined_verdict

SCHEMA_VERSION = 4


def _v1(db: sqlite_utils.Database) -> None:
    db.table("specs").create({"hash": str, "name": str, "text": str, "first_path": str,
                              "first_seen": str}, pk="hash")
    db.table("runs").create({"id": str, "spec_hash": str, "spec_name": str, "command": str,
                             "tool_version": str, "started": str, "finished": str,
                             "status": str, "seed": int, "exit_code": int,
                             "expectations": str}, pk="id",
                            foreign_keys=[("spec_hash", "specs", "hash")])
    db.table("check_results").create({"id": int, "run_id": str, "position": int,
                                      "check_name": str, "target": str, "verdict": str,
                                      "summary": str, "metrics": str, "evidence": str},
                                     pk="id", foreign_keys=[("run_id", "runs", "id")])
    db.table("runs").create_index(["spec_hash"])
    db.table("check_results").create_index(["run_id"])


def _v2(db: sqlite_utils.Database) -> None:
    runs = db.table("runs")
    for column, kind in (("spec_path", str), ("overrides", str), ("resolved", str),
                         ("design_verdict", str), ("expectations_met", int),
                         ("campaign_id", str)):
        runs.add_column(column, kind)
    for row_id, check, target, metrics, evidence in db.execute(
            "select id, check_name, target, metrics, evidence from check_results").fetchall():
        typed = legacy_evidence(check, target, json.loads(metrics), json.loads(evidence))
        db.execute("update check_results set evidence = ? where id = ?",
                   [json.dumps(typed), row_id])
    for run_id, expectations in db.execute("select id, expectations from runs").fetchall():
        verdicts = [Verdict(v) for (v,) in db.execute(
            "select verdict from check_results where run_id = ?", [run_id]).fetchall()]
        listed = json.loads(expectations or "[]")
        met = None if not listed else int(all(e.get("met") for e in listed))
        db.execute("update runs set overrides = '{}', resolved = '{}', design_verdict = ?, "
                   "expectations_met = ? where id = ?",
                   [str(combined_verdict(verdicts)), met, run_id])
    db.execute("update runs set spec_path = (select first_path from specs "
               "where specs.hash = runs.spec_hash)")
    for columns in (["started"], ["spec_name"], ["campaign_id"]):
        runs.create_index(columns, if_not_exists=True)


def legacy_evidence(check: str, target: str, metrics: Mapping[str, Any],
                    evidence: Mapping[str, Any]) -> dict[str, Any]:
    """The typed JSON of evidence stored by schema 1 (a dict without ``kind``).

    Each kind is recognized by the keys its writer always set; what no kind accepts is
    kept whole as a ``note``, so no stored data is lost.
    """
    data = dict(evidence)
    if "kind" in data:
        return data
    if "tried" in data:
        data["kind"] = "search"
    elif "bisect" in data:
        data["kind"] = "bisection"
    elif "points" in data:
        parameter = target.partition(":")[2]
        passing = metrics.get("smallest_passing" if parameter == "rate_hz"
                              else "largest_passing")
        data.update(kind="sweep", parameter=parameter, passing=passing,
                    first_failing=metrics.get("first_failing"),
                    downward=parameter == "rate_hz")
    elif "eigenvalue" in data:
        data["kind"] = "stiffness"
    elif "controller" in data and "states" in data:
        data["kind"] = "loop"
    elif set(data) == {"poles"}:
        data["kind"] = "poles"
    elif check == "structure" and target == "M":
        data["kind"] = "inverse"
    elif "singularities" in data:
        digits = [k for k in data if k.startswith("rechecked_at_")]
        if digits:
            data["rechecked"] = data.pop(digits[0])
            data["rechecked_digits"] = int(digits[0].split("_")[2])
        data["kind"] = "unimodular"
    elif "reasoning" in data:
        data["kind"] = "theory"
    elif "inputs" in data:
        data["kind"] = "growth"
    else:
        return NoteEvidence(reason="stored by schema 1", details=dict(evidence)).to_json()
    try:
        return Evidence.from_json(data).to_json()
    except ValueError:  # pydantic's ValidationError is a ValueError
        return NoteEvidence(reason="stored by schema 1", details=dict(evidence)).to_json()


def _v3(db: sqlite_utils.Database) -> None:
    """Campaigns and their planned units: a unit's row gets its run (or its error, or the
    reason its check does not apply) when it is committed, so a resumed campaign reruns
    exactly the units without one."""
    db.table("campaigns").create({"id": str, "name": str, "file": str, "hash": str,
                                  "text": str, "seed": int, "started": str, "finished": str,
                                  "status": str, "exit_code": int, "units": int,
                                  "settings": str}, pk="id")
    db.table("campaign_units").create(
        {"campaign_id": str, "key": str, "case_key": str, "case_id": str, "check_name": str,
         "position": int, "run_id": str, "error": str, "skipped": str, "finished": str,
         "seconds": float},
        pk=("campaign_id", "key"),
        foreign_keys=[("campaign_id", "campaigns", "id"), ("run_id", "runs", "id")])
    db.table("campaign_units").create_index(["run_id"])


def _v4(db: sqlite_utils.Database) -> None:
    """The lease of a running campaign: who runs it (pid, host), since when, and its
    heartbeat; a resume is refused while the holder lives (nlverify/store/lease.py)."""
    db.table("campaign_leases").create(
        {"campaign_id": str, "pid": int, "host": str, "started": str, "heartbeat": str},
        pk="campaign_id", foreign_keys=[("campaign_id", "campaigns", "id")])


MIGRATIONS: list[Callable[[sqlite_utils.Database], None]] = [_v1, _v2, _v3, _v4]


def schema_version(db: sqlite_utils.Database) -> int:
    """The version the database is at (0: no schema yet)."""
    if "meta" not in db.table_names():
        return 0
    row = db.execute("select value from meta where key = 'schema_version'").fetchone()
    return int(row[0]) if row else 0


def migrate(db: sqlite_utils.Database) -> None:
    """Bring the database to SCHEMA_VERSION, each migration in its own transaction.

    Each holds the write lock from its start (``BEGIN IMMEDIATE``) and reads the version
    under it, so processes opening a new or older database at once apply each step once.
    """
    if schema_version(db) >= SCHEMA_VERSION:  # the usual case: reading only, no lock
        return
    # an explicit transaction: `with db.conn:` would let each CREATE commit on its own,
    # so an interrupted migration could leave half a schema
    while True:
        with immediate(db.conn):
            db.execute("create table if not exists meta (key text primary key, value text)")
            version = schema_version(db)
            if version >= SCHEMA_VERSION:
                return
            MIGRATIONS[version](db)
            db.execute("insert or replace into meta (key, value) values ('schema_version', ?)",
                       [str(version + 1)])
