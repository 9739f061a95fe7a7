"""Store safety: whatever goes wrong during a run, the database stays byte-for-byte as it
was; a bad ``--db`` is one clear line, exit 2, before anything runs, and nothing changes.

Tests run as root here, which passes file permission bits; "unwritable" is therefore
tested as a file in a folder that does not exist and under a regular file (both refused
for root too), plus a read-only folder when not root.
"""

from __future__ import annotations

import contextlib
import os
import sqlite3
from pathlib import Path

import pytest
import sqlite_utils

from nlverify.checks import registry
from nlverify.errors import SolverError
from nlverify.spec.options import CheckOptions
from nlverify.verdicts import CheckResult, Verdict
from tests.conftest import example11_spec

SPEC = example11_spec("store-safety", checks="CHECKS")


class _Exploding:
    """A test-only check that reports progress, then fails midway through its run."""

    name = "explode"
    description = "raises midway (test only)"
    Options = CheckOptions

    def __init__(self, error: BaseException) -> None:
        self.error = error
        self.started = False

    def accepts(self, system: object, options: object) -> str | None:
        return None

    def run(self, system: object, options: object, context: registry.RunContext
            ) -> list[CheckResult]:
        self.started = True
        context.progress("halfway", 0.5)
        partial = [CheckResult("explode", "first", Verdict.PROVED, "computed before the error")]
        if partial:
            raise self.error
        return partial


def _spec(tmp_path: Path, checks: str = "[structure]", name: str = "s.yaml") -> str:
    path = tmp_path / name
    path.write_text(SPEC.replace("CHECKS", checks))
    return str(path)


def _snapshot(db: Path) -> dict[str, bytes]:
    """The database's files by name, with their bytes: the main file and a -wal holding
    frames. An empty -wal and the -shm (the WAL's index, rebuilt from the -wal) hold no
    data; they come and go as connections open and close."""
    files = {p.name: p.read_bytes() for p in sorted(db.parent.glob(db.name + "*"))}
    return {name: data for name, data in files.items()
            if not name.endswith("-shm") and not (name.endswith("-wal") and not data)}


@pytest.fixture
def stored(run_cli, tmp_path: Path, db_path: Path) -> dict[str, bytes]:
    """A database holding one earlier run, and its snapshot."""
    code, _, err = run_cli("check", _spec(tmp_path, name="earlier.yaml"))
    assert code == 0, err
    # closed before the snapshot: a connection left open keeps the -wal and -shm files,
    # which its closing later (whenever it is collected) would delete
    with contextlib.closing(sqlite3.connect(db_path)) as conn:
        assert conn.execute("select count(*) from runs").fetchone() == (1,)
    return _snapshot(db_path)


def _explode(monkeypatch: pytest.MonkeyPatch, error: BaseException) -> _Exploding:
    check = _Exploding(error)
    registry.load_all()
    monkeypatch.setitem(registry._CHECKS, "explode", check)
    return check


def test_bad_spec_leaves_the_database_as_it_was(run_cli, tmp_path: Path, db_path: Path,
                                                stored: dict[str, bytes]) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(SPEC.replace("CHECKS", "[structure]").replace("y**2", "y**"))
    code, _, err = run_cli("check", str(bad))
    assert code == 2 and err.count("\n") == 1
    assert _snapshot(db_path) == stored


@pytest.mark.parametrize(("error", "exit_code"), [
    (RuntimeError("boom"), 4), (SolverError("the solver crashed"), 4),
    (KeyboardInterrupt(), 130),
])
def test_an_error_inside_a_check_writes_nothing(run_cli, tmp_path: Path, db_path: Path,
                                                stored: dict[str, bytes],
                                                monkeypatch: pytest.MonkeyPatch,
                                                error: BaseException, exit_code: int) -> None:
    check = _explode(monkeypatch, error)
    # structure runs to completion first, so the failing check is midway through the run.
    code, _, err = run_cli("check", _spec(tmp_path, "[structure, explode]"))
    assert check.started
    assert code == exit_code
    assert err.strip().count("\n") == 0  # one line (click starts a ^C with a newline)
    assert _snapshot(db_path) == stored


