"""Running campaigns: identical stored metrics on every executor, resume after SIGKILL,
JUnit structure, exit codes and the shipped catalog campaign.

The design is the report's §2.6.3 Example 2, y' = y^3 + u with u = -alpha y_hat - beta
y_hat^3 on y_hat = y + d, d' = -d, |d(0)| <= 10: beta = 1 escapes for d(0) above 1.6194
(scipy LSODA, rtol 1e-10; the box vertex d(0) = 10 is one), beta > 1 stays bounded for
every d(0) (docs/catalog.md), so the verdicts below come from that analysis.
"""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml

from tests.conftest import ROOT, catalog_check

SPEC = """nlverify: 1
name: cubic
parameters: {alpha: 1.0, beta: 1.0}
plant:
  states: {y: 0}
  inputs: [u]
  outputs: {y: y}
  dynamics: {y: "y**3 + u"}
controller:
  map: "-alpha*y - beta*y**3"
disturbances:
  u2: {dynamics: "-u2", initial_bound: 10.0}
checks:
  structure:
  montecarlo: {samples: 6, horizon: 5, optimizer_iterations: 1,
               optimizer_population: 2}
"""


def make_campaign(tmp_path: Path, betas: str = "[1.0, 2.0]", expect_beta2: str =
                  "no_counterexample") -> Path:
    (tmp_path / "cubic.yaml").write_text(SPEC)
    path = tmp_path / "camp.yaml"
    path.write_text(f"""nlverify: 1
campaign: cubic-grid
seed: 11
specs:
  - path: cubic.yaml
    grid: {{axes: {{beta: {betas}}}}}
    expect: {{structure: proved}}
    metrics: ["montecarlo:loop.samples >= 6"]
    scenarios:
      - when: {{beta: 1.0}}
        expect: {{montecarlo: falsified}}
      - when: {{beta: 2.0}}
        expect: {{montecarlo: {expect_beta2}}}
""")
    return path


def stored(db: Path) -> dict[str, list[tuple[str, str, str]]]:
    """Per unit key: (target, verdict, metrics as stored text) of each result."""
    with sqlite3.connect(db) as conn:
        rows = conn.execute(
            "select u.key, r.target, r.verdict, r.metrics from campaign_units u "
            "join check_results r on r.run_id = u.run_id order by u.key, r.position"
        ).fetchall()
    out: dict[str, list[tuple[str, str, str]]] = {}
    for key, target, verdict, metrics in rows:
        out.setdefault(key, []).append((target, verdict, metrics))
    return out


def integrity(db: Path) -> str:
    with sqlite3.connect(db) as conn:
        return str(conn.execute("pragma integrity_check").fetchone()[0])


@pytest.mark.slow
def test_metrics_are_identical_on_every_executor_and_worker_count(run_cli, tmp_path: Path
                                                                 ) -> None:
    path = make_campaign(tmp_path)
    runs = {}
    for name, flags in (("serial", ["--executor", "serial"]),
                        ("pool1", ["--executor", "local", "--workers", "1"]),
                        ("pool2", ["--executor", "local", "--workers", "2"]),
                        ("dask2", ["--executor", "dask", "--workers", "2"])):
        db = tmp_path / f"{name}.db"
        code, out, err = run_cli("campaign", str(path), "--db", str(db), "--json", *flags)
        assert code == 0, err
        data = json.loads(out)
        assert data["summary"] == {"cases": 2, "passed": 2, "failed": 0, "error": 0}
        assert data["settings"]["executor"] == flags[1]
        runs[name] = stored(db)
        assert integrity(db) == "ok"
    assert len(runs["serial"]) == 4  # 2 cases x (structure, montecarlo)
    for name, units in runs.items():
        assert units == runs["serial"], name  # bit for bit: the stored text
    verdicts = {v for units in runs["serial"].values() for _, v, _ in units}
    assert "falsified" in verdicts and "no_counterexample" in verdicts


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-c", "from nlverify.cli import main; main()", *args]


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(ROOT)}


