"""Campaign rows of the results store: the campaign, its planned units, one commit per unit.

Only the process that runs the campaign writes (workers compute and send results back);
each finished unit is committed in one transaction (its run, its check results and its
unit row together), so a campaign killed at any moment keeps every unit it committed and
none half-written.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable, Iterable, Sequence
from typing import Any

from nlverify.errors import UsageError
from nlverify.store.db import RunRecord, Store, now
from nlverify.verdicts import CheckResult


@dataclasses.dataclass(frozen=True)
class CampaignRecord:
    """A campaign as it is started: what file, which seed, how many units, run how."""

    id: str
    name: str
    file: str
    hash: str
    text: str
    seed: int
    started: str
    settings: dict[str, Any]


@dataclasses.dataclass(frozen=True)
class UnitRow:
    """A planned unit: its key, its case, its check (and, once done, its run)."""

    key: str
    case_key: str
    case_id: str
    check: str
    position: int
    run_id: str | None = None
    error: str | None = None
    skipped: str | None = None  # why the check does not apply (no run is stored)
    seconds: float | None = None

    @property
    def done(self) -> bool:
        return self.run_id is not None or self.error is not None or self.skipped is not None


def start_campaign(store: Store, record: CampaignRecord, units: Sequence[UnitRow]) -> None:
    """Write the campaign and every planned unit (none done yet) in one transaction."""
    _write(store, lambda: (
        store.db.table("campaigns").insert({
            "id": record.id, "name": record.name, "file": record.file, "hash": record.hash,
            "text": record.text, "seed": record.seed, "started": record.started,
            "finished": None, "status": "running", "exit_code": None, "units": len(units),
            "settings": json.dumps(record.settings)}, pk="id"),
        store.db.table("campaign_units").insert_all(
            [{"campaign_id": record.id, "key": u.key, "case_key": u.case_key,
              "case_id": u.case_id, "check_name": u.check, "position": u.position,
              "run_id": None, "error": None, "skipped": None, "finished": None,
              "seconds": None}
             for u in units], pk=("campaign_id", "key"))))


def commit_unit(store: Store, campaign_id: str, key: str, run: RunRecord | None,
                results: Iterable[CheckResult], error: str | None, skipped: str | None,
                seconds: float) -> None:
    """A finished unit: its run and results (or its error, or why its check was skipped)
    and its row, in one transaction."""

    def write() -> None:
        run_id = store.insert_run(run, results) if run is not None else None
        store.db.execute("update campaign_units set run_id = ?, error = ?, skipped = ?, "
                         "finished = ?, seconds = ? where campaign_id = ? and key = ?",
                         [run_id, error, skipped, now(), seconds, campaign_id, key])

    _write(store, write)


def finish_campaign(store: Store, campaign_id: str, status: str, exit_code: int) -> None:
    _write(store, lambda: store.db.execute(
        "update campaigns set finished = ?, status = ?, exit_code = ? where id = ?",
        [now(), status, exit_code, campaign_id]))


def find_campaign(store: Store, id_or_prefix: str) -> dict[str, Any]:
    """The campaign with this id or unique id prefix.

    Raises
    ------
    UsageError
        When no campaign, or more than one, matches.
    """
    rows = list(store.db["campaigns"].rows_where("id = ? or id like ?",
                                                 [id_or_prefix, f"{id_or_prefix}%"]))
    exact = [r for r in rows if r["id"] == id_or_prefix]
    if exact:
        return exact[0]
    if not rows:
        raise UsageError(f"--resume {id_or_prefix}: no such campaign in the database")
    if len(rows) > 1:
        raise UsageError(f"--resume {id_or_prefix}: ambiguous, matches "
                         f"{', '.join(r['id'] for r in rows)}")
    return rows[0]


def unit_rows(store: Store, campaign_id: str) -> list[UnitRow]:
    rows = store.db["campaign_units"].rows_where("campaign_id = ?", [campaign_id])
    return [UnitRow(r["key"], r["case_key"], r["case_id"], r["check_name"], r["position"],
                    r["run_id"], r["error"], r["skipped"], r["seconds"]) for r in rows]


def _write(store: Store, step: Callable[[], object]) -> None:
    # one transaction, run again while another writer holds the lock
    store.write(step, "the campaign")
