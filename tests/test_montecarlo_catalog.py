"""The report's cases found from the catalog specs alone (``nlverify check specs/...``),
each against a closed form, a hand derivation or an independent solver (scipy solve_ivp).
"""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from tests.conftest import SPECS, catalog_check, stored_results


def results(db_path: Path, run_id: str) -> list[dict[str, Any]]:
    return stored_results(db_path, run_id, "montecarlo")


def check(run_cli: Any, db_path: Path, spec: str, *args: str) -> tuple[int, list[dict]]:
    code, out, _ = run_cli("check", str(SPECS / spec), "--json", *args)
    return code, results(db_path, json.loads(out)["run_id"])


def as_written(spec: str) -> tuple[int, list[dict]]:
    """`nlverify check SPEC` of the spec as written: its exit code and montecarlo results,
    from the session's one run of it (test_catalog_golden compares the same run)."""
    run = catalog_check(SPECS / spec)
    return run["code"], [r for r in run["results"] if r["check"] == "montecarlo"]


def test_example11_default_check_finds_the_constant_sensor_bias() -> None:
    # y' = -(1 + 2 u2) y - u2 - u2^2 + u1 under a constant bias: unbounded iff u2 <= -1/2.
    code, (loop,) = as_written("example11.yaml")  # every check: its expectations hold
    assert code == 0 and loop["verdict"] == "falsified"
    biases = [c["disturbance"]["params"]["offset"] for c in loop["evidence"]["cases"]
              if set(c["disturbance"]["params"]) == {"offset"}]
    assert biases and all(u2 <= -0.5 for _, u2 in biases)
    assert {c["kind"] for c in loop["evidence"]["cases"]} == {"unbounded"}
    assert loop["evidence"]["tried"]["random"] == 200 and "optimizer" in loop["evidence"]["tried"]


def test_example11_bisect_flag_finds_the_critical_bias_minus_half(run_cli, db_path: Path
                                                                   ) -> None:
    # closed form: y' = -(1 + 2 u2) y - u2 - u2^2 (u1 = 0) is unbounded iff u2 <= -1/2
    code, rows = check(run_cli, db_path, "example11.yaml", "--bisect", "u2")
    assert code == 0
    by_target = {r["target"]: r for r in rows}
    assert set(by_target) == {"loop", "bisect:u2-", "bisect:u2+"}
    assert by_target["bisect:u2-"]["metrics"]["threshold"] == pytest.approx(-0.5, abs=0.02)
    assert by_target["bisect:u2+"]["verdict"] == "no_counterexample"
    code, _, err = run_cli("check", str(SPECS / "example11.yaml"), "--bisect", "u2",
                           "--only", "structure")
    assert code == 2 and "--bisect" in err


def _example2_escapes(d0: float, beta: float, alpha: float = 1.0) -> bool:
    """Report eq. (2.2): y' = -alpha (y + d) + y^3 - beta (y + d)^3, d = d0 e^-t, y(0) = 0."""
    def f(t: float, y: np.ndarray) -> list[float]:
        d = d0 * np.exp(-t)
        return [-alpha * (y[0] + d) + y[0] ** 3 - beta * (y[0] + d) ** 3]

    def big(t: float, y: np.ndarray) -> float:
        return abs(y[0]) - 1e6
    big.terminal = True  # type: ignore[attr-defined]
    sol = solve_ivp(f, (0.0, 20.0), [0.0], method="LSODA", rtol=1e-10, atol=1e-12,
                    events=big)
    return bool(sol.t_events[0].size)


def test_example2_beta1_critical_d0_matches_an_independent_solver() -> None:
    lo, hi = 0.5, 10.0
    assert not _example2_escapes(lo, 1.0) and _example2_escapes(hi, 1.0)
    while hi - lo > 1e-3:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if _example2_escapes(mid, 1.0) else (mid, hi)
    code, (loop, bisect) = as_written("example2-observer-cubic.yaml")
    assert code == 0
    assert loop["verdict"] == "falsified" and loop["evidence"]["cases"][0]["kind"] == "escape"
    assert bisect["target"] == "bisect:u2+" and bisect["verdict"] == "falsified"
    # the fixed-step engine and the 0.01 bisection tolerance against the reference solver
    assert bisect["metrics"]["threshold"] == pytest.approx(hi, abs=0.03)
    assert bisect["evidence"]["cases"][0]["kind"] == "escape"


@pytest.mark.slow
def test_example2_beta2_no_escape_up_to_d0_10(run_cli, db_path: Path) -> None:
    assert not _example2_escapes(10.0, 2.0)
    code, (loop, bisect) = check(run_cli, db_path, "example2-observer-cubic.yaml",
                                 "--set", "beta=2")
    assert code == 0  # the design verdict: --set changes the design, its expect: is moot
    assert loop["verdict"] == bisect["verdict"] == "no_counterexample"
    assert bisect["metrics"]["max_amplitude"] == 10.0


def test_sec233_delta1_tracks_for_every_admissible_disturbance() -> None:
    # |d1|, |d2| <= 1 satisfy |d1^2 + d2| <= alpha1 = 2, 2|d1| <= alpha2 = 2; with
    # e = y - r, e e' <= -e^2 (nonlinear damping), so y -> r for every such disturbance.
    code, (loop, minus, plus) = as_written("sec233-nonlinear-damping.yaml")
    assert code == 0
    assert loop["verdict"] == minus["verdict"] == plus["verdict"] == "no_counterexample"


