"""The simulation engines against closed forms."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from nlverify.model.build import build_system
from nlverify.model.system import System
from nlverify.sim.disturbances import constant
from nlverify.sim.engine import SimulationSettings, simulate_batch
from nlverify.spec.load import load_spec_file

LINEAR = """
nlverify: 1
name: linear
plant:
  states: {x1: 1, x2: 0}
  inputs: [u]
  outputs: {y: x1}
  dynamics: {x1: "x2", x2: "-3*x2 + u"}
controller: {gain: 2}
disturbances:
  u1: {bound: 1.0}
"""
# With u = 2 (0 - x1) + u1 the loop is x' = A x + B u1.
A = np.array([[0.0, 1.0], [-2.0, -3.0]])
B = np.array([0.0, 1.0])


def build(tmp_path: Path, text: str, name: str = "spec.yaml", **overrides: float) -> System:
    path = tmp_path / name
    path.write_text(text)
    return build_system(load_spec_file(str(path)), overrides)


@pytest.mark.parametrize("engine", ["numpy", "fast", "reference"])
def test_linear_loop_matches_the_matrix_exponential(tmp_path: Path, engine: str) -> None:
    system = build(tmp_path, LINEAR)
    x0 = np.array([[1.0, 0.0], [-0.5, 2.0]])
    bias = np.array([[0.0, 0.0], [0.7, 0.0]])  # (u1, u2); u2 has bound 0 here
    settings = SimulationSettings(horizon=3.0, dt=1e-2, transient=0.0)
    result = simulate_batch(system, constant(bias), settings, x0=x0, engine=engine)
    # x(T) = e^{AT} x0 + A^{-1} (e^{AT} - I) B d for a constant input d.
    E = scipy.linalg.expm(A * 3.0)
    expected = x0 @ E.T + np.outer(bias[:, 0], np.linalg.solve(A, (E - np.eye(2)) @ B))
    np.testing.assert_allclose(result.final_state, expected, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(result.final_error, -expected[:, 0], rtol=1e-7, atol=1e-9)
    assert not result.diverged.any()
    # sup |x1| over [0, 3] from a fine closed-form grid (the engines sample every dt).
    ts = np.arange(0, 301) * 1e-2
    path = np.array([scipy.linalg.expm(A * t) @ x0[1] + np.linalg.solve(
        A, (scipy.linalg.expm(A * t) - np.eye(2)) @ B) * 0.7 for t in ts])
    np.testing.assert_allclose(result.sup_state[1], np.max(np.abs(path), axis=0), rtol=1e-7)
