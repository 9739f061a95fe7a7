"""Tracking is judged as sup |r - y| over a final window, not at the instant T.

Closed forms: the oscillator x1' = w x2, x2' = -w x1 from x1(0) = 1/2 gives
r - y = -x1 = -cos(w t)/2; with w = (pi/2 + 12 pi)/20 it is 0 at T = 20, while its sup over
[18, 20] is 1/2 (the peak at t = 12 pi / w = 19.2). The lag x' = 0.1 (1 - x) from 0 gives
r - y = e^(-t/10): sup over [18, 20] is e^(-1.8), over [16, 18] e^(-1.6).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest

from tests.conftest import stored_results

OMEGA = (math.pi / 2 + 12 * math.pi) / 20

CYCLE = f"""nlverify: 1
name: limit-cycle-near-r
plant:
  states: {{x1: 0.5, x2: 0}}
  inputs: [u]
  outputs: {{y: "1 + x1"}}
  dynamics: {{x1: "{OMEGA!r}*x2", x2: "-{OMEGA!r}*x1 + u"}}
controller: {{map: "0*y"}}
reference: {{step: 1.0}}
checks:
  montecarlo:
    samples: 1
    families: [zero]
    adversarial: false
    tracking: TRACKING
"""

LAG = """nlverify: 1
name: slow-lag
plant:
  states: {x: 0}
  inputs: [u]
  outputs: {y: x}
  dynamics: {x: "u"}
controller: {map: "0.1*e"}
reference: {step: 1.0}
checks:
  montecarlo:
    samples: 1
    families: [zero]
    adversarial: false
    tracking: {final: 0.05}
"""


def _loop(run_cli: Any, db_path: Path, path: Path) -> tuple[int, dict[str, Any]]:
    code, out, err = run_cli("check", str(path), "--json", "--only", "montecarlo")
    assert code in (0, 1), err
    (row,) = stored_results(db_path, json.loads(out)["run_id"], "montecarlo")
    return code, row


def test_a_limit_cycle_passing_near_r_at_T_fails(run_cli, db_path: Path, tmp_path: Path
                                                 ) -> None:
    spec = tmp_path / "cycle.yaml"
    spec.write_text(CYCLE.replace("TRACKING", "{final: 0.05}"))
    code, row = _loop(run_cli, db_path, spec)
    assert code == 1 and row["verdict"] == "falsified"
    (case,) = row["evidence"]["cases"]
    assert case["kind"] == "tracking"
    assert abs(case["metrics"]["final_error"]) < 1e-6  # r(T) = y(T): the old test passed
    # h = 1e-3 grid: the sampled sup is within (1 - cos(w h / 2)) / 2 < 1e-6 of 1/2
    assert case["metrics"]["window_error"] == pytest.approx(0.5, abs=1e-6)
    assert row["evidence"]["settings"]["tracking_window"] == [18.0, 20.0]
    assert "over [18, 20] = 0.5" in case["reason"]
    assert "shrinking" not in case["reason"]
    # A window of 0.4 s: cos(w t) = sin(w (20 - t)) there (w 20 = 12.5 pi), so the sup
    # over [19.6, 20] of |cos(w t)|/2 is sin(0.4 w)/2 (0.4 w < pi/2)
    short = tmp_path / "short.yaml"
    short.write_text(CYCLE.replace("TRACKING", "{final: 0.4, window: 0.4}"))
    code, row = _loop(run_cli, db_path, short)
    assert code == 0 and row["verdict"] == "no_counterexample"
    assert row["evidence"]["settings"]["tracking_window"] == pytest.approx([19.6, 20.0])
    assert row["metrics"]["worst_window_error"] == pytest.approx(
        abs(math.sin(OMEGA * 0.4)) / 2, abs=1e-6)


def test_a_still_shrinking_error_says_so(run_cli, db_path: Path, tmp_path: Path) -> None:
    spec = tmp_path / "lag.yaml"
    spec.write_text(LAG)
    code, row = _loop(run_cli, db_path, spec)
    assert code == 1
    (case,) = row["evidence"]["cases"]
    assert case["metrics"]["window_error"] == pytest.approx(math.exp(-1.8), rel=1e-9)
    assert "still shrinking at T" in case["reason"]
    assert f"{math.exp(-1.6):.4g} over [16, 18]" in case["reason"]


def test_a_window_without_a_final_bound_is_refused(run_cli, db_path: Path, tmp_path: Path
                                                   ) -> None:
    spec = tmp_path / "bad.yaml"
    spec.write_text(CYCLE.replace("TRACKING", "{sup: 0.1, window: 2}"))
    code, _, err = run_cli("check", str(spec))
    assert code == 2 and "give tracking.final as well" in err and err.count("\n") == 1
    spec.write_text(CYCLE.replace("TRACKING", "{final: 0.1, window: 30}"))
    code, _, err = run_cli("check", str(spec))
    assert code == 2 and "must not exceed the horizon" in err
    assert not db_path.exists()
