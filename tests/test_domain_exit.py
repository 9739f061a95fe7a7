"""A state that becomes NaN because an expression left its domain is its own kind.

Closed forms: x' = sqrt(x) - c from x(0) = 1/2 (c = 1 - b for a constant u1 = b): with
s = sqrt(x), dt = 2 s ds / (s - c), so x reaches 0 (and sqrt(x) its domain's edge) at
t* = -2 s0 - 2 c ln(1 - s0 / c). x' = log(x) from 1/2 reaches 0 at
t* = -int_0^(1/2) dx / log x = -Ei(ln 1/2). The sampled x' = u, u = -sqrt(y_hat) held
over 0.1 s is x[k+1] = x[k] - 0.1 sqrt(x[k]): the controller's sqrt fails at the first
sample where x[k] < 0.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.special import expi

from nlverify.model.build import build_system
from nlverify.sim.disturbances import draw
from nlverify.sim.engine import SimulationSettings, simulate_batch
from nlverify.spec.load import load_spec_text
from tests.conftest import stored_results

SQRT = """nlverify: 1
name: domain-sqrt
plant:
  states: {x: 0.5}
  inputs: [u]
  outputs: {y: x}
  dynamics: {x: "DYNAMICS + u"}
controller: {map: "0*y"}
disturbances: {u1: {bound: 0.1}}
checks:
  montecarlo: {samples: 4, families: [constant], adversarial: false, engine: ENGINE}
"""

SAMPLED = """nlverify: 1
name: domain-sampled
plant:
  states: {x: 1.0}
  inputs: [u]
  outputs: {y: x}
  dynamics: {x: "u"}
controller:
  map: "-sqrt(y)"
  sampling: {rate_hz: 10, method: euler}
"""


def t_sqrt(b: float) -> float:
    c, s0 = 1.0 - b, math.sqrt(0.5)
    return -2 * s0 - 2 * c * math.log(1 - s0 / c)


def _check(run_cli: Any, db_path: Path, spec: Path) -> tuple[str, dict[str, Any]]:
    code, out, err = run_cli("check", str(spec), "--json", "--only", "montecarlo")
    assert code == 1, err
    printed = json.loads(out)
    (row,) = stored_results(db_path, printed["run_id"], "montecarlo")
    return printed["run_id"], row | {"summary": printed["checks"][0]["summary"]}


@pytest.mark.parametrize(("engine", "tol"), [("fast", 2e-3), ("reference", 1e-6)])
def test_sqrt_of_a_negative_state_is_a_domain_exit(run_cli, db_path: Path, tmp_path: Path,
                                                   engine: str, tol: float) -> None:
    spec = tmp_path / "sqrt.yaml"
    spec.write_text(SQRT.replace("DYNAMICS", "sqrt(x) - 1").replace("ENGINE", engine))
    run_id, row = _check(run_cli, db_path, spec)
    assert row["verdict"] == "falsified" and row["summary"].startswith("domain exit under")
    cases = row["evidence"]["cases"]
    assert len(cases) == 4 and {c["kind"] for c in cases} == {"domain"}
    for case in cases:
        b = case["disturbance"]["params"]["offset"][0]
        # the fast engine dates it at the end of its step of 1e-3, the reference at the
        # solver's own failing evaluation
        assert case["metrics"]["escape_time"] == pytest.approx(t_sqrt(b), abs=tol)
        assert case["metrics"]["left_domain"] == 1.0
        assert "left the model's domain at t = " in case["reason"]
        assert "sqrt of a negative number in sqrt(x)" in case["reason"]
        assert "last finite state x = " in case["reason"]
        assert "escape" not in case["reason"]
    code, out, _ = run_cli("replay", run_id, "--json")
    assert code == 0 and json.loads(out)["exact"] is True


def test_log_of_a_negative_state_in_both_engines(run_cli, tmp_path: Path) -> None:
    spec = tmp_path / "log.yaml"
    spec.write_text(SQRT.replace("DYNAMICS", "log(x)").replace("ENGINE", "fast"))
    exact = -expi(math.log(0.5))  # 0.378671...
    for engine, tol in (("fast", 2e-3), ("reference", 1e-7)):
        code, out, err = run_cli("simulate", str(spec), "--engine", engine, "--json")
        assert code == 0, err
        (traj,) = json.loads(out)["trajectories"]
        assert traj["escape_time"] == pytest.approx(exact, abs=tol)
        assert "log of a number <= 0 in log(x)" in traj["left_domain"]


def test_sampled_controller_leaving_its_domain(run_cli, tmp_path: Path) -> None:
    x, k = 1.0, 0
    while x >= 0:
        x, k = x - 0.1 * math.sqrt(x), k + 1
    spec = tmp_path / "sampled.yaml"
    spec.write_text(SAMPLED)
    for engine, when in (("fast", 0.1 * k + 0.01), ("reference", 0.1 * k)):
        code, out, err = run_cli("simulate", str(spec), "--engine", engine, "--json")
        assert code == 0, err
        (traj,) = json.loads(out)["trajectories"]
        assert traj["escape_time"] == pytest.approx(when, abs=1e-12)
        text = traj["left_domain"]
        assert "the controller output = -sqrt(" in text and f"t = {0.1 * k:.6g}" in text
        assert f"x = {x:.6g}" in text  # the last finite state, from the recursion
    code, out, _ = run_cli("simulate", str(spec))
    assert "left the domain" in out


def test_an_overflow_stays_an_escape(run_cli, db_path: Path, tmp_path: Path) -> None:
    # x' = exp(x) + b from 1/2, |b| <= 0.1: x grows, and x' >= e^x - 0.1 >= k e^x with
    # k = 1 - 0.1 e^(-1/2) for x >= 1/2, so it escapes before e^(-1/2) / k; exp overflows
    # on the way: growth, not the domain
    spec = tmp_path / "exp.yaml"
    spec.write_text(SQRT.replace("DYNAMICS", "exp(x)").replace("ENGINE", "fast"))
    _, row = _check(run_cli, db_path, spec)
    cases = row["evidence"]["cases"]
    assert len(cases) == 4 and {c["kind"] for c in cases} <= {"escape", "unbounded"}
    bound = math.exp(-0.5) / (1 - 0.1 * math.exp(-0.5))
    assert all(c["metrics"]["escape_time"] < bound for c in cases)
    assert all(c["metrics"]["left_domain"] == 0.0 for c in cases)


def test_the_reference_does_not_spend_its_budget_at_the_edge() -> None:
    # solve_ivp alone (DOP853, rtol 1e-9) takes 434 evaluations to reach t = 1.04 here
    system = build_system(load_spec_text(SQRT.replace("DYNAMICS", "sqrt(x) - 1").replace(
        "ENGINE", "reference"), file="sqrt.yaml"))
    batch = draw("zero", 1, system.loop.w_bound, seed=0)
    result = simulate_batch(system, batch, SimulationSettings(max_evaluations=3000),
                            engine="reference")
    assert 0 in result.domain
    assert result.escape_time[0] == pytest.approx(t_sqrt(0.0), abs=1e-7)
    assert np.isnan(result.final_error[0])