def test_sec233_delta0_is_unbounded_growth_not_a_finite_escape(run_cli, db_path: Path
                                                               ) -> None:
    # By hand: with delta = 0 the y^2 terms cancel exactly, y' = (2 d1 - 1) y + r + d1^2 +
    # d2: growth for d1 >= 1/2, at most at rate 2 sup|d1| - 1 = 1, never a finite escape
    # (the report claims one).
    code, (loop, minus, plus) = check(run_cli, db_path, "sec233-nonlinear-damping.yaml",
                                      "--set", "delta=0")
    assert code == 1 and loop["verdict"] == "falsified"
    # which disturbances: constant d1 >= 1/2 (d1 < 0 only speeds the decay up)
    assert plus["target"] == "bisect:d1+" and plus["verdict"] == "falsified"
    assert plus["metrics"]["threshold"] == pytest.approx(0.5, abs=0.02)
    assert minus["verdict"] == "no_counterexample"
    cases = loop["evidence"]["cases"]
    assert "escape" not in {c["kind"] for c in cases}
    unbounded = [c for c in cases if c["kind"] == "unbounded"]
    assert unbounded
    assert 0.9 <= max(c["growth_rate"] for c in unbounded) <= 1.05


def test_example1_output_tracking_law_leaves_states_unbounded() -> None:
    # y -> r, but the zero dynamics x1' = x1 + x1^3 + r + ... escape in finite time: the
    # check watches every state, not only y.
    code, (loop,) = as_written("example1-nmp.yaml")
    assert code == 0 and loop["verdict"] == "falsified"
    assert loop["evidence"]["cases"][0]["kind"] == "escape"


@pytest.mark.slow
def test_example1_augmented_design_is_bounded(run_cli, db_path: Path) -> None:
    code, (loop,) = check(run_cli, db_path, "example1-nmp.yaml", "--set", "augmented=1")
    assert code == 0  # the design verdict: --set changes the design, its expect: is moot
    assert loop["verdict"] == "no_counterexample"


@pytest.mark.slow
def test_example14_no_counterexample_in_1000_samples() -> None:
    # C_P = I + (.)^3: y' = -y^3 + O(y^2) for large |y| whatever |u1|, |u2| <= 1.
    code, (loop,) = as_written("example14.yaml")  # every check: its expectations hold
    assert code == 0 and loop["verdict"] == "no_counterexample"
    assert loop["metrics"]["samples"] >= 1000
    assert loop["metrics"]["failure_bound"] <= 3.0 / 1000


SCHEMES = ("state-x", "observer-x", "observer-xi", "model-follower")


@pytest.mark.slow
def test_appendixA_ranking_of_the_four_schemes_by_theta_hat(run_cli, db_path: Path) -> None:
    paths = [str(SPECS / f"appendixA-{scheme}.yaml") for scheme in SCHEMES]
    code, out, _ = run_cli("rank", *paths, "--json")
    assert code == 0
    ranking = json.loads(out)["ranking"]
    largest = {e["spec"].removeprefix("appendixA-"): e["passing"] for e in ranking}
    assert {e["parameter"] for e in ranking} == {"theta_hat"}
    # the report: the state-x scheme is lost by theta_hat = 1.005, the model follower
    # still tracks at theta_hat = 3 (the largest grid value)
    assert largest["state-x"] == 1.0
    assert ranking[-1]["first_failing"] == 1.005
    assert largest["model-follower"] == 3.0
    assert ranking[0]["spec"] == "appendixA-model-follower"
    assert largest["state-x"] <= largest["observer-x"] <= largest["model-follower"]
    assert largest["state-x"] <= largest["observer-xi"] <= largest["model-follower"]
    with sqlite3.connect(db_path) as conn:
        assert conn.execute("select count(*) from runs").fetchone() == (4,)


def test_rank_refuses_a_spec_without_a_sweep(run_cli, db_path: Path) -> None:
    code, _, err = run_cli("rank", str(SPECS / "example11.yaml"))
    assert code == 2
    assert "has no sweep" in err and err.count("\n") == 1
    assert not db_path.exists()


def test_appendixC_sampling_rate_sweep_and_replay(run_cli, db_path: Path, tmp_path: Path
                                                  ) -> None:
    # Appendix C: at 400 Hz (one RK4 step of the controller per sample) the sampled model
    # follower reproduces the continuous loop, which tracks at theta_hat = 1.5 (Appendix
    # A); a 1 Hz zero-order hold is far below the loop's bandwidth (compensator poles
    # near -4 rad/s, a period of 1 s) and must lose it.
    text = (SPECS / "appendixC-discrete-model-follower.yaml").read_text()
    # the spec's own checks and expectations (structure, lyapunov) give way to the sweep
    text = text[:text.index("\nchecks:")] + """
checks:
  montecarlo:
    samples: 1
    families: [zero]
    adversarial: false
    tracking: {final: 0.05}
    extend: 2
    sweep: {parameter: rate_hz, values: [400, 20, 5, 2, 1]}
"""
    assert "sweep: {parameter: rate_hz" in text
    spec = tmp_path / "appendixC-rates.yaml"
    spec.write_text(text)
    code, out, _ = run_cli("check", str(spec), "--json")
    assert code == 1  # no expectation: the failing low rates fail the run
    rows = results(db_path, json.loads(out)["run_id"])
    verdicts = {r["target"]: r["verdict"] for r in rows}
    assert verdicts["rate_hz=400"] == "no_counterexample"
    assert verdicts["rate_hz=1"] == "falsified"
    sweep = rows[-1]["metrics"]
    assert 1 < sweep["limit"] <= 400 and sweep["first_failing"] < sweep["limit"]
    code, out, _ = run_cli("replay", json.loads(out)["run_id"], "--json")
    assert code == 0 and json.loads(out)["exact"] is True
