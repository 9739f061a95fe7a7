"""One home per store column: the dataclass of a ``runs`` row, the live schema, the
schema's descriptions (``nlverify results schema``) and docs/store.md name the same
columns, and a record written is the record read back."""

from __future__ import annotations

import dataclasses
import re

from nlverify.store.db import RunRecord, Store, StoredRun, now
from nlverify.store.queries import TABLES
from nlverify.verdicts import CheckResult, Expectation, Outcome, Verdict
from tests.conftest import ROOT


def _documented(table: str) -> set[str]:
    """The columns docs/store.md lists for ``table`` (its rows up to the next table)."""
    columns: set[str] = set()
    current = None
    for line in (ROOT / "docs" / "store.md").read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) < 3 or not line.startswith("|"):
            continue
        if cells[0]:
            current = cells[0].strip("`")
        if current == table:
            columns |= set(re.findall(r"`([a-z_]+)`", cells[1]))
    return columns


def test_runs_columns_agree_everywhere() -> None:
    fields = {f.name for f in dataclasses.fields(StoredRun)}
    store = Store.open(":memory:")
    live = set(store.db["runs"].columns_dict)
    store.close()
    assert fields == live
    assert set(TABLES["runs"][1]) == live
    assert _documented("runs") == live
    # the record written adds exactly the spec text (stored in specs), nothing else
    assert {f.name for f in dataclasses.fields(RunRecord)} - fields == {"spec_text"}


def test_a_run_reads_back_as_written() -> None:
    result = CheckResult("structure", "loop", Verdict.PROVED, "stable", {})
    expectation = Expectation(key="structure", expected=Verdict.PROVED, actual=Verdict.PROVED)
    record = RunRecord.of(spec_hash="h" * 64, spec_name="s", spec_text="name: s\n",
                          spec_path="s.yaml", command="nlverify check s.yaml", started=now(),
                          finished=now(), outcome=Outcome.PASSED, seed=7, results=[result],
                          expectations=[expectation], overrides={"u2.bound": 0.4},
                          resolved={"checks": {"structure": {}}}, campaign_id=None)
    store = Store.open(":memory:")
    store.write_run(record, [result])
    stored = store.run(record.id)
    store.close()
    assert stored is not None
    written = StoredRun(**{f.name: getattr(record, f.name) for f in dataclasses.fields(StoredRun)})
    assert stored == written and stored.to_json() == written.to_json()
    assert stored.expectations == [expectation]
    assert stored.expectations_met is True and stored.design_verdict == "proved"
