"""The montecarlo check through the CLI on the report's cases, against closed forms and an
independent solver (scipy solve_ivp at tight tolerances).

The specs are written here so that each test states the model it checks; the catalog's
specs carry the same models.
"""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.integrate import solve_ivp

EXAMPLE11 = """
nlverify: 1
name: example11-mc
plant:
  class: L
  output: [y]
  M: identity
  P: {tf: {num: [1], den: [1, 0]}}
  F: ["y**2"]
controller:
  undo:
    C_P: {gain: 1}
disturbances:
  u1: {bound: 1.0}
  u2: {bound: U2}
checks:
  montecarlo: OPTIONS
expect: {montecarlo: EXPECT}
"""


def write(tmp_path: Path, text: str, **subs: Any) -> str:
    for key, value in subs.items():
        text = text.replace(key, str(value))
    path = tmp_path / "spec.yaml"
    path.write_text(text)
    return str(path)


def stored(db_path: Path, run_id: str) -> list[dict[str, Any]]:
    with sqlite3.connect(db_path) as conn:
        rows = conn.execute("select target, verdict, metrics, evidence from check_results "
                            "where run_id = ? and check_name = 'montecarlo' order by position",
                            [run_id]).fetchall()
    return [{"target": t, "verdict": v, "metrics": json.loads(m), "evidence": json.loads(e)}
            for t, v, m, e in rows]


def constant_value(case: dict[str, Any]) -> list[float] | None:
    """The constant disturbance of a stored case, None if it varies in time."""
    params = case["disturbance"]["params"]
    varying = any(np.any(np.asarray(params[k]) != 0) for k in ("amplitude", "decay", "levels")
                  if k in params)
    return None if varying else list(np.asarray(params["offset"], dtype=float))


def test_example11_falsified_by_constant_sensor_bias_and_bisect_finds_minus_half(
        run_cli, db_path: Path, tmp_path: Path) -> None:
    # Closed form: with u = -(y + u2) - (y + u2)^2 the loop is y' = -(1 + 2 u2) y - u2 - u2^2
    # + u1, unbounded exactly when u2 <= -1/2 (linear growth at -1/2, u1 = 0).
    spec = write(tmp_path, EXAMPLE11, U2=1.0, EXPECT="falsified", OPTIONS=(
        "{samples: 60, optimizer_iterations: 3, bisect: {channel: u2, sign: both}}"))
    code, out, _ = run_cli("check", spec, "--json")
    assert code == 0, out
    data = json.loads(out)
    results = stored(db_path, data["run_id"])
    loop, minus, plus = results
    assert (loop["target"], minus["target"], plus["target"]) == (
        "loop", "bisect:u2-", "bisect:u2+")
    assert loop["verdict"] == "falsified"
    cases = loop["evidence"]["cases"]
    assert all(c["kind"] in ("escape", "unbounded", "tracking") for c in cases)
    constants = [v for c in cases if (v := constant_value(c)) is not None]
    assert constants, "a constant-bias counterexample must be among the stored cases"
    assert any(u2 <= -0.5 + 0.02 for _, u2 in constants)
    assert all(u2 < -0.4 for _, u2 in constants)
    # y' = -(1 + 2 u2) y + ...: exponential growth, not a finite escape
    assert all(c["kind"] == "unbounded" for c in cases)
    assert minus["verdict"] == "falsified"
    assert abs(minus["metrics"]["threshold"] - (-0.5)) <= 0.02
    assert minus["metrics"]["passing"] > -0.5
    assert plus["verdict"] == "no_counterexample"
    assert "u2" in loop["evidence"]["channels"]


def test_example11_sensor_bias_above_minus_0_4_is_not_flagged(run_cli, tmp_path: Path) -> None:
    # |u2| <= 0.4: y' = -(1 + 2 u2(t)) y + ... has a coefficient <= -0.2 for every signal,
    # so no family (constant, sinusoid, noise, ...) nor the optimizer may flag anything.
    spec = write(tmp_path, EXAMPLE11, U2=0.4, EXPECT="no_counterexample",
                 OPTIONS="{samples: 70, optimizer_iterations: 3}")
    code, out, _ = run_cli("check", spec, "--json")
    assert code == 0, out
    (loop,) = json.loads(out)["checks"]
    assert loop["verdict"] == "no_counterexample"
    n = loop["metrics"]["samples"]
    assert n >= 70 + 4  # random samples and the 4 box vertices
    assert loop["metrics"]["failure_bound"] == pytest.approx(3.0 / n)


