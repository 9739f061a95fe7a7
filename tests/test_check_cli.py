"""`nlverify check` end to end: verdict table, JSON object, the stored run."""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path

from tests.conftest import SPECS


def test_check_example11_json_prints_the_run_and_stores_it(run_cli, db_path: Path) -> None:
    code, out, _ = run_cli("check", str(SPECS / "example11.yaml"), "--json")
    data = json.loads(out)
    assert set(data) >= {"run_id", "spec", "verdict", "checks"}
    assert data["spec"]["name"] == "example11"
    assert len(data["spec"]["hash"]) == 64
    for item in data["checks"]:
        assert set(item) >= {"check", "target", "verdict", "summary", "metrics"}
    with sqlite3.connect(db_path) as conn:
        runs = conn.execute("select id, status, exit_code from runs").fetchall()
        specs = conn.execute("select hash from specs").fetchall()
    assert runs == [(data["run_id"], data["verdict"], code)]
    assert specs == [(data["spec"]["hash"],)]
