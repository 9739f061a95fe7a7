"""A sampled loop's search reaches up to near the Nyquist frequency, and a spec sets a
family's options under the montecarlo check (validated)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from nlverify.falsify.cases import family_settings, random_cases
from nlverify.model.build import build_system
from nlverify.spec.load import load_spec_text
from tests.conftest import stored_results

SPEC = """nlverify: 1
name: sampled-nyquist
plant:
  states: {x: 0}
  inputs: [u]
  outputs: {y: x}
  dynamics: {x: "-x + u"}
controller:
  map: "-0.5*y"
  sampling: {rate_hz: 100, method: euler}
disturbances: {u2: {bound: 0.1}}
checks:
  montecarlo:
    samples: 20
    families: [sinusoid, noise]
    optimizer_iterations: 1
OPTIONS"""


def test_sampled_defaults_reach_near_nyquist() -> None:
    settings = family_settings(["sinusoid", "noise", "constant"], {}, 100.0, 20.0)
    assert settings["sinusoid"]["fmax"] == pytest.approx(0.95 * 50)
    assert settings["noise"]["bandwidth"] == pytest.approx(0.95 * 50)
    assert family_settings(["sinusoid"], {}, None, 20.0)["sinusoid"] == {}
    # a slow sampler keeps the continuous defaults (2 and 5 Hz) as the floor
    assert family_settings(["sinusoid"], {}, 1.0, 20.0)["sinusoid"]["fmax"] == 2.0
    system = build_system(load_spec_text(SPEC.replace("OPTIONS", ""), file="s.yaml"))
    cases = random_cases(system.loop, ["sinusoid"], 200, 0, 20.0,
                         family_settings(["sinusoid"], {}, 100.0, 20.0))
    (u2,) = np.flatnonzero(system.loop.w_bound > 0)
    f = cases.batch.params["frequency"][:, 0, u2]
    # log-uniform on [0.01, 47.5] Hz: P(f > 20) = ln(47.5/20)/ln(4750) = 0.10 per draw
    assert f.max() <= 47.5 and np.mean(f > 20) == pytest.approx(0.10, abs=0.06)


def _run(run_cli: Any, db_path: Path, tmp_path: Path, options: str) -> tuple[int, Any, str]:
    spec = tmp_path / "nyq.yaml"
    spec.write_text(SPEC.replace("OPTIONS", options))
    code, out, err = run_cli("check", str(spec), "--json")
    (row,) = stored_results(db_path, json.loads(out)["run_id"], "montecarlo")
    return code, row, err


def test_spec_family_options_drive_the_search(run_cli, db_path: Path, tmp_path: Path
                                              ) -> None:
    code, row, err = _run(run_cli, db_path, tmp_path, """    family_options:
      sinusoid: {fmin: 40, fmax: 45}
      noise: {bandwidth: 30, components: 4}
""")
    assert code == 0, err
    settings = row["evidence"]["settings"]["family_options"]
    assert settings["sinusoid"] == {"fmax": 45.0, "fmin": 40.0}
    assert settings["noise"] == {"bandwidth": 30.0, "components": 4.0}
    for case in row["evidence"]["cases"]:
        params = case["disturbance"]["params"]
        f = np.asarray(params.get("frequency", [[0.0]]))
        if case["family"] in ("sinusoid", "adversarial") or case["stage"] == "optimizer":
            nonzero = f[f > 0]
            assert nonzero.size and np.all((40 <= nonzero) & (nonzero <= 45))


@pytest.mark.parametrize(("options", "message"), [
    ("    family_options: {sinusoid: {fmax: 50, bogus: 1}}\n", "has no option 'bogus'"),
    ("    family_options: {sinusoid: {fmin: 5, fmax: 1}}\n", "fmin <= fmax"),
    ("    family_options: {sinusoid: {fmax: \"50\"}}\n", "sinusoid.fmax"),
    ("    family_options: {noise: {components: 2.5}}\n", "whole number"),
    ("    family_options: {piecewise: {horizon: 5}}\n", "campaign's horizon"),
    ("    family_options: {sine: {fmax: 5}}\n", "family_options"),
])
def test_bad_family_options_are_located_spec_errors(run_cli, db_path: Path, tmp_path: Path,
                                                    options: str, message: str) -> None:
    spec = tmp_path / "nyq.yaml"
    spec.write_text(SPEC.replace("OPTIONS", options))
    code, _, err = run_cli("check", str(spec))
    assert code == 2 and message in err and err.count("\n") == 1
    assert "nyq.yaml:" in err
    assert not db_path.exists()
