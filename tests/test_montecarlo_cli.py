"""The montecarlo check through the CLI on variants of Example 11 (written here so that
each test states its model), against the closed form of the loop; replay; bad options.

The catalog's specs are exercised in test_montecarlo_catalog.py.
"""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.conftest import example11_spec, stored_results

EXAMPLE11 = example11_spec("example11-mc", u2_bound="U2", checks="{montecarlo: OPTIONS}",
                           tail="expect: {montecarlo: EXPECT}\n")


def write(tmp_path: Path, text: str, **subs: Any) -> str:
    for key, value in subs.items():
        text = text.replace(key, str(value))
    path = tmp_path / "spec.yaml"
    path.write_text(text)
    return str(path)


def stored(db_path: Path, run_id: str) -> list[dict[str, Any]]:
    return stored_results(db_path, run_id, "montecarlo")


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
    # No failure in n samples: P(no failure | p) = (1 - p)^n = 0.05 at the 95% bound.
    assert (1 - loop["metrics"]["failure_bound"]) ** n == pytest.approx(0.05, rel=1e-9)
    assert loop["metrics"]["failure_bound"] == pytest.approx(3.0 / n, rel=0.05)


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


def test_check_bisect_flag_keeps_the_spec_bisect_options(run_cli, db_path: Path,
                                                         tmp_path: Path) -> None:
    # The spec bisects u1 negative-only; --bisect u2 changes the channel and keeps the sign:
    # one bisection target (u2-), not both directions, found within the threshold -1/2.
    spec = write(tmp_path, EXAMPLE11, U2=1.0, EXPECT="falsified", OPTIONS=(
        "{samples: 20, adversarial: false, bisect: {channel: u1, sign: negative}}"))
    code, out, _ = run_cli("check", spec, "--json", "--bisect", "u2")
    assert code == 0, out
    targets = [r["target"] for r in stored(db_path, json.loads(out)["run_id"])]
    assert targets == ["loop", "bisect:u2-"]
