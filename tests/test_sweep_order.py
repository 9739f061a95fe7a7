"""Sweeps read the grid as written: passing intervals and the limit away from the start.

Expected verdicts are closed forms: x' = (k^2 - 4) x + u1 is stable iff |k| < 2; the
Euler-sampled x' = u, u = k y_hat at 10 Hz is x[n+1] = (1 + 0.1 k) x[n] + ..., stable iff
-20 < k < 0.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from nlverify.falsify.sweep import monotone, sweep_outcome
from tests.conftest import stored_results

BAND = """nlverify: 1
name: sweep-band
parameters: {k: 0.0}
plant:
  states: {x: 0}
  inputs: [u]
  outputs: {y: x}
  dynamics: {x: "(k*k - 4)*x + u"}
controller: {map: "0*y"}
disturbances: {u1: {bound: 0.5}}
checks:
  montecarlo:
    samples: 4
    families: [constant]
    adversarial: false
    sweep: {parameter: k, values: VALUES}
"""

NEGATIVE = """nlverify: 1
name: sweep-negative
parameters: {k: -1.0}
plant:
  states: {x: 0}
  inputs: [u]
  outputs: {y: x}
  dynamics: {x: "u"}
controller:
  map: "k*y"
  sampling: {rate_hz: 10, method: euler}
disturbances: {u1: {bound: 0.5}, u2: {bound: 0.5}}
checks:
  montecarlo:
    samples: 4
    families: [constant]
    adversarial: false
    sweep: {parameter: k, values: [-5, -19, -19.5, -20.5, -21]}
"""


def test_outcome_in_written_order() -> None:
    out = sweep_outcome([3.0, 1.0, -1.0, -3.0], [False, True, True, False])
    assert out.intervals == ((1.0, -1.0),) and out.limit is None
    assert out.first_failing == 3.0 and out.passing_text() == "1 to -1"
    out = sweep_outcome([-1.0, -2.0, -3.0], [True, True, False])
    assert (out.limit, out.first_failing) == (-2.0, -3.0)
    out = sweep_outcome([400.0, 20.0, 5.0, 1.0], [True, False, True, False])
    assert out.intervals == ((400.0, 400.0), (5.0, 5.0)) and out.limit == 400.0
    assert sweep_outcome([1.0, 2.0], [True, True]).first_failing is None
    assert monotone([3, 1, -1]) and monotone([1]) and not monotone([1, 3, 2])


def _sweep(run_cli: Any, db_path: Path, path: Path) -> tuple[int, list[dict[str, Any]]]:
    code, out, err = run_cli("check", str(path), "--json", "--only", "montecarlo")
    assert code in (0, 1), err
    return code, stored_results(db_path, json.loads(out)["run_id"], "montecarlo")


def test_band_of_stability_is_an_interval_of_the_grid(run_cli, db_path: Path,
                                                      tmp_path: Path) -> None:
    spec = tmp_path / "band.yaml"
    spec.write_text(BAND.replace("VALUES", "[3, 1, -1, -3]"))
    code, rows = _sweep(run_cli, db_path, spec)
    verdicts = {r["target"]: r["verdict"] for r in rows}
    assert verdicts["k=3"] == verdicts["k=-3"] == "falsified"
    assert verdicts["k=1"] == verdicts["k=-1"] == "no_counterexample"
    sweep = rows[-1]
    assert code == 1 and "limit" not in sweep["metrics"]
    assert sweep["metrics"]["first_failing"] == 3
    assert sweep["evidence"]["intervals"] == [[1, -1]]


def test_negative_sampled_gain_holds_down_to_minus_twenty(run_cli, db_path: Path,
                                                          tmp_path: Path) -> None:
    spec = tmp_path / "negative.yaml"
    spec.write_text(NEGATIVE)
    code, out, _ = run_cli("check", str(spec), "--only", "montecarlo")
    assert "holds from k = -5 to -19.5, first failure at -20.5" in " ".join(out.split())
    _, rows = _sweep(run_cli, db_path, spec)
    sweep = rows[-1]
    assert sweep["metrics"]["limit"] == -19.5 and sweep["metrics"]["first_failing"] == -20.5
    assert sweep["evidence"]["intervals"] == [[-5, -19.5]]
    assert sweep["evidence"]["passing"] == -19.5 and sweep["evidence"]["downward"]


@pytest.mark.parametrize("grid", ["[1, 3, 2]", "[1, 1, 2]"])
def test_a_grid_that_is_not_monotone_is_a_spec_error(run_cli, db_path: Path, tmp_path: Path,
                                                     grid: str) -> None:
    spec = tmp_path / "bad.yaml"
    spec.write_text(BAND.replace("VALUES", grid))
    code, _, err = run_cli("check", str(spec))
    assert code == 2 and err.count("\n") == 1
    assert "bad.yaml:" in err and "strictly increasing or strictly decreasing" in err
    assert not db_path.exists()
