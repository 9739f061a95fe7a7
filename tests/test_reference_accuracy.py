"""The reference engine is the most accurate: its values at the grid instants are checked
interpolants or its own step ends, never an unchecked dense output.

x1' = x2, x2' = -4 x1 - 0.2 x2 + x3, x3' = -150 (x3 - 1) from 0 is linear: x(t) =
x* + expm(A t)(x0 - x*). At rtol 1e-9 DOP853's steps are limited by the fast mode's
stability; its dense output between them was off by 1.7e-4 where its step ends were off
by 1.1e-7 (and the fast engine's RK4 at h = 1e-3 by 1.6e-6).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from nlverify.model.build import build_system
from nlverify.sim.disturbances import draw
from nlverify.sim.engine import SimulationSettings, simulate_batch
from nlverify.spec.load import load_spec_text

SPEC = """nlverify: 1
name: linear-fast-pole
plant:
  states: {x1: 0, x2: 0, x3: 0}
  inputs: [u]
  outputs: {y: x1}
  dynamics: {x1: "x2", x2: "-4*x1 - 0.2*x2 + x3", x3: "-150*x3 + u"}
controller: {map: "150*r"}
reference: {step: 1.0}
"""

A = np.array([[0.0, 1.0, 0.0], [-4.0, -0.2, 1.0], [0.0, 0.0, -150.0]])
B = np.array([0.0, 0.0, 150.0])


def exact(t: float) -> np.ndarray:
    star = np.linalg.solve(A, -B)
    return star + scipy.linalg.expm(A * t) @ (-star)


@pytest.mark.slow
def test_reference_beats_the_fast_engine_against_expm() -> None:
    system = build_system(load_spec_text(SPEC, file="linear.yaml"))
    batch = draw("zero", 1, system.loop.w_bound, seed=0)
    errors = {}
    for engine in ("fast", "reference"):
        result = simulate_batch(system, batch, SimulationSettings(horizon=2.0, keep=("0",)),
                                engine=engine)
        trace = result.traces["0"]
        assert trace.t[-1] == pytest.approx(2.0) and len(trace.t) == 2001
        truth = np.array([exact(t) for t in trace.t])
        errors[engine] = float(np.abs(trace.x - truth).max())
    assert errors["reference"] < 1e-7
    assert errors["reference"] < errors["fast"] / 10
