"""Campaigns as CI runs them: concurrent writers on one database, one runner per campaign
(the lease), SIGTERM, exact reproduce commands and refusals that write nothing.

The design is the report's §2.6.3 Example 2 (tests/test_campaign_run.py): y' = y^3 + u with
u = -alpha y_hat - beta y_hat^3; its structure check is fast, so many units are cheap.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import io
import json
import multiprocessing
import os
import shlex
import signal
import socket
import sqlite3
import subprocess
import time
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import pytest

from nlverify.store.lease import STALE_S
from tests.test_campaign_run import SPEC, _cli, _done, _env

TRIALS = 20
BETAS = "[1.0, 2.0]"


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
            assert units == (4, 4, 4)
            runs = conn.execute("select count(*), count(campaign_id) from runs").fetchone()
            assert runs == (6, 4)  # 4 units and the two checks, each once
            assert conn.execute("pragma integrity_check").fetchone()[0] == "ok"
    assert os.path.exists(dbs[0])


# ---------------------------------------------------------------------------------------
# One runner per campaign (the lease), SIGTERM, and workers that die with the campaign.

# Five montecarlo units of a second or more on one worker: once one is stored, the
# others are still to come, so the campaign is running when the test acts on it.
MONTECARLO_BETAS = "[2.0, 3.0, 4.0, 5.0, 6.0]"
MONTECARLO_OPTIONS = "    options: {montecarlo: {samples: 2, horizon: 2}}\n"


def _children(pid: int) -> list[int]:
    """The pids whose parent is ``pid`` (from /proc)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        with contextlib.suppress(OSError):
            fields = stat.read_text().rpartition(")")[2].split()
            if int(fields[1]) == pid:
                out.append(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    """Whether the process runs (a zombie waiting to be reaped does not)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0]
    except OSError:
        return False
    return state != "Z"


def _start(args: list[str], db: Path) -> tuple[subprocess.Popen[str], list[int]]:
    """The campaign started as a real process, once one more unit is stored: the
    process and its pool worker."""
    before = _done(db)
    proc = subprocess.Popen(_cli(*args), env=_env(), stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.monotonic() + 180
    while _done(db) <= before and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert proc.poll() is None, "the campaign ended before the test could act"
    workers = [p for p in _children(proc.pid) if "spawn_main" in
               Path(f"/proc/{p}/cmdline").read_text(errors="replace")]
    assert len(workers) == 1
    return proc, workers


def _alive_after(pids: list[int], seconds: float) -> list[int]:
    """The pids still alive after ``seconds``."""
    time.sleep(seconds)
    return [p for p in pids if _alive(p)]


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")
def test_lease_refuses_a_second_runner_kill_9_is_taken_over_and_sigterm_exits_143(
        run_cli, tmp_path: Path) -> None:
    path = tiny_campaign(tmp_path, "mc", MONTECARLO_BETAS, "[montecarlo]", MONTECARLO_OPTIONS)
    db = tmp_path / "mc.db"
    args = ["campaign", str(path), "--db", str(db), "--workers", "1"]
    proc, workers = _start(args, db)
    with sqlite3.connect(db) as conn:
        (campaign_id,), = conn.execute("select id from campaigns").fetchall()
    try:
        # stopped, it commits nothing more, and its pid (and its lease) stays alive
        os.kill(proc.pid, signal.SIGSTOP)
        code, _, err = run_cli(*args, "--resume", campaign_id[:5])
        assert code == 2, err
        assert err.strip().count("\n") == 0 and f"pid {proc.pid} on " in err, err
        assert f"campaign {campaign_id} is running" in err
        with sqlite3.connect(db) as conn:
            assert conn.execute("select pid from campaign_leases").fetchall() == [(proc.pid,)]
    finally:
        os.kill(proc.pid, signal.SIGKILL)  # the campaign process only, not its workers
        proc.communicate(timeout=60)
    assert _alive_after(workers, 2.0) == []  # they die with their parent
    # the dead holder's lease is taken over; SIGTERM (a CI job cancelled) stops it
    proc, workers = _start([*args, "--resume", campaign_id], db)
    os.kill(proc.pid, signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    line = err.strip().splitlines()[-1]
    assert "terminated (SIGTERM)" in line and "units are stored" in line
    assert line.partition("finish with ")[2] == (
        f"nlverify campaign {path} --db {db} --resume {campaign_id}")
    with sqlite3.connect(db) as conn:
        assert conn.execute("select status, exit_code from campaigns").fetchone() == (
            "interrupted", 143)
        assert conn.execute("select count(*) from campaign_leases").fetchone() == (0,)
    assert _alive_after(workers, 2.0) == []
    code, out, err = run_cli(*args[:-2], "--executor", "serial", "--resume", campaign_id,
                             "--json")
    assert code == 0, err
    assert json.loads(out)["units"] == 5 and 1 <= json.loads(out)["units_run"] <= 3
    with sqlite3.connect(db) as conn:
        units = conn.execute("select count(*), count(run_id) from campaign_units").fetchone()
        runs = conn.execute("select count(*) from runs").fetchone()[0]
        leases = conn.execute("select count(*) from campaign_leases").fetchone()[0]
        status = conn.execute("select status, exit_code from campaigns").fetchone()
    assert units == (5, 5) and runs == 5 and leases == 0 and status == ("passed", 0)


def test_a_lease_is_live_by_its_pid_on_this_host_and_by_its_heartbeat_elsewhere(
        run_cli, tmp_path: Path) -> None:
    path = tiny_campaign(tmp_path, betas="[1.0]")
    db = tmp_path / "l.db"
    code, out, err = run_cli("campaign", str(path), "--db", str(db), "--executor", "serial",
                             "--json")
    assert code == 0, err
    campaign_id = json.loads(out)["campaign_id"]
    finished = subprocess.Popen(["true"])
    finished.wait()  # reaped: its pid is no process's now
    alive = subprocess.Popen(["sleep", "60"])
    here, stale = socket.gethostname(), STALE_S + 5
    try:
        for host, pid, age, refused in (("ci-runner-7", 4242, 0.0, True),
                                        ("ci-runner-7", 4242, stale, False),
                                        (here, alive.pid, stale, True),
                                        (here, finished.pid, 0.0, False)):
            stamp = (dt.datetime.now(dt.UTC) - dt.timedelta(seconds=age)).isoformat()
            with sqlite3.connect(db) as conn:
                conn.execute("insert or replace into campaign_leases values (?, ?, ?, ?, ?)",
                             [campaign_id, pid, host, stamp, stamp])
            code, _, err = run_cli("campaign", str(path), "--db", str(db), "--executor",
                                   "serial", "--resume", "tiny")
            if refused:
                assert code == 2 and f"pid {pid} on {host}" in err, (host, age, err)
                assert err.strip().count("\n") == 0
            else:
                assert code == 0, (host, age, err)
                with sqlite3.connect(db) as conn:  # given back when the campaign ended
                    assert conn.execute("select count(*) from campaign_leases"
                                        ).fetchone() == (0,)
    finally:
        alive.kill()
        alive.wait()


# ---------------------------------------------------------------------------------------
# The JUnit reproduce commands rebuild the exact unit.


@pytest.mark.slow
def test_each_junit_reproduce_command_recomputes_the_stored_metrics_bit_for_bit(
        run_cli, tmp_path: Path) -> None:
    # a dotted --set axis, an entry option and an option axis; every case fails its
    # expectation (montecarlo never proves), so each lists its reproduce commands
    path = tiny_campaign(tmp_path, "repro", "[1.0, 2.0]", "[structure, montecarlo]",
                         "    options: {montecarlo: {samples: 3, horizon: 2}}\n"
                         "    expect: {montecarlo: proved}\n")
    path.write_text(path.read_text().replace(
        "grid: {axes: {beta: [1.0, 2.0]}}",
        "grid: {mode: zip, axes: {beta: [1.0, 2.0], u2.initial_bound: [4.5, 0.3], "
        "montecarlo.optimizer_iterations: [1, 2]}}"))
    db, junit = tmp_path / "c.db", tmp_path / "j.xml"
    code, _, err = run_cli("campaign", str(path), "--db", str(db), "--junit", str(junit),
                           "--executor", "serial")
    assert code == 1, err
    commands = [line.strip() for failure in ET.parse(junit).getroot().iter("failure")
                for line in (failure.text or "").splitlines()
                if line.strip().startswith("nlverify check")]
    assert len(commands) == 4  # 2 cases x 2 checks
    assert all("--set u2.initial_bound=" in c and "--seed " in c for c in commands)
    assert sum("--option optimizer_iterations=" in c and "--option samples=3" in c
               for c in commands) == 2
    with sqlite3.connect(db) as conn:
        stored = {row[:3]: row[3:] for row in conn.execute(
            "select u.case_id, r.check_name, r.target, r.verdict, r.metrics "
            "from campaign_units u join check_results r on r.run_id = u.run_id")}
    again = tmp_path / "again.db"
    for command in commands:
        code, out, err = run_cli(*shlex.split(command)[1:], "--db", str(again), "--json")
        assert code in (0, 1), err
    with sqlite3.connect(again) as conn:
        rows = conn.execute("select run.overrides, r.check_name, r.target, r.verdict, "
                            "r.metrics from runs run join check_results r on r.run_id = run.id"
                            ).fetchall()
    recomputed = {}
    for overrides, check, target, verdict, metrics in rows:
        values = json.loads(overrides)
        case = (f"cubic[beta={values['beta']:g},u2.initial_bound="
                f"{values['u2.initial_bound']:g},montecarlo.optimizer_iterations="
                f"{1 if values['beta'] == 1 else 2}]")
        recomputed[(case, check, target)] = (verdict, metrics)
    assert len(stored) >= 4 and recomputed == stored  # the stored metrics' text: bit for bit
    verdicts = {v[0] for v in stored.values()}
    assert "falsified" in verdicts and "no_counterexample" in verdicts


# ---------------------------------------------------------------------------------------
# Refused up front, with nothing written; campaign ids, prefixes and names.


def _files(folder: Path) -> set[str]:
    return {p.name for p in folder.iterdir()}


@pytest.mark.parametrize(("extra", "args", "message"), [
    ("", ["--resume", "feedfacecafe"], "no such campaign"),
    ("    chunk: 1\n    options: {montecarlo: {samples: 1000000}}\n", [],
     "more than 100000 work units"),
])
def test_refusals_exit_2_with_one_line_and_create_no_file(run_cli, tmp_path: Path, extra: str,
                                                          args: list[str], message: str
                                                          ) -> None:
    path = tiny_campaign(tmp_path, checks="[structure, montecarlo]", extra=extra)
    before = _files(tmp_path)
    clock = time.perf_counter()
    code, _, err = run_cli("campaign", str(path), "--db", str(tmp_path / "r.db"), *args)
    assert code == 2 and message in err and err.strip().count("\n") == 0, err
    assert time.perf_counter() - clock < 30  # counted, not built
    assert _files(tmp_path) == before


@pytest.mark.parametrize(("text", "message"), [
    ("", "the file is empty; a campaign file starts with 'nlverify: 1' and 'campaign: NAME'"),
    ("# nothing yet\n", "a campaign file starts with 'nlverify: 1' and 'campaign: NAME'"),
    ("nlverify: 1\ncampaign: dup\nspecs:\n  - path: cubic.yaml\n"
     "    checks: [structure, montecarlo, structure]\n",
     "specs[0].checks[2]: the check 'structure' is listed twice"),
])
def test_bad_campaign_files_are_refused_and_write_nothing(run_cli, tmp_path: Path, text: str,
                                                          message: str) -> None:
    (tmp_path / "cubic.yaml").write_text(SPEC)
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    before = _files(tmp_path)
    code, _, err = run_cli("campaign", str(path), "--db", str(tmp_path / "r.db"))
    assert code == 2 and message in err and err.strip().count("\n") == 0, err
    assert _files(tmp_path) == before


def test_campaign_ids_are_taken_by_unique_prefix_and_by_name(run_cli, tmp_path: Path) -> None:
    path = tiny_campaign(tmp_path, betas="[1.0]")
    db = tmp_path / "n.db"
    ids = []
    for _ in range(2):
        code, out, err = run_cli("campaign", str(path), "--db", str(db), "--executor",
                                 "serial", "--json")
        assert code == 0, err
        ids.append(json.loads(out)["campaign_id"])
    latest = ids[1]
    for given, expected in ((latest[:6], latest), (ids[0][:6], ids[0]), ("tiny", latest)):
        code, out, err = run_cli("results", "list", "--campaign", given, "--db", str(db),
                                 "--json")
        assert code == 0, err
        assert [r["campaign_id"] for r in json.loads(out)["runs"]] == [expected]
        report = tmp_path / f"{given}.html"
        code, _, err = run_cli("report", "--campaign", given, "--db", str(db), "-o",
                               str(report))
        assert code == 0 and report.is_file(), err
        assert expected in report.read_text()
    code, out, err = run_cli("campaign", str(path), "--db", str(db), "--executor", "serial",
                             "--resume", "tiny", "--json")
    assert code == 0 and json.loads(out)["campaign_id"] == latest, err
    code, _, err = run_cli("results", "list", "--campaign", "nightly", "--db", str(db))
    assert code == 2 and "no campaign with this id, id prefix or name" in err
    common = os.path.commonprefix(ids)
    if common:  # two random ids that share their first digits: the prefix is ambiguous
        code, _, err = run_cli("results", "list", "--campaign", common, "--db", str(db))
        assert code == 2 and "ambiguous" in err


@pytest.mark.parametrize(("args", "message"), [
    (["--option", "samples=3"], "--option sets an option of the --only check"),
    (["--only", "montecarlo", "--option", "samples"], "expected NAME=VALUE"),
    (["--only", "montecarlo", "--option", "samples=NaN"], "not a finite number"),
    (["--seed", "-1"], "--seed"),
])
def test_check_option_and_seed_refuse_bad_values(run_cli, tmp_path: Path, args: list[str],
                                                 message: str) -> None:
    (tmp_path / "cubic.yaml").write_text(SPEC)
    code, _, err = run_cli("check", str(tmp_path / "cubic.yaml"), "--db",
                           str(tmp_path / "r.db"), *args)
    assert code == 2 and message in err and err.strip().count("\n") == 0, err
    assert not (tmp_path / "r.db").exists()