def _done(db: Path) -> int:
    if not db.exists():
        return 0
    try:
        with sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=5) as conn:
            row = conn.execute("select count(*) from campaign_units where run_id is not null"
                               ).fetchone()
    except sqlite3.OperationalError:  # the tables are not there yet
        return 0
    return int(row[0])


def _default_sigint() -> None:
    # A child inherits an ignored or blocked SIGINT (and Python then installs no Ctrl-C
    # handler): the test process may have either from what ran in it before (under xdist
    # the campaign ignored Ctrl-C); a user's terminal starts the command with neither.
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def _stop_after(args: list[str], db: Path, units: int, how: signal.Signals
                ) -> tuple[int, str]:
    """Start the campaign as a real process and, once ``units`` are stored, SIGKILL it
    with its pool workers, or send it SIGINT (Ctrl-C); its exit code and stderr."""
    proc = subprocess.Popen(_cli(*args), env=_env(), stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=_default_sigint)
    deadline = time.monotonic() + 300
    while _done(db) < units and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert proc.poll() is None, "the campaign ended before it could be stopped"
    if how is signal.SIGKILL:
        os.killpg(proc.pid, signal.SIGKILL)
    else:
        os.kill(proc.pid, how)  # the parent only: it stops its own pool
    _, err = proc.communicate(timeout=300)
    return proc.returncode, err


@pytest.mark.slow
def test_resume_after_sigkill_and_ctrl_c_runs_every_unit_exactly_once(run_cli, tmp_path: Path
                                                                      ) -> None:
    # 12 units: after two kills the Ctrl-C must still find units to run (with two workers
    # a kill lands a unit or two after the count it waited for)
    path = make_campaign(tmp_path, betas="[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]")
    total = 12
    whole = tmp_path / "whole.db"
    code, _, err = run_cli("campaign", str(path), "--db", str(whole), "--executor", "serial")
    assert code == 0, err
    db = tmp_path / "killed.db"
    args = ["campaign", str(path), "--db", str(db), "--workers", "2"]
    _stop_after(args, db, 1, signal.SIGKILL)
    assert integrity(db) == "ok"
    with sqlite3.connect(db) as conn:
        (campaign_id, status), = conn.execute("select id, status from campaigns").fetchall()
    assert status == "running"
    first = _done(db)
    assert 1 <= first < total - 4
    _stop_after([*args, "--resume", campaign_id], db, first + 2, signal.SIGKILL)
    assert integrity(db) == "ok"
    second = _done(db)
    assert first + 2 <= second < total - 1
    # one worker for the Ctrl-C: the next unit has just started when the signal lands
    # (with two, the last two could both finish before it is handled)
    one = [*args[:-1], "1"]
    code, err = _stop_after([*one, "--resume", campaign_id], db, second + 1, signal.SIGINT)
    assert code == 130 and f"--resume {campaign_id}" in err, err
    assert integrity(db) == "ok"
    with sqlite3.connect(db) as conn:
        assert conn.execute("select status, exit_code from campaigns").fetchone() == (
            "interrupted", 130)
    before = _done(db)
    assert before > second and f"{before} of {total} units are stored" in err
    code, out, err = run_cli(*args, "--resume", campaign_id[:6], "--json")
    assert code == 0, err
    data = json.loads(out)
    assert data["campaign_id"] == campaign_id and data["units"] == total
    assert data["units_run"] == total - before
    assert integrity(db) == "ok"
    with sqlite3.connect(db) as conn:
        units = conn.execute("select count(*), count(distinct key), count(run_id) from "
                             "campaign_units").fetchone()
        runs = conn.execute("select count(*) from runs").fetchone()[0]
        status = conn.execute("select status, exit_code from campaigns").fetchone()
    assert units == (total, total, total) and runs == total  # every unit once, no run stored twice
    assert status == ("passed", 0)
    assert stored(db) == stored(whole)


