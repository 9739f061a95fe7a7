"""Shared fixtures: run the CLI in-process with an isolated results database."""

from __future__ import annotations

import json
import sqlite3
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pytest

if TYPE_CHECKING:
    from nlverify.model.system import System

ROOT = Path(__file__).resolve().parent.parent
SPECS = ROOT / "specs"

CliResult = tuple[int, str, str]
Cli = Callable[..., CliResult]  # the run_cli fixture's type


_SHARED_CACHE = pytest.StashKey[Path]()
_SHARED_RUNS = pytest.StashKey[Path]()
_CATALOG_RUNS = "NLVERIFY_TEST_CATALOG_RUNS"  # the folder of catalog_check's runs


def pytest_configure(config: pytest.Config) -> None:
    """One kernel cache for the whole run, outside the user's home: a model's specialized
    kernel compiled by one test is loaded from disk by the next that simulates it (the
    catalog's models are simulated by a dozen modules). Set here, in the controlling
    process, so that pytest-xdist's workers inherit it; tests that count compiles take
    a fresh one with ``kernel_cache``."""
    import os
    import tempfile

    if "NLVERIFY_CACHE_DIR" not in os.environ:
        folder = tempfile.mkdtemp(prefix="nlverify-test-kernels-")
        os.environ["NLVERIFY_CACHE_DIR"] = folder
        config.stash[_SHARED_CACHE] = Path(folder)
    if _CATALOG_RUNS not in os.environ:  # see catalog_check
        folder = tempfile.mkdtemp(prefix="nlverify-test-catalog-runs-")
        os.environ[_CATALOG_RUNS] = folder
        config.stash[_SHARED_RUNS] = Path(folder)


def pytest_unconfigure(config: pytest.Config) -> None:
    import shutil

    for key in (_SHARED_CACHE, _SHARED_RUNS):
        folder = config.stash.get(key, None)
        if folder is not None:
            shutil.rmtree(folder, ignore_errors=True)