def test_replay_reproduces_the_stored_counterexample_exactly(run_cli, tmp_path: Path) -> None:
    spec = write(tmp_path, EXAMPLE11, U2=1.0, EXPECT="falsified",
                 OPTIONS="{samples: 14, adversarial: false, keep_cases: 3}")
    code, out, _ = run_cli("check", spec, "--json")
    assert code == 0
    run_id = json.loads(out)["run_id"]
    code, out, _ = run_cli("replay", run_id[:6], "--case", "1")
    assert code == 0, out
    assert "reproduced exactly" in out
    code, out, _ = run_cli("replay", run_id, "--json")
    data = json.loads(out)
    assert code == 0 and data["exact"] is True and len(data["cases"]) == 3
    for case in data["cases"]:
        assert case["stored"] == case["replayed"]
        assert case["kind"] == "unbounded"
    code, _, err = run_cli("replay", run_id, "--case", "7")
    assert code == 2 and "cases 0 to 2" in err
    code, _, err = run_cli("replay", "feedfacecafe")
    assert code == 2 and "no run" in err


def test_bad_options_and_unknown_bisect_channel_exit_2(run_cli, db_path: Path,
                                                       tmp_path: Path) -> None:
    spec = write(tmp_path, EXAMPLE11, U2=1.0, EXPECT="falsified", OPTIONS="{samples: 0}")
    code, _, err = run_cli("check", spec)
    assert code == 2 and "samples" in err
    spec = write(tmp_path, EXAMPLE11, U2=1.0, EXPECT="falsified",
                 OPTIONS="{samples: 4, adversarial: false, bisect: {channel: u3}}")
    code, _, err = run_cli("check", spec)
    assert code == 2 and "no disturbance channel 'u3'" in err
    assert not db_path.exists() or not sqlite3.connect(db_path).execute(
        "select count(*) from runs").fetchone()[0]


EXAMPLE14 = """
nlverify: 1
name: example14-mc
plant:
  class: L
  output: [y]
  M: identity
  P: {tf: {num: [1], den: [1, 0]}}
  F: ["y**2"]
controller:
  undo:
    C_P: {map: "e + e**3"}
disturbances:
  u1: {bound: 1.0}
  u2: {bound: 1.0}
checks:
  montecarlo: {samples: 1000, optimizer_iterations: 4}
expect: {montecarlo: no_counterexample}
"""


@pytest.mark.slow
def test_example14_no_counterexample_in_1000_samples(run_cli, tmp_path: Path) -> None:
    # C_P = I + (.)^3: y' = -y^3 + O(y^2) for large |y| whatever |u1|, |u2| <= 1.
    code, out, _ = run_cli("check", write(tmp_path, EXAMPLE14), "--json")
    assert code == 0, out
    (loop,) = json.loads(out)["checks"]
    assert loop["verdict"] == "no_counterexample"
    assert loop["metrics"]["samples"] >= 1000
    assert loop["metrics"]["failure_bound"] <= 3.0 / 1000


EXAMPLE2 = """
nlverify: 1
name: example2-mc
parameters: {alpha: 1.0, beta: BETA}
plant:
  states: {y: 0}
  inputs: [u]
  outputs: {y: y}
  dynamics: {y: "y**3 + u"}
controller:
  map: "alpha*e + beta*e**3"
disturbances:
  u2: {dynamics: "-u2", initial_bound: 10.0}
checks:
  montecarlo: {samples: 40, optimizer_iterations: 3, bisect: {channel: u2, sign: positive,
               tolerance: 0.01}}
expect: {montecarlo: EXPECT}
"""


def _escapes(d0: float, beta: float) -> bool:
    """y' = -(y + d) + y^3 - beta (y + d)^3, d = d0 e^-t, y(0) = 0 (report eq. 2.2)."""
    def f(t: float, y: np.ndarray) -> list[float]:
        d = d0 * np.exp(-t)
        return [-(y[0] + d) + y[0] ** 3 - beta * (y[0] + d) ** 3]

    def big(t: float, y: np.ndarray) -> float:
        return abs(y[0]) - 1e6
    big.terminal = True  # type: ignore[attr-defined]
    sol = solve_ivp(f, (0.0, 20.0), [0.0], method="LSODA", rtol=1e-10, atol=1e-12,
                    events=big)
    return bool(sol.t_events[0].size)


