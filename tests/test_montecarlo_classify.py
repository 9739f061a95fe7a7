"""Classification and equilibria against closed forms (library level, fast)."""

from __future__ import annotations

import numpy as np
import pytest

from nlverify.falsify.cases import CaseBatch, initial_states
from nlverify.falsify.classify import classify
from nlverify.falsify.equilibria import newton_equilibria
from nlverify.falsify.options import MonteCarloOptions
from nlverify.falsify.simulate import Simulator
from nlverify.model.build import build_system
from nlverify.sim.disturbances import constant
from nlverify.spec.load import load_spec_file
from tests.conftest import SPECS


@pytest.fixture(scope="module")
def example11():
    return build_system(load_spec_file(SPECS / "example11.yaml"))


def test_equilibria_of_example11_match_the_closed_form(example11) -> None:
    # y' = -(1 + 2 u2) y - u2 - u2^2 + u1: y* = (u1 - u2 - u2^2)/(1 + 2 u2), eigenvalue
    # -(1 + 2 u2)
    u1, u2 = np.meshgrid(np.linspace(-1, 1, 5), [-1.0, -0.7, -0.45, 0.0, 0.3, 1.0])
    w = np.column_stack([u1.ravel(), u2.ravel()])
    eq = newton_equilibria(example11.loop, 0.0, np.zeros((len(w), 1)), w)
    assert eq.converged.all()
    expected = (w[:, 0] - w[:, 1] - w[:, 1] ** 2) / (1 + 2 * w[:, 1])
    np.testing.assert_allclose(eq.x[:, 0], expected, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(eq.abscissa, -(1 + 2 * w[:, 1]), rtol=1e-9)
    assert (eq.stable == (w[:, 1] > -0.5)).all()


def test_example11_constant_biases_classified_by_the_sign_of_1_plus_2u2(example11) -> None:
    w = np.array([[1.0, -0.45], [-1.0, -0.45], [1.0, 0.0], [0.0, -0.4],
                  [0.0, -0.5], [0.0, -0.52], [1.0, -0.7], [-1.0, -1.0]])
    cases = CaseBatch("test", constant(w), initial_states(example11.loop, np.zeros((8, 0))),
                      np.arange(8))
    sim = Simulator(example11, MonteCarloOptions())
    judged = classify(sim, cases, sim.run(cases))
    assert list(judged.kind) == ["bounded"] * 4 + ["unbounded"] * 4
    # exponential growth at rate -(1 + 2 u2) = 0.4 and 1, not a finite escape
    np.testing.assert_allclose(judged.growth_rate[6:], [0.4, 1.0], rtol=0.05)


def test_finite_escape_is_told_from_exponential_growth() -> None:
    system = build_system(load_spec_file(SPECS / "example2-observer-cubic.yaml"))
    loop = system.loop
    x0 = initial_states(loop, np.array([[0.5], [10.0]]))  # d(0): below / far above critical
    cases = CaseBatch("test", constant(np.zeros((2, len(loop.w)))), x0, np.arange(2))
    sim = Simulator(system, MonteCarloOptions())
    judged = classify(sim, cases, sim.run(cases))
    assert list(judged.kind) == ["bounded", "escape"]

