"""Campaigns as CI runs them: concurrent writers on one database, one runner per campaign
(the lease), SIGTERM, exact reproduce commands and refusals that write nothing.

The design is the report's §2.6.3 Example 2 (tests/test_campaign_run.py): y' = y^3 + u with
u = -alpha y_hat - beta y_hat^3; its structure check is fast, so many units are cheap.
"""

from __future__ import annotations

import contextlib
import io
import multiprocessing
import os
import sqlite3
from pathlib import Path
from typing import Any

import pytest

from tests.test_campaign_run import SPEC

TRIALS = 20
BETAS = "[1.0, 2.0, 3.0, 4.0]"


def tiny_campaign(folder: Path, name: str = "tiny", betas: str = BETAS,
                  checks: str = "[structure]", extra: str = "") -> Path:
    """A campaign of the cubic spec's ``checks`` at each beta (one unit per check)."""
    (folder / "cubic.yaml").write_text(SPEC)
    path = folder / f"{name}.yaml"
    path.write_text(f"nlverify: 1\ncampaign: {name}\nspecs:\n  - path: cubic.yaml\n"
                    f"    checks: {checks}\n    grid: {{axes: {{beta: {betas}}}}}\n{extra}")
    return path


def _main(args: list[str]) -> tuple[int, str]:
    """``nlverify ARGS`` in this process: its exit code and stderr."""
    from nlverify.cli import main

    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        try:
            main(args)
            code = 0
        except SystemExit as exc:
            code = int(exc.code or 0)
    return code, err.getvalue()


def _writer(args: list[list[str]], barrier: Any, results: Any) -> None:
    # One process per writer, started once: each trial begins for all four together at
    # the barrier (a process start costs seconds; the trials must not).
    for trial, argv in enumerate(args):
        barrier.wait(timeout=120)
        results.put((trial, argv[0], *_main(argv)))


@pytest.mark.slow
def test_four_concurrent_writers_never_fail_and_store_every_unit_once(tmp_path: Path
                                                                      ) -> None:
    campaigns = [tiny_campaign(tmp_path, name) for name in ("first", "second")]
    spec = str(tmp_path / "cubic.yaml")
    dbs = [str(tmp_path / f"trial{t}.db") for t in range(TRIALS)]
    roles = [[["campaign", str(c), "--executor", "serial", "--db", db] for db in dbs]
             for c in campaigns]
    roles += [[["check", spec, "--only", "structure", "--set", f"beta={b}", "--db", db]
               for db in dbs] for b in (5, 6)]
    context = multiprocessing.get_context("spawn")
    barrier, results = context.Barrier(len(roles)), context.Queue()
    workers = [context.Process(target=_writer, args=(r, barrier, results)) for r in roles]
    for w in workers:
        w.start()
    outcomes = [results.get(timeout=300) for _ in range(TRIALS * len(roles))]
    for w in workers:
        w.join(timeout=60)
    failures = [o for o in outcomes if o[2] != 0]
    assert not failures, failures[:3]
    for db in dbs:
        with sqlite3.connect(db) as conn:
            assert conn.execute("select count(*), min(status) from campaigns").fetchone() == (
                2, "passed")
            units = conn.execute("select count(*), count(distinct campaign_id || key), "
                                 "count(run_id) from campaign_units").fetchone()
            assert units == (8, 8, 8)
            runs = conn.execute("select count(*), count(campaign_id) from runs").fetchone()
            assert runs == (10, 8)  # 8 units and the two checks, each once
            assert conn.execute("pragma integrity_check").fetchone()[0] == "ok"
    assert os.path.exists(dbs[0])
