"""The V̇ samples a level-set certificate stores for its plot are taken under the worst
admissible disturbance, which is what a bound is about, not at w = 0; those of a region
of attraction (a statement about w = 0) at w = 0."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from tests.conftest import Cli

# x' = -x - x^3 + u1, |u1| <= 1/2 (the controller adds nothing): with V = p x^2,
# max over |u1| <= 1/2 of V' = 2 p (-x^2 - x^4 + |x| / 2), positive near 0.
SPEC = """nlverify: 1
name: worst-vdot
plant: {states: {x: 0}, inputs: [u], outputs: {y: x}, dynamics: {x: "-x - x**3 + u"}}
controller: {map: "0*y"}
disturbances: {u1: {bound: 0.5}}
checks: [lyapunov]
"""


def _samples(run_cli: Cli, tmp_path: Path, certificate: str) -> tuple[np.ndarray, float]:
    """The stored V' samples (rows x, V') of the certificate and its P (1 x 1)."""
    spec = tmp_path / "worst.yaml"
    spec.write_text(SPEC)
    code, out, err = run_cli("certify", str(spec), "--certificate", certificate, "--json")
    assert code == 0, err
    _, shown, _ = run_cli("results", "show", json.loads(out)["run_id"], "--json")
    (result,) = json.loads(shown)["results"]
    assert result["verdict"] == "proved", result["summary"]
    evidence = result["evidence"]
    return np.array(evidence["samples"]), evidence["P"][0][0]


def test_ultimate_bound_samples_are_the_worst_case_vdot(run_cli: Cli, tmp_path: Path
                                                       ) -> None:
    samples, p = _samples(run_cli, tmp_path, "ultimate_bound")
    x = samples[:, 0]
    assert len(samples) == 9
    np.testing.assert_allclose(samples[:, 1], 2 * p * (-x**2 - x**4 + np.abs(x) / 2),
                               rtol=1e-12, atol=1e-15)
    assert (samples[np.abs(x) < 0.3, 1] > 0).any()  # at w = 0 V' would be < 0 there


def test_region_of_attraction_samples_are_the_undisturbed_vdot(run_cli: Cli, tmp_path: Path
                                                               ) -> None:
    samples, p = _samples(run_cli, tmp_path, "region_of_attraction")
    x = samples[:, 0]
    assert len(samples) == 9
    np.testing.assert_allclose(samples[:, 1], 2 * p * (-x**2 - x**4), rtol=1e-12,
                               atol=1e-15)
