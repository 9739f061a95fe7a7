"""When the store fails the result does not: verdicts printed (and --json written) before
the error, exit 4; an existing database in a read-only folder is named as such."""

from __future__ import annotations

import contextlib
import json
import sqlite3
import subprocess
from collections.abc import Callable
from pathlib import Path

import pytest

from tests.conftest import ROOT, SPECS, Cli

EX11 = str(SPECS / "example11.yaml")
CAMPAIGNS = ROOT / "campaigns"


@pytest.fixture
def tmpfs(tmpfs_mount: Callable[..., Path]) -> Path:
    """A small tmpfs (1 MiB) to fill."""
    return tmpfs_mount("small", size="1m")


def _fill(folder: Path) -> None:
    """Take the rest of the file system's space (a full one refuses even the file)."""
    with contextlib.suppress(OSError), (folder / "ballast").open("wb") as fh:
        while True:
            fh.write(b"\0" * 4096)
            fh.flush()


def test_a_full_disk_still_prints_the_verdicts_then_exit_4(run_cli: Cli, tmpfs: Path
                                                           ) -> None:
    db = str(tmpfs / "runs.db")
    code, _, err = run_cli("check", EX11, "--only", "structure", "--db", db)
    assert code == 0, err  # the store exists, with its schema and one run
    # A reader in a transaction keeps the WAL from being reused (and its -shm file in
    # place, so the read-only probe before the run passes): the next write must grow the
    # WAL, on a full disk.
    reader = sqlite3.connect(db)
    reader.execute("begin")
    reader.execute("select count(*) from runs").fetchone()
    _fill(tmpfs)
    code, out, err = run_cli("check", EX11, "--only", "structure", "--db", db)
    assert code == 4, err
    assert "structure" in out and "proved" in out and "not stored" in out
    assert "cannot write the run" in err and "not stored" in err
    assert f"the disk holding {db} is full" in err  # not only SQLite's "disk I/O error"
    assert len(err.strip().splitlines()) == 1
    code, out, _ = run_cli("check", EX11, "--only", "structure", "--db", db, "--json")
    data = json.loads(out)  # one JSON object: the verdicts and the store's error
    assert code == 4 and data["exit_code"] == 4 and data["run_id"] is None
    assert data["design_verdict"] == "proved" and "cannot write" in \
        data["store_error"]["message"]
    reader.close()
    with sqlite3.connect(db) as conn:  # nothing of the failed runs was kept
        assert conn.execute("select count(*) from runs").fetchone() == (1,)


def test_an_existing_database_in_a_read_only_folder_is_named_so(run_cli: Cli, tmpfs: Path
                                                                ) -> None:
    db = str(tmpfs / "runs.db")
    code, _, _ = run_cli("check", EX11, "--only", "structure", "--db", db)
    assert code == 0
    subprocess.run(["mount", "-o", "remount,ro", str(tmpfs)], check=True)
    code, out, err = run_cli("check", EX11, "--only", "structure", "--db", db)
    assert code == 2 and out == ""
    assert f"the folder {tmpfs} is read-only" in err and "not a usable" not in err
    code, out, err = run_cli("campaign", str(CAMPAIGNS / "benchmark.yaml"), "--db", db)
    assert code == 2 and f"the folder {tmpfs} is read-only" in err  # before any unit runs
    code, out, _ = run_cli("results", "list", "--db", db, "--json")  # still readable
    assert code == 0 and len(json.loads(out)["runs"]) == 1