def test_example2_beta1_critical_d0_matches_an_independent_solver(run_cli, db_path: Path,
                                                                  tmp_path: Path) -> None:
    lo, hi = 0.5, 10.0
    assert not _escapes(lo, 1.0) and _escapes(hi, 1.0)
    while hi - lo > 1e-3:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if _escapes(mid, 1.0) else (mid, hi)
    code, out, _ = run_cli("check", write(tmp_path, EXAMPLE2, BETA=1.0, EXPECT="falsified"),
                           "--json")
    assert code == 0, out
    loop, bisect = stored(db_path, json.loads(out)["run_id"])
    assert loop["verdict"] == "falsified" and loop["evidence"]["cases"][0]["kind"] == "escape"
    assert bisect["target"] == "bisect:u2+" and bisect["verdict"] == "falsified"
    # the engine's fixed step and the 0.01 bisection tolerance against the reference
    assert bisect["metrics"]["threshold"] == pytest.approx(hi, abs=0.03)
    assert bisect["evidence"]["cases"][0]["kind"] == "escape"


def test_example2_beta2_no_escape_up_to_d0_10(run_cli, tmp_path: Path) -> None:
    assert not _escapes(10.0, 2.0)
    code, out, _ = run_cli("check", write(tmp_path, EXAMPLE2, BETA=2.0,
                                          EXPECT="no_counterexample"), "--json")
    assert code == 0, out
    loop, bisect = json.loads(out)["checks"]
    assert loop["verdict"] == bisect["verdict"] == "no_counterexample"
    assert bisect["metrics"]["max_amplitude"] == 10.0


NONLINEAR_DAMPING = """
nlverify: 1
name: sec233-mc
parameters: {delta: DELTA, alpha1: 2.0, alpha2: 2.0}
plant:
  states: {y: 0}
  inputs: [u]
  outputs: {y: y}
  dynamics: {y: "u + (y + d1)**2 + d2"}
controller:
  map: "-y**2 - (y - r) - delta*sign(y - r)*(alpha1 + alpha2*abs(y))"
disturbances:
  d1: {bound: 1.0}
  d2: {bound: 1.0}
reference: {step: 1.0}
checks:
  montecarlo: {samples: 40, optimizer_iterations: 3, OPTIONS}
expect: {montecarlo: EXPECT}
"""


def test_sec233_delta1_tracks_for_every_admissible_disturbance(run_cli, tmp_path: Path
                                                               ) -> None:
    # |d1| <= 1, |d2| <= 1 satisfy |d1^2 + d2| <= alpha1 = 2 and 2|d1| <= alpha2 = 2; with
    # e = y - r, e e' <= -e^2 (nonlinear damping): y -> r for every such disturbance.
    spec = write(tmp_path, NONLINEAR_DAMPING, DELTA=1.0, EXPECT="no_counterexample",
                 OPTIONS="tracking: {final: 0.05}")
    code, out, _ = run_cli("check", spec, "--json")
    assert code == 0, out


def test_sec233_delta0_is_unbounded_not_a_finite_escape(run_cli, db_path: Path,
                                                        tmp_path: Path) -> None:
    # By hand: with delta = 0 the y^2 terms cancel exactly, y' = (2 d1 - 1) y + r + d1^2 +
    # d2. Constant d1 > 1/2 gives exponential growth at rate 2 d1 - 1 (at d1 = 1/2 linear
    # growth); there is no finite escape, contrary to the report's claim.
    spec = write(tmp_path, NONLINEAR_DAMPING, DELTA=0.0, EXPECT="falsified",
                 OPTIONS="bisect: {channel: d1, sign: both}")
    code, out, _ = run_cli("check", spec, "--json")
    assert code == 0, out
    loop, minus, plus = stored(db_path, json.loads(out)["run_id"])
    kinds = {c["kind"] for c in loop["evidence"]["cases"]}
    assert "unbounded" in kinds and "escape" not in kinds
    assert plus["verdict"] == "falsified"
    assert plus["metrics"]["threshold"] == pytest.approx(0.5, abs=0.02)
    assert minus["verdict"] == "no_counterexample"
    # the fastest growth any |d1| <= 1 allows is 2 sup|d1| - 1 = 1 (constant d1 = 1)
    rates = [c["growth_rate"] for c in loop["evidence"]["cases"] if c["growth_rate"]]
    assert 0.9 <= max(rates) <= 1.05