def catalog_check(spec: Path) -> dict[str, Any]:
    """``nlverify check SPEC`` of a catalog spec as written (nothing stored): its exit code
    (``code``, the outcome) and ``results`` as JSON, evidence included. Computed once per
    test session, by whichever test (and xdist worker) asks first, the others waiting on a
    file lock: test_catalog_golden compares these to its goldens and test_montecarlo_catalog
    judges the same run against closed forms and solve_ivp, instead of each running the
    spec again. Each asks for this session's run, so each still fails when it changes."""
    import fcntl
    import os

    from nlverify.app.check import check_spec

    folder = Path(os.environ[_CATALOG_RUNS])
    done = folder / f"{spec.stem}.json"
    with open(folder / f"{spec.stem}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not done.exists():
            run = check_spec(str(spec), db_path="", command="check", store_results=False)
            part = done.with_suffix(".part")
            part.write_text(json.dumps({"code": int(run.outcome),
                                        "results": [r.to_json() for r in run.results]}))
            part.replace(done)
    return dict(json.loads(done.read_text()))


@pytest.fixture(scope="module")
def kernel_cache(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """Generated and compiled kernels go to a fresh directory (one per test module), not
    the run's shared one, for tests that count compiles: use with
    ``pytestmark = pytest.mark.usefixtures("kernel_cache")``."""
    folder = tmp_path_factory.mktemp("kernels")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("NLVERIFY_CACHE_DIR", str(folder))
        yield folder


@pytest.fixture
def tmpfs_mount(tmp_path: Path) -> Iterator[Callable[..., Path]]:
    """A factory of folders on their own tmpfs (``size``, e.g. "1m"; ``readonly``),
    unmounted afterwards; the test is skipped where mounting needs a root this is not."""
    import shutil
    import subprocess

    mounted: list[Path] = []

    def mount(name: str, *, size: str = "4m", readonly: bool = False) -> Path:
        folder = tmp_path / name
        folder.mkdir()
        command = shutil.which("mount")
        options = f"size={size}" + (",ro" if readonly else "")
        if command is None or subprocess.run(
                [command, "-t", "tmpfs", "-o", options, "tmpfs", str(folder)],
                capture_output=True, check=False).returncode != 0:
            pytest.skip("cannot mount a tmpfs here (needs root and mount)")
        mounted.append(folder)
        return folder

    yield mount
    for folder in mounted:
        subprocess.run(["umount", "-l", str(folder)], check=False)


@pytest.fixture
def db_path(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    path = tmp_path / "results.db"
    monkeypatch.setenv("NLVERIFY_DB", str(path))
    monkeypatch.setenv("COLUMNS", "200")
    return path


@pytest.fixture
def run_cli(db_path: Path, capsys: pytest.CaptureFixture[str]) -> Callable[..., CliResult]:
    """Run ``nlverify ARGS`` through the real entry point; returns (exit code, out, err)."""
    from nlverify.cli import main

    def invoke(*args: str) -> CliResult:
        capsys.readouterr()
        try:
            main(list(args))
            code = 0
        except SystemExit as exc:
            code = int(exc.code or 0)
        out, err = capsys.readouterr()
        return code, out, err

    return invoke


def in_a_fresh_process(*args: str, env: dict[str, str] | None = None
                       ) -> tuple[int, str, set[str]]:
    """``nlverify ARGS`` in a new interpreter with this checkout first on the path (an
    import made by an earlier test would hide one here): its exit code, its output, and
    the modules it imported. ``env`` is added to the environment."""
    import os
    import subprocess
    import sys

    program = ("import json, sys\n"
               "from nlverify.cli import main\n"
               "code = 0\n"
               "try:\n    main(sys.argv[1:])\n"
               "except SystemExit as exc:\n    code = exc.code or 0\n"
               "print(json.dumps([code, sorted(sys.modules)]))\n")
    environment = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(ROOT), os.environ.get("PYTHONPATH", "")]), **(env or {})}
    done = subprocess.run([sys.executable, "-c", program, *args], cwd=ROOT, env=environment,
                          capture_output=True, text=True, check=True, timeout=120)
    *out, last = done.stdout.splitlines()
    code, modules = json.loads(last)
    return code, "\n".join(out), set(modules)


def example11_spec(name: str, *, header: str = "", u2_bound: str = "1.0",
                   checks: str = "[structure]", tail: str = "") -> str:
    """The report's Example 11 (undo of F = (.)^2 with C_P = 1) as spec text.

    Written here rather than read from specs/ so that the line numbers tests point at stay
    fixed; ``header`` goes after the name, ``tail`` at the end.
    """
    return (f"nlverify: 1\nname: {name}\n{header}"
            "plant:\n  class: L\n  output: [y]\n  M: identity\n"
            "  P: {tf: {num: [1], den: [1, 0]}}\n  F: [\"y**2\"]\n"
            "controller:\n  undo:\n    C_P: {gain: 1}\n"
            f"disturbances:\n  u1: {{bound: 1.0}}\n  u2: {{bound: {u2_bound}}}\n"
            f"checks: {checks}\n{tail}")


def stored_results(db_path: Path, run_id: str, check: str) -> list[dict[str, object]]:
    """The stored results of one check of a run, in order, with metrics and evidence."""
    with sqlite3.connect(db_path) as conn:
        rows = conn.execute("select target, verdict, metrics, evidence from check_results "
                            "where run_id = ? and check_name = ? order by position",
                            [run_id, check]).fetchall()
    return [{"target": t, "verdict": v, "metrics": json.loads(m), "evidence": json.loads(e)}
            for t, v, m, e in rows]


def system_of(path: str | Path) -> System:
    """The built system of a spec file (load, validate, build)."""
    from nlverify.model.build import build_system
    from nlverify.spec.load import load_spec_file

    return build_system(load_spec_file(path))
