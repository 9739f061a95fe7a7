"""Honest outcomes through the CLI (docs/verdicts.md §3-4): a run that checked nothing is
inconclusive, the last line gives the design's verdict and the expectations' outcome apart,
a variant made by --set is judged by its design verdict (--expect: by the expectations),
and a sweep point of a sampled LTI loop cannot pass where its exact poles say unstable.

The expected verdicts come from closed forms: x' = a x + u under u = -k y has its one pole
at a - k; P = 1/(s + 1) under the gain K with ZOH at period T has the one-step pole
z = e^(-T) - K (1 - e^(-T)).
"""

from __future__ import annotations

import json
import math
import re
import sqlite3
from pathlib import Path

import pytest

# x' = a x + u, u = -0.5 y: the pole a - 0.5 is 0.5 (unstable) as written, -0.5 for a = 0
FIRST_ORDER = """\
nlverify: 1
name: first-order
plant:
  states: {x: 0.5}
  outputs: {y: x}
  parameters: {a: 1.0}
  dynamics: {x: "a*x + u"}
controller:
  gain: 0.5
disturbances: {u2: {bound: 0.1}}
checks:
  structure:
  montecarlo: {samples: 4, adversarial: false, horizon: 10}
expect: {montecarlo: falsified, "structure:loop poles": falsified}
"""

# a sampled static gain and a time-varying reference: no certificate applies (they need an
# autonomous loop) and there is no map for incremental
SAMPLED_GAIN = """\
nlverify: 1
name: sampled-gain
plant: {states: {x: 0.5}, outputs: {y: x}, dynamics: {x: "-x + u"}}
controller: {gain: 2.0, sampling: {rate_hz: 50, method: zoh}}
reference: {expr: "sin(t)"}
checks: [structure, incremental, lyapunov]
"""


def _write(tmp_path: Path, text: str, name: str = "spec.yaml") -> str:
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def _last_lines(out: str) -> tuple[str, str]:
    headline, stored = " ".join(out.split("\n")[-3].split()), out.split("\n")[-2]
    return headline, stored


def _stored_run(db_path: Path, run_id: str) -> tuple[str, int, str, int | None]:
    with sqlite3.connect(db_path) as conn:
        row = conn.execute("select status, exit_code, design_verdict, expectations_met "
                           "from runs where id = ?", [run_id]).fetchone()
    return tuple(row)  # type: ignore[return-value]


def test_a_run_in_which_no_check_produced_a_verdict_exits_3(run_cli, db_path: Path,
                                                            tmp_path: Path) -> None:
    spec = _write(tmp_path, SAMPLED_GAIN)
    code, out, _ = run_cli("check", spec, "--only", "lyapunov")
    assert code == 3
    assert "skipped lyapunov: the loop is time-varying" in " ".join(out.split())
    headline, stored = _last_lines(out)
    assert headline == ("design: nothing checked (no check produced a verdict); no "
                        "expectations → exit 3 (inconclusive)")
    run_id = stored.split()[1]
    assert stored == f"run {run_id} stored"
    assert _stored_run(db_path, run_id) == ("inconclusive", 3, "inconclusive", None)
    # the incremental command on a loop with no algebraic map and no controller states
    code, out, _ = run_cli("incremental", spec, "--json")
    data = json.loads(out)
    assert code == 3 and data["exit_code"] == 3 and data["verdict"] == "inconclusive"
    assert data["checks"] == [] and data["design_checks"] == []
    assert data["skipped"][0]["check"] == "incremental"
    assert _stored_run(db_path, data["run_id"])[:2] == ("inconclusive", 3)


def test_an_expectation_of_a_check_that_produced_nothing_does_not_hold(
        run_cli, tmp_path: Path) -> None:
    spec = _write(tmp_path, SAMPLED_GAIN.replace("checks:", "expect: {lyapunov: proved}\n"
                                               "checks:"))
    code, out, _ = run_cli("check", spec, "--only", "lyapunov", "--no-store")
    assert code == 1
    assert _last_lines(out) == ("design: nothing checked (no check produced a verdict); "
                                "expectations: 0/1 held → exit 1 (failed)", "not stored")


def test_the_last_line_separates_the_design_verdict_from_the_expectations(
        run_cli, tmp_path: Path) -> None:
    # as written the loop is unstable (pole +0.5), as the spec expects: the design is
    # falsified by both checks, the two expectations hold, and the run passes
    spec = _write(tmp_path, FIRST_ORDER)
    code, out, _ = run_cli("check", spec, "--no-store")
    assert code == 0
    assert _last_lines(out) == ("design: falsified (structure, montecarlo); expectations: "
                                "2/2 held → exit 0 (passed)", "not stored")
    code, out, _ = run_cli("check", spec, "--no-store", "--json", "--only", "structure")
    data = json.loads(out)
    assert code == 0 and data["design_verdict"] == "falsified"
    assert data["design_checks"] == ["structure"] and data["expectations_judged"] is True
    assert data["headline"] == ("design: falsified (structure); expectations: 1/1 held → "
                                "exit 0 (passed)")