def check_junit_structure(root: ET.Element) -> None:
    """The Ant JUnit schema (the one Jenkins' and GitLab's readers follow), checked with
    xml.etree: required attributes and their types, children and their order."""
    assert root.tag == "testsuites"
    for number, suite in enumerate(root):
        assert suite.tag == "testsuite"
        for attr in ("name", "package", "timestamp", "hostname"):
            assert suite.get(attr), attr
        assert int(suite.get("id", "")) == number
        for attr in ("tests", "failures", "errors", "skipped"):
            int(suite.get(attr, ""))
        float(suite.get("time", ""))
        time.strptime(suite.get("timestamp", ""), "%Y-%m-%dT%H:%M:%S")  # no time zone
        tags = [child.tag for child in suite]
        assert tags[0] == "properties" and tags[-2:] == ["system-out", "system-err"]
        assert set(tags[1:-2]) <= {"testcase"}
        for prop in suite[0]:
            assert prop.tag == "property" and prop.get("name") and "value" in prop.attrib
        cases = suite.findall("testcase")
        assert int(suite.get("tests", "")) == len(cases)
        assert int(suite.get("failures", "")) == sum(c.find("failure") is not None
                                                    for c in cases)
        assert int(suite.get("errors", "")) == sum(c.find("error") is not None for c in cases)
        for case in cases:
            assert case.get("name") and case.get("classname")
            float(case.get("time", ""))
            assert len(case) <= 1 and all(c.tag in ("failure", "error", "skipped")
                                          for c in case)
            for child in case:
                if child.tag != "skipped":
                    assert child.get("type"), "failure and error need a type"


@pytest.mark.slow
def test_failed_expectation_gives_exit_1_and_a_junit_failure_with_replay(
        run_cli, tmp_path: Path) -> None:
    # beta = 2 is bounded for every d(0): expecting falsified must fail
    path = make_campaign(tmp_path, expect_beta2="falsified")
    db, junit = tmp_path / "r.db", tmp_path / "junit.xml"
    code, out, err = run_cli("campaign", str(path), "--db", str(db), "--junit", str(junit),
                             "--executor", "serial")
    assert code == 1, err
    assert "1 of 2 cases as expected, 1 failed" in out
    assert "campaign: 4/4 units done, 1 failing" in err  # the plain line off a terminal
    root = ET.parse(junit).getroot()
    check_junit_structure(root)
    assert root.get("tests") == "2" and root.get("failures") == "1"
    cases = {c.get("name"): c for c in root.iter("testcase")}
    assert set(cases) == {"cubic[beta=1]", "cubic[beta=2]"}
    assert cases["cubic[beta=1]"].find("failure") is None
    failure = cases["cubic[beta=2]"].find("failure")
    assert failure is not None
    assert "montecarlo: expected falsified, got no_counterexample" in (failure.get("message")
                                                                     or "")
    assert "nlverify check" in (failure.text or "") and "--set beta=2.0" in (failure.text or "")
    # the passing case's counterexample is replayable from the run the campaign stored
    with sqlite3.connect(db) as conn:
        run_id = conn.execute(
            "select u.run_id from campaign_units u join check_results r on r.run_id = "
            "u.run_id where u.case_id = 'cubic[beta=1]' and r.verdict = 'falsified'"
        ).fetchone()[0]
    code, _, err = run_cli("replay", run_id, "--db", str(db))
    assert code == 0, err
    # each unit's run stores the case's expectations of its check, judged, as check does
    with sqlite3.connect(db) as conn:
        stored = dict(conn.execute(
            "select u.case_id || '/' || r.id, r.expectations from campaign_units u "
            "join runs r on r.id = u.run_id").fetchall())
        campaign = str(conn.execute("select id from campaigns").fetchone()[0])
    judged = {key.partition("/")[0]: json.loads(text) for key, text in stored.items()
              if "montecarlo" in text}
    assert {(e["key"], e["expected"], e["met"]) for e in judged["cubic[beta=2]"]} == {
        ("montecarlo", "falsified", False)}
    assert {(e["key"], e["expected"], e["met"]) for e in judged["cubic[beta=1]"]} == {
        ("montecarlo", "falsified", True)}
    page = tmp_path / "campaign.html"
    code, _, err = run_cli("report", "--campaign", campaign, "--db", str(db), "-o", str(page))
    assert code == 0, err
    # the cell of beta = 2: its design verdict and what its two checks were expected to give
    assert "no_counterexample (expected falsified, proved)" in page.read_text()


