"""`nlverify query`: read-only SQL on the results database; writes refused with exit 2."""

from __future__ import annotations

import json
import sqlite3
from collections.abc import Callable
from pathlib import Path

import pytest

from tests.conftest import SPECS, Cli


@pytest.fixture
def stored(run_cli: Cli, db_path: Path) -> Path:
    code, _, err = run_cli("check", str(SPECS / "example11.yaml"), "--only", "structure")
    assert code == 0, err
    return db_path


def test_query_prints_rows_and_json(run_cli: Cli, stored: Path) -> None:
    code, out, err = run_cli("query", "select spec_name, count(*) as n from runs group by 1")
    assert code == 0, err
    assert "example11" in out and "1 row" in out
    code, out, _ = run_cli("query", "select spec_name from runs where spec_name = ?", "-p",
                           "example11", "--json")
    assert code == 0
    assert json.loads(out) == {"columns": ["spec_name"], "rows": [{"spec_name": "example11"}]}


@pytest.mark.parametrize("sql", [
    "delete from runs",
    "insert into specs (hash) values ('x')",
    "update runs set exit_code = 0",
    "drop table runs",
    "create table evil (x)",
    "attach database 'other.db' as other",
    "pragma journal_mode = delete",
    "with r as (select id from runs) delete from runs where id in r",
])
def test_query_refuses_every_write(run_cli: Cli, stored: Path, sql: str) -> None:
    before = stored.read_bytes()
    with sqlite3.connect(stored) as conn:
        counts = [conn.execute(f"select count(*) from {t}").fetchone()[0]
                  for t in ("runs", "specs", "check_results")]
    code, out, err = run_cli("query", sql)
    assert code == 2
    assert "statement refused" in err and "read-only" in err and len(err.splitlines()) == 1
    assert not (stored.parent / "other.db").exists()
    with sqlite3.connect(stored) as conn:
        assert [conn.execute(f"select count(*) from {t}").fetchone()[0]
                for t in ("runs", "specs", "check_results")] == counts
        assert conn.execute("select name from sqlite_master where name = 'evil'"
                            ).fetchone() is None
    assert stored.read_bytes() == before


def test_query_errors_are_one_line(run_cli: Cli, stored: Path, tmp_path: Path) -> None:
    code, _, err = run_cli("query", "selec 1")
    assert code == 2 and "syntax error" in err
    code, _, err = run_cli("query", "select 1; select 2")
    assert code == 2 and "one statement" in err
    code, _, err = run_cli("query", "select 1", "--db", str(tmp_path / "none.db"))
    assert code == 2 and "no results database" in err
    assert not (tmp_path / "none.db").exists()


def test_tables_are_not_cut_off_a_terminal(run_cli: Cli, monkeypatch: pytest.MonkeyPatch
                                           ) -> None:
    # A CI log: stdout is not a terminal and $COLUMNS is not set.
    monkeypatch.delenv("COLUMNS")
    code, out, _ = run_cli("specs")
    assert code == 0
    lines = out.splitlines()
    for name in ("specs/appendixA-observer-x.yaml", "specs/appendixA-observer-xi.yaml",
                 "specs/appendixC-discrete-model-follower.yaml"):
        assert sum(name in line for line in lines) == 1, name


def test_query_reads_a_database_on_a_read_only_mount(run_cli: Cli, stored: Path,
                                                     tmpfs_mount: Callable[..., Path]) -> None:
    import shutil
    import subprocess

    readonly_mount = tmpfs_mount("archive")
    shutil.copy(stored, readonly_mount / "archived.db")
    subprocess.run(["mount", "-o", "remount,ro", str(readonly_mount)], check=True)
    code, out, err = run_cli("query", "select spec_name from runs", "--db",
                             str(readonly_mount / "archived.db"), "--json")
    assert code == 0, err
    assert json.loads(out)["rows"] == [{"spec_name": "example11"}]
    archived = str(readonly_mount / "archived.db")
    code, out, err = run_cli("results", "list", "--db", archived, "--json")
    assert code == 0, err
    (run,) = json.loads(out)["runs"]
    code, _, err = run_cli("results", "show", run["id"][:4], "--db", archived)
    assert code == 0, err
    code, _, err = run_cli("replay", run["id"], "--db", archived)
    assert code == 2 and "stored no montecarlo cases" in err  # it was read