def test_a_variant_is_judged_by_its_design_verdict_unless_expect(run_cli, db_path: Path,
                                                                 tmp_path: Path) -> None:
    spec = _write(tmp_path, FIRST_ORDER)
    # a = 0: the pole is -0.5, stable: the spec's "falsified" expectations are moot
    code, out, _ = run_cli("check", spec, "--only", "structure", "--set", "a=0")
    assert code == 0
    assert "note: --set changes the design" in out and "(--expect judges them)" in out
    headline, stored = _last_lines(out)
    assert headline == ("design: proved (structure); expectations: not judged (--set "
                        "changed the design) → exit 0 (passed)")
    assert _stored_run(db_path, stored.split()[1]) == ("passed", 0, "proved", None)
    # --expect judges them on the variant: the expected instability is missing
    code, out, _ = run_cli("check", spec, "--only", "structure", "--set", "a=0", "--expect",
                           "--json")
    data = json.loads(out)
    assert code == 1 and data["expectations_judged"] is True
    assert data["expectations"] == [{"key": "structure:loop poles", "expected": "falsified",
                                     "actual": "proved", "met": False}]
    assert _stored_run(db_path, data["run_id"]) == ("failed", 1, "proved", 0)
    # overrides that leave the design as written (the same a, a check's option) keep the
    # expectations judged
    code, out, _ = run_cli("check", spec, "--only", "structure", "--set", "a=1", "--set",
                           "checks.structure.radius=50", "--no-store")
    assert code == 0 and "note:" not in out
    assert _last_lines(out)[0] == ("design: falsified (structure); expectations: 1/1 held "
                                   "→ exit 0 (passed)")


def test_check_help_documents_the_exit_codes_and_expect(run_cli) -> None:
    code, out, _ = run_cli("check", "--help")
    text = " ".join(out.split())
    assert code == 0
    assert "--expect" in text and "nothing checked" in text
    assert "the exit code follows the design verdict unless --expect" in text


LAG = """\
nlverify: 1
name: lag
plant: {class: L, P: {tf: {num: [1.0], den: [1.0, 1.0]}}, F: ["0"]}
controller:
  gain: 50.0
  sampling: {rate_hz: 100, method: zoh}
reference: {step: 1.0}
disturbances: {u2: {bound: 0.1}}
checks:
  montecarlo: {samples: 2, adversarial: false, horizon: 10,
               sweep: {parameter: rate_hz, values: [100, 24.99, 10]}}
"""


def _lag_pole(rate: float, gain: float = 50.0) -> float:
    decay = math.exp(-1.0 / rate)
    return decay - gain * (1.0 - decay)


@pytest.mark.slow
def test_a_sweep_point_cannot_pass_where_the_exact_poles_say_unstable(
        run_cli, tmp_path: Path) -> None:
    # at 24.99 Hz z = -1.000523: unstable, but 2 trajectories over 10 s grow only by
    # 1.000523^250 = 1.14 and the search alone finds no counterexample there
    assert abs(_lag_pole(100.0)) < 1 < abs(_lag_pole(24.99)) < abs(_lag_pole(10.0))
    code, out, _ = run_cli("check", _write(tmp_path, LAG), "--json", "--no-store")
    data = json.loads(out)
    by = {c["target"]: c for c in data["checks"]}
    assert code == 1
    for rate in (100.0, 24.99, 10.0):
        point = by[f"rate_hz={rate:g}"]
        assert point["metrics"]["spectral_radius"] == pytest.approx(abs(_lag_pole(rate)),
                                                                   rel=1e-9)
        assert point["metrics"]["samples"] == 2  # what was run: 2 random, no adversarial
        assert point["verdict"] == ("no_counterexample" if rate == 100 else "falsified")
    unstable = by["rate_hz=24.99"]["summary"]
    assert unstable.startswith("not stable at 24.99 Hz (zoh): the exact discrete poles "
                               "reach |z| = 1.00052")
    # the counts are those of the cases run (every one diverges at 10 Hz, |z| = 3.85)
    diverging = by["rate_hz=10"]
    counts = re.search(r"(\d+) of (\d+) cases fail", diverging["summary"])
    assert counts is not None and counts.groups() == ("2", "2")
    assert diverging["metrics"]["failures"] == 2
    sweep = by["sweep:rate_hz"]
    assert sweep["verdict"] == "falsified"
    assert sweep["metrics"]["limit"] == 100 and sweep["metrics"]["first_failing"] == 24.99
    assert sweep["summary"].startswith("holds from rate_hz = 100 to 100, first failure at "
                                       "24.99")
