"""Parameters and discretized matrices reach the simulation kernels as the doubles they are
(no 15-digit rounding on the way through sympy)."""

from __future__ import annotations

import json
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
import scipy.signal

from nlverify.sim.compiled_model import sim_model
from nlverify.sim.scalar import scalar_functions
from tests.conftest import system_of

K = 0.12345678901234567  # 17 significant digits; 15 would give 0.123456789012346

ODE = f"""nlverify: 1
name: precise
parameters: {{k: {K!r}}}
plant:
  states: {{x1: 1.0}}
  inputs: [u]
  outputs: {{y: x1}}
  dynamics: {{x1: "-k*x1 + u"}}
controller:
  map: ["0*e"]
"""

SAMPLED = """nlverify: 1
name: sampled
plant: {class: L, P: {tf: {num: [1.0], den: [1.0, 1.0]}}, F: ["0"]}
controller:
  tf:
    num: [0.7071067811865476, 1.2345678901234567]
    den: [1.0, 3.3333333333333335, 2.718281828459045]
  sampling: {rate_hz: 7.3, method: METHOD}
"""


def test_a_parameter_reaches_the_kernel_unrounded(tmp_path: Path) -> None:
    path = tmp_path / "p.yaml"
    path.write_text(ODE)
    model = sim_model(system_of(path), "continuous")
    rhs = scalar_functions(model)["rhs"]
    (value,) = rhs(0.0, np.array([1.0]), np.zeros(0), np.zeros(len(model.w)), np.zeros(0))
    assert value == -K  # bit for bit


def test_discretized_controller_matrices_reach_the_kernel_unrounded(tmp_path: Path) -> None:
    for method, name in (("zoh", "zoh"), ("tustin", "bilinear")):
        path = tmp_path / f"{method}.yaml"
        path.write_text(SAMPLED.replace("METHOD", method))
        system = system_of(path)
        model = sim_model(system)
        step = scalar_functions(model)["control_rhs"]
        lti = system.controller_lti
        assert lti is not None
        Ad, Bd, *_ = scipy.signal.cont2discrete((lti.A, lti.B, lti.C, lti.D), 1 / 7.3,
                                                method=name)
        w = np.zeros(len(model.w))
        for i in range(2):  # columns of Ad: x_c = e_i, ŷ = 0, r = 0
            got = step(0.0, np.eye(2)[i], np.zeros(1), w, np.zeros(0))
            np.testing.assert_array_equal(np.array(got), Ad[:, i])
        got = step(0.0, np.zeros(2), np.ones(1), w, np.zeros(0))  # ŷ = 1: e = -1
        np.testing.assert_array_equal(np.array(got), -Bd[:, 0])


def test_simulate_runs_the_parameter_as_written(run_cli, tmp_path: Path) -> None:
    # x1' = 1e15 (k - 0.123456789012346): -0.34 for the double k is, 0 had k been rounded
    # to 15 digits on the way (RK4 is exact for a constant rate, up to summation).
    path = tmp_path / "p.yaml"
    path.write_text(ODE.replace('"-k*x1 + u"', '"1e15*(k - 0.123456789012346) + u"'))
    code, out, err = run_cli("simulate", str(path), "--json", "--horizon", "1")
    assert code == 0, err
    (trajectory,) = json.loads(out)["trajectories"]
    rate = float(10**15 * (Fraction(repr(K)) - Fraction("0.123456789012346")))
    assert rate == pytest.approx(-0.34, abs=0.01)
    assert trajectory["final_state"]["x1"] == pytest.approx(1.0 + rate, abs=1e-12)
