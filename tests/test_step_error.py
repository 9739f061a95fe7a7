"""The step-halving error estimate sees the error along the trajectory; RK4 beyond its
stability region warns with a step that would do.

Closed forms: x' = k (1 - x) from 0 under fixed-step RK4 at step h is
x_n = 1 - R(-k h)^n with R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24; exactly 1 - e^(-k t).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from nlverify.sim.step_stability import amplification, largest_stable_step

SPEC = """nlverify: 1
name: fast-pole
parameters: {k: 299.0}
plant:
  states: {x: 0}
  inputs: [u]
  outputs: {y: x}
  dynamics: {x: "u"}
controller: {map: "k*e"}
reference: {step: 1.0}
"""


def rk4(k: float, h: float, steps: int) -> np.ndarray:
    return 1 - amplification(-k * h).real ** np.arange(steps + 1)


def _simulate(run_cli: Any, tmp_path: Path, *args: str) -> tuple[dict[str, Any], str]:
    spec = tmp_path / "pole.yaml"
    spec.write_text(SPEC)
    code, out, err = run_cli("simulate", str(spec), "--json", *args)
    assert code == 0, err
    return json.loads(out), err


def test_estimate_is_the_sup_over_the_trajectory(run_cli, tmp_path: Path) -> None:
    data, _ = _simulate(run_cli, tmp_path)
    h = 1e-3
    coarse, fine = rk4(299.0, h, 20000), rk4(299.0, h / 2, 40000)[::2]
    exact = 1 - np.exp(-299.0 * h * np.arange(20001))
    expected = np.max(np.abs(coarse - fine))  # the scale of x (and of u / 299) is 1
    assert data["step_halving_error"] == pytest.approx(expected, rel=1e-6)
    # ... and it is the size of the true error (15/16 of it for RK4), 3e-5, where the
    # final states agree to rounding
    true = np.max(np.abs(coarse - exact))
    assert 0.9 * true < data["step_halving_error"] < true
    assert abs(coarse[-1] - fine[-1]) < 1e-15 and true > 3e-5
    assert data["warnings"] == []


def test_rk4_beyond_its_stability_region_warns_with_a_step(run_cli, tmp_path: Path) -> None:
    data, err = _simulate(run_cli, tmp_path, "--set", "k=3000")
    # h lambda = -3 is outside RK4's interval (-2.785, 0): |R(-3)| = 1.375
    assert abs(amplification(-3.0)) == pytest.approx(1.375)
    (warning,) = data["warnings"]
    assert "lambda = -3000" in warning and "1.375 > 1" in warning
    dt = float(warning.rsplit("dt <= ", 1)[1])
    assert dt == pytest.approx(0.9 * 2.785293563 / 3000, rel=1e-3)
    assert data["trajectories"][0]["diverged"]  # what the warning is about
    spec = tmp_path / "pole.yaml"
    code, out, err = run_cli("simulate", str(spec), "--set", "k=3000")
    assert code == 0 and err.startswith("warning: fixed-step RK4 is unstable")
    again, _ = _simulate(run_cli, tmp_path, "--set", "k=3000", "--dt", f"{dt:g}")
    assert again["warnings"] == [] and not again["trajectories"][0]["diverged"]


def test_largest_stable_step_on_the_region_boundary() -> None:
    # the real-axis limit of RK4 is where R(z) = 1 again: the real root of
    # z^3/24 + z^2/6 + z/2 + 1 = 0, near -2.785 ...
    roots = np.roots([1 / 24, 1 / 6, 1 / 2, 1])
    real = roots[np.argmin(np.abs(roots.imag))]
    assert abs(real.imag) < 1e-6
    assert largest_stable_step(-1.0) == pytest.approx(-real.real, rel=1e-9)
    # ... and on the imaginary axis |R(iy)|^2 = 1 - y^6/72 + y^8/576 = 1 at y = sqrt(8)
    assert largest_stable_step(complex(-1e-12, 1.0)) == pytest.approx(np.sqrt(8), rel=1e-6)
