"""`nlverify check` end to end: verdict table, JSON object, the stored run."""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import SPECS, stored_results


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
    assert data["skipped"] == [{"check": "incremental", "reason": "this design has no "
                                "algebraic map and no controller states"}]
    assert {c["check"] for c in data["checks"]} == {"structure"}
    code, out, _ = run_cli("check", str(path))
    assert "skipped incremental: this design has no algebraic map and no controller " \
        "states" in " ".join(out.split())


def test_incremental_no_store_writes_nothing(run_cli, db_path: Path) -> None:
    code, out, _ = run_cli("incremental", str(SPECS / "example11.yaml"), "--map", "F",
                           "--no-store", "--json")
    assert code == 0
    data = json.loads(out)
    assert data["run_id"] is None
    assert [c["verdict"] for c in data["checks"] if c["target"] == "F"] == ["falsified"]
    assert not db_path.exists()


LINEAR_LOOP = """nlverify: 1
name: linear-loop
plant:
  class: L
  P: {tf: {num: [1, 3], den: [1, 1, -2]}}
  F: ["0"]
controller:
  tf: {num: NUM, den: [1, 2, 5]}
disturbances:
  u1: {bound: 0.3}
  u2: {bound: 0.2}
reference: {expr: "sin(t)"}
checks: [structure]
"""


@pytest.mark.parametrize("num", [[4, 6, 2], [40, 60, 20]])
def test_a_linear_loop_reports_its_poles(run_cli, db_path: Path, tmp_path: Path,
                                         num: list[int]) -> None:
    # P = (s + 3)/(s^2 + s - 2) under C = num/(s^2 + 2 s + 5): the loop is LTI whatever
    # the reference, with the poles of den_P den_C + num_P num_C (one unstable pole at
    # about 0.16 for the first gain, all stable for ten times that gain).
    path = tmp_path / "lin.yaml"
    path.write_text(LINEAR_LOOP.replace("NUM", str(num)))
    code, out, _ = run_cli("check", str(path), "--json")
    result = next(c for c in stored_results(db_path, json.loads(out)["run_id"], "structure")
                  if c["target"] == "loop poles")
    expected = np.roots(np.polyadd(np.polymul([1, 1, -2], [1, 2, 5]),
                                   np.polymul([1, 3], num)))
    got = np.array([complex(re, im) for re, im in result["evidence"]["poles"]])
    np.testing.assert_allclose(np.sort_complex(got), np.sort_complex(expected), rtol=1e-9)
    stable = bool(expected.real.max() < 0)
    assert result["verdict"] == ("proved" if stable else "falsified")
    assert code == (0 if stable else 1)


@pytest.mark.parametrize(("law", "verdict"), [
    ("e", "proved"), ("k*e", "falsified"), ("t*e", None), ("e**3", None)])
def test_loop_poles_only_for_linear_time_invariant_loops(run_cli, tmp_path: Path, law: str,
                                                         verdict: str | None) -> None:
    # x1' = u with u = law(e), e = -x1. With k = 0 the loop is x1' = 0: a pole on the
    # imaginary axis, so not asymptotically stable (rounding must not call it stable).
    # u = t e is linear but time-varying, u = e^3 nonlinear: no poles are claimed for either.
    path = tmp_path / "one.yaml"
    path.write_text("nlverify: 1\nname: one\nparameters: {k: 0}\nplant:\n  states: {x1: 0}\n"
                    "  inputs: [u]\n  outputs: {y: x1}\n  dynamics: {x1: u}\n"
                    f"controller:\n  map: [\"{law}\"]\nchecks: [structure]\n")
    _, out, _ = run_cli("check", str(path), "--json", "--no-store")
    targets = {c["target"]: c["verdict"] for c in json.loads(out)["checks"]}
    assert targets.get("loop poles") == verdict
