"""Campaign rows of the results store: the campaign, its planned units, one commit per unit.

Only the process that runs the campaign writes (workers compute and send results back);
each finished unit is committed in one transaction (its run, its check results and its
unit row together), so a campaign killed at any moment keeps every unit it committed and
none half-written.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterable, Sequence
from typing import Any

from nlverify.errors import UsageError
from nlverify.store.db import RunRecord, Store, like_prefix, now
from nlverify.store.lease import Lease, refuse_live, release_lease, take_lease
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


def start_campaign(store: Store, record: CampaignRecord, units: Sequence[UnitRow]) -> Lease:
    """Write the campaign, every planned unit (none done yet) and this process's lease on
    it in one transaction; the lease."""
    def write() -> Lease:
        store.db.table("campaigns").insert({
            "id": record.id, "name": record.name, "file": record.file, "hash": record.hash,
            "text": record.text, "seed": record.seed, "started": record.started,
            "finished": None, "status": "running", "exit_code": None, "units": len(units),
            "settings": json.dumps(record.settings)}, pk="id")
        store.db.table("campaign_units").insert_all(
            [{"campaign_id": record.id, "key": u.key, "case_key": u.case_key,
              "case_id": u.case_id, "check_name": u.check, "position": u.position,
              "run_id": None, "error": None, "skipped": None, "finished": None,
              "seconds": None}
             for u in units], pk=("campaign_id", "key"))
        return take_lease(store, record.id, "campaign")

    return store.write(write, "the campaign")


def resume_campaign(store: Store, campaign_id: str, option: str) -> Lease:
    """Take the campaign's lease (refused while its holder lives) and mark it running
    again, in one transaction; the lease.

    Raises
    ------
    UsageError
        When a live process holds the lease (one line naming it).
    """
    def write() -> Lease:
        lease = take_lease(store, campaign_id, option)
        store.db.execute("update campaigns set status = 'running', finished = null, "
                         "exit_code = null where id = ?", [campaign_id])
        return lease

    refuse_live(store, campaign_id, option)  # at once, without waiting for the lock
    return store.write(write, "the campaign")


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

    store.write(write, "the campaign")


def finish_campaign(store: Store, lease: Lease, status: str, exit_code: int) -> None:
    """Record how the campaign ended and give its lease back, in one transaction."""
    def write() -> None:
        store.db.execute(
            "update campaigns set finished = ?, status = ?, exit_code = ? where id = ?",
            [now(), status, exit_code, lease.campaign_id])
        release_lease(store, lease)

    store.write(write, "the campaign")


def find_campaign(store: Store, given: str, option: str) -> dict[str, Any]:
    """The campaign with this id, unique id prefix or name (the latest run of that name);
    an id or prefix is tried first. ``option`` is the flag it came with, for the message.

    Raises
    ------
    UsageError
        When nothing matches, or a prefix matches several campaigns.
    """
    table = store.db["campaigns"]
    rows = list(table.rows_where("id = ?", [given]))
    if not rows and given:
        rows = list(table.rows_where("id like ? escape '\\'", [like_prefix(given)],
                                     limit=10))
    if len(rows) > 1:
        raise UsageError(f"{option} {given}: ambiguous, matches "
                         f"{', '.join(sorted(r['id'] for r in rows))}; give more characters")
    if not rows:
        rows = list(table.rows_where("name = ?", [given], order_by="started desc", limit=1))
    if not rows:
        raise UsageError(f"{option} {given}: no campaign with this id, id prefix or name in "
                         "the database")
    return rows[0]


def campaign_id_of(store: Store, given: str, option: str) -> str:
    """The id of the campaign ``given`` names (as :func:`find_campaign` takes it), or
    ``given`` itself when runs carry it as their campaign id without a campaign row (runs
    stored under a campaign id by another tool)."""
    try:
        return str(find_campaign(store, given, option)["id"])
    except UsageError:
        if store.db.execute("select 1 from runs where campaign_id = ? limit 1",
                            [given]).fetchone() is None:
            raise
        return given


def unit_rows(store: Store, campaign_id: str) -> list[UnitRow]:
    rows = store.db["campaign_units"].rows_where("campaign_id = ?", [campaign_id])
    return [UnitRow(r["key"], r["case_key"], r["case_id"], r["check_name"], r["position"],
                    r["run_id"], r["error"], r["skipped"], r["seconds"]) for r in rows]


def recorded_seconds(store: Store, keys: Iterable[str]) -> dict[str, float]:
    """How long each of ``keys`` took the last time a campaign of the store ran it
    without an error (a key is the same unit in every campaign), for those any ran."""
    wanted = set(keys)
    rows = store.db.execute("select key, seconds from campaign_units where seconds is not "
                            "null and error is null order by finished").fetchall()
    return {key: float(seconds) for key, seconds in rows if key in wanted}