@pytest.mark.slow
def test_a_failing_unit_is_a_junit_error_and_the_rest_still_runs(run_cli, tmp_path: Path
                                                                 ) -> None:
    # a sweep of a parameter the spec does not have raises inside the check
    path = make_campaign(tmp_path, betas="[1.0]")
    path.write_text(path.read_text().replace(
        "    expect: {structure: proved}\n",
        "    options: {montecarlo: {sweep: {parameter: gamma, values: [1.0]}}}\n"
        "    expect: {structure: proved}\n").replace(
        "      - when: {beta: 2.0}\n        expect: {montecarlo: no_counterexample}\n", ""))
    junit = tmp_path / "j.xml"
    code, out, err = run_cli("campaign", str(path), "--db", str(tmp_path / "e.db"),
                             "--junit", str(junit), "--executor", "serial", "--json")
    assert code == 1, err
    (case,) = json.loads(out)["cases"]
    assert case["status"] == "error" and "no parameter 'gamma'" in case["problems"][-1]
    root = ET.parse(junit).getroot()
    check_junit_structure(root)
    assert root.get("errors") == "1"


CATALOG = ROOT / "campaigns" / "report-catalog.yaml"


def _catalog_entries() -> list[dict]:
    return list(yaml.safe_load(CATALOG.read_text())["specs"])


def _bare(entry: dict) -> bool:
    """An entry that runs a spec's own checks (all, or those it lists) with the spec's own
    options and expectations (just a ``path`` and maybe ``checks``): what
    tests/test_catalog_golden.py runs and compares, verdicts included, to its goldens; the
    others carry options, grids, scenarios or expectations of the campaign's own."""
    return set(entry) <= {"path", "checks"}


@pytest.mark.slow
def test_report_catalog_bare_entries_hold_their_verdicts() -> None:
    """The bare entries' cases, judged by the campaign's own judge on this session's run of
    each spec as written (tests/conftest.py catalog_check: the run test_catalog_golden
    compares to its goldens, so the two share it instead of running these specs twice).
    Their units are deterministic but for example15's sampled search (same verdicts, seen
    on a full campaign run, whose seeds differ); .github/workflows/campaign.yml runs the
    whole file. Only the results of the checks a case runs are judged."""
    from nlverify.campaign.judge import judge_case
    from nlverify.campaign.model import load_campaign_file
    from nlverify.campaign.plan import plan_campaign
    from nlverify.verdicts import CheckResult

    entries = _catalog_entries()
    plan = plan_campaign(load_campaign_file(CATALOG))
    cases = [c for c in plan.cases if _bare(entries[c.entry])]
    assert len(cases) >= sum(map(_bare, entries))  # a glob gives one case per spec
    for case in cases:
        checks = {u.work.check for u in case.units}
        results = [CheckResult.from_json(r)
                   for r in catalog_check(Path(case.spec_file))["results"]
                   if r["check"] in checks]
        assert results, case.id
        outcome = judge_case(case, [("session", results)], [], [], 0.0)
        assert outcome.status == "passed", (case.id, outcome.problems())


@pytest.mark.slow
def test_report_catalog_campaign_holds_every_expected_verdict(run_cli, tmp_path: Path
                                                              ) -> None:
    """The entries of the catalog campaign with options, grids or expectations of their own,
    run as a campaign (the bare ones are judged above on the session's runs)."""
    own = [e for e in _catalog_entries() if not _bare(e)]
    assert own
    text = yaml.safe_load(CATALOG.read_text())
    text["specs"] = [{**e, "path": str((CATALOG.parent / e["path"]).resolve())} for e in own]
    path = tmp_path / "catalog.yaml"
    path.write_text(yaml.safe_dump(text, sort_keys=False))
    junit = tmp_path / "catalog.xml"
    code, out, err = run_cli("campaign", str(path), "--db", str(tmp_path / "c.db"),
                             "--junit", str(junit), "--workers", "2", "--json")
    data = json.loads(out)
    problems = {c["case"]: c["problems"] for c in data["cases"] if c["status"] != "passed"}
    assert code == 0 and not problems, problems
    assert data["summary"]["cases"] >= len(own)
    check_junit_structure(ET.parse(junit).getroot())