def test_an_error_inside_a_check_does_not_even_create_the_database(
        run_cli, tmp_path: Path, db_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    _explode(monkeypatch, RuntimeError("boom"))
    code, _, _ = run_cli("check", _spec(tmp_path, "[structure, explode]"))
    assert code == 4
    assert list(tmp_path.glob(db_path.name + "*")) == []


def test_a_failure_while_writing_rolls_the_whole_run_back(
        run_cli, tmp_path: Path, db_path: Path, stored: dict[str, bytes],
        monkeypatch: pytest.MonkeyPatch) -> None:
    # The spec row and the run row are inserted first; the check rows then fail. Without
    # one enclosing transaction sqlite-utils would already have committed the first two.
    original = sqlite_utils.db.Table.insert_all

    def failing(self: sqlite_utils.db.Table, *args: object, **kwargs: object) -> object:
        if self.name == "check_results":
            raise sqlite3.OperationalError("disk I/O error (simulated)")
        return original(self, *args, **kwargs)

    monkeypatch.setattr(sqlite_utils.db.Table, "insert_all", failing)
    new_spec = _spec(tmp_path, "[structure]", name="new.yaml")
    Path(new_spec).write_text(Path(new_spec).read_text().replace("bound: 1.0}\nchecks",
                                                                 "bound: 2.0}\nchecks"))
    code, _, err = run_cli("check", new_spec)
    assert code == 4 and "simulated" in err
    assert _snapshot(db_path) == stored


def test_a_bad_db_is_refused_before_any_check_runs(run_cli, tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    check = _explode(monkeypatch, RuntimeError("must not run"))
    code, _, err = run_cli("check", _spec(tmp_path, "[explode]"), "--db", str(tmp_path))
    assert code == 2 and "is a directory" in err
    assert not check.started


def _refused(run_cli, tmp_path: Path, db: Path, words: str) -> None:
    code, out, err = run_cli("check", _spec(tmp_path), "--db", str(db))
    assert code == 2, (out, err)
    assert err.count("\n") == 1 and err.startswith(f"error: --db {db}: ")
    assert words in err


def test_db_naming_a_directory(run_cli, tmp_path: Path) -> None:
    folder = tmp_path / "results"
    folder.mkdir()
    _refused(run_cli, tmp_path, folder, "is a directory")
    assert list(folder.iterdir()) == []


@pytest.mark.parametrize("content", [
    b"name,verdict\nexample11,falsified\n",  # a CSV someone pointed --db at
    b"SQLite format 3\x00" + b"\xde\xad\xbe\xef" * 64,  # the right magic, damaged inside
])
def test_db_naming_a_file_that_is_not_a_database(run_cli, tmp_path: Path,
                                                 content: bytes) -> None:
    target = tmp_path / "notes.db"
    target.write_bytes(content)
    before = os.stat(target)
    _refused(run_cli, tmp_path, target, "SQLite database")
    assert target.read_bytes() == content
    assert os.stat(target).st_mtime_ns == before.st_mtime_ns
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.db", "s.yaml"]


def test_db_in_a_folder_that_does_not_exist(run_cli, tmp_path: Path) -> None:
    _refused(run_cli, tmp_path, tmp_path / "missing" / "r.db", "does not exist")
    assert not (tmp_path / "missing").exists()


def test_db_under_a_regular_file(run_cli, tmp_path: Path) -> None:
    blocker = tmp_path / "plain.txt"
    blocker.write_text("not a folder\n")
    _refused(run_cli, tmp_path, blocker / "r.db", "is not a folder")
    assert blocker.read_text() == "not a folder\n"


def test_db_naming_a_fifo(run_cli, tmp_path: Path) -> None:
    fifo = tmp_path / "pipe.db"
    os.mkfifo(fifo)  # opening it would block: it must be refused before it is opened
    _refused(run_cli, tmp_path, fifo, "not a regular file")


def test_db_in_a_read_only_folder(run_cli, tmp_path: Path, tmpfs_mount) -> None:
    if os.geteuid() == 0:  # root writes into a folder without write bits: mount it read-only
        _refused(run_cli, tmp_path, tmpfs_mount("ro", readonly=True) / "r.db", "not writable")
        return
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        _refused(run_cli, tmp_path, folder / "r.db", "not writable")
    finally:
        folder.chmod(0o755)
