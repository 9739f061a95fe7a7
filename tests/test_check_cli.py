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


def _example11_with(tmp_path: Path, expect: str) -> str:
    text = (SPECS / "example11.yaml").read_text()
    body = text.split("\nchecks:")[0]
    path = tmp_path / "ex11.yaml"
    path.write_text(body + "\nchecks: [structure]\nexpect:\n" + expect)
    return str(path)


def test_expectation_on_one_target_decides_the_exit_code(run_cli, tmp_path: Path) -> None:
    # S(P, C_P) = 1/s with C_P = 1: the single pole is -1, so the loop is stable.
    held = _example11_with(tmp_path, '  "structure:S(P, C_P)": proved\n')
    code, out, _ = run_cli("check", held, "--json")
    data = json.loads(out)
    assert code == 0
    assert data["expectations"] == [{"key": "structure:S(P, C_P)", "expected": "proved",
                                     "actual": "proved", "met": True}]
    broken = _example11_with(tmp_path, '  "structure:S(P, C_P)": falsified\n')
    code, out, _ = run_cli("check", broken, "--json")
    assert code == 1
    assert json.loads(out)["expectations"][0]["met"] is False


LINEAR_GAIN = """\
nlverify: 1
name: pendulum-pd
plant:
  states: {th: 0.5, om: 0}
  outputs: {th: th, om: om}
  dynamics: {th: "om", om: "-9.81*sin(th) - 0.1*om + u"}
controller:
  gain: [[20, 5]]
checks: [structure, incremental]
"""


def test_a_check_that_does_not_apply_is_reported_as_skipped(run_cli, tmp_path: Path) -> None:
    # A static linear gain and no algebraic map in the design: nothing for incremental.
    path = tmp_path / "pd.yaml"
    path.write_text(LINEAR_GAIN)
    code, out, _ = run_cli("check", str(path), "--json")
    data = json.loads(out)
    assert code == 0
    assert data["skipped"] == ["incremental"]
    assert {c["check"] for c in data["checks"]} == {"structure"}
    code, out, _ = run_cli("check", str(path))
    assert "skipped, not applicable to this design: incremental" in out


def test_incremental_no_store_writes_nothing(run_cli, db_path: Path) -> None:
    code, out, _ = run_cli("incremental", str(SPECS / "example11.yaml"), "--map", "F",
                           "--no-store", "--json")
    assert code == 0
    data = json.loads(out)
    assert data["run_id"] is None
    assert [c["verdict"] for c in data["checks"] if c["target"] == "F"] == ["falsified"]
    assert not db_path.exists()
