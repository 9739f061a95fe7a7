"""Accuracy of the engines against closed forms and an independent solver."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.signal

from nlverify.errors import SolverError
from nlverify.model.build import build_system
from nlverify.model.system import System
from nlverify.sim.disturbances import constant, draw
from nlverify.sim.engine import SimulationSettings, simulate_batch
from nlverify.spec.load import load_spec_file
from tests.conftest import SPECS
from tests.hang import no_hang

ESCAPE = """
nlverify: 1
name: escape
plant:
  states: {x: 0.5}
  inputs: [u]
  outputs: {y: x}
  dynamics: {x: "x**2 + u"}
controller: {gain: 0}
"""


def spec_system(path: Path, **overrides: float) -> System:
    return build_system(load_spec_file(str(path)), overrides)


@pytest.mark.parametrize("engine", ["fast", "reference"])
def test_finite_escape_of_x_squared_at_one_over_x0(tmp_path: Path, engine: str) -> None:
    (tmp_path / "escape.yaml").write_text(ESCAPE)
    system = spec_system(tmp_path / "escape.yaml")
    # x' = x^2: x(t) = x0 / (1 - x0 t) escapes at 1/x0 and reaches 1e6 at 1/x0 - 1e-6;
    # from x0 = -1 it decays as -1/(1 + t) (and must not be poisoned by the others).
    x0 = np.array([[0.5], [-1.0], [0.25]])
    with no_hang("simulating up to the escape", seconds=120):
        result = simulate_batch(system, draw("zero", 3, system.loop.w_bound, seed=0),
                                SimulationSettings(horizon=5.0, dt=1e-3), x0=x0,
                                engine=engine)
    np.testing.assert_array_equal(result.diverged, [True, False, True])
    expected = np.array([2.0, 4.0]) - 1e-6
    # The fixed-step engine sees the escape at the end of the step that crosses the bound.
    tol = 2e-3 if engine == "fast" else 1e-5
    np.testing.assert_allclose(result.escape_time[[0, 2]], expected, atol=tol)
    np.testing.assert_allclose(result.final_state[1], [-1 / 6], rtol=1e-9)
    assert np.isinf(result.sup_error[0]) and np.isnan(result.final_error[0])


def test_appendix_a_at_theta_hat_1_is_the_linear_loop_of_1_over_s3_with_C(
        ) -> None:
    # With θ̂ = θ the plant and its model start together and stay together: y = y_m,
    # and y_m is the step response of the linear loop 1/s³ with C(s).
    system = spec_system(SPECS / "appendixA-model-follower.yaml", theta_hat=1.0)
    settings = SimulationSettings(horizon=20.0, dt=1e-3, keep=("nominal",),
                                  sampling="continuous")
    result = simulate_batch(system, draw("zero", 1, system.loop.w_bound, seed=0), settings)
    trace = result.traces["nominal"]
    num = np.array([70.2223, 40.0553, 10.0])
    den = np.array([1.0, 9.5219, 35.3333, 66.6297])
    loop = scipy.signal.TransferFunction(num, np.polyadd(np.polymul(den, [1, 0, 0, 0]), num))
    _, y = scipy.signal.step(loop, T=trace.t)
    np.testing.assert_allclose(trace.y[:, 0], y, atol=1e-6)
    np.testing.assert_allclose(result.final_error, 1.0 - y[-1], atol=1e-6)


def test_sampled_rk4_at_400_hz_reproduces_the_continuous_loop_euler_at_100_hz_does_not(
        ) -> None:
    system = spec_system(SPECS / "appendixA-model-follower.yaml")  # θ̂ = 1.5
    zero = draw("zero", 1, system.loop.w_bound, seed=0)

    def path(sampling: object) -> tuple[np.ndarray, np.ndarray]:
        s = SimulationSettings(horizon=20.0, dt=2.5e-4, keep=("0",), sampling=sampling)
        trace = simulate_batch(system, zero, s).traces["0"]
        return trace.t, trace.y[:, 0]

    t, y = path("continuous")
    deviation = {}
    for sampling in ((400.0, "rk4"), (100.0, "euler")):
        ts, ys = path(sampling)
        deviation[sampling[1]] = np.max(np.abs(np.interp(t, ts, ys) - y))
    # The hold delays u by Ts/2 on average: an O(Ts) deviation, 0.3% of the unit step at
    # 400 Hz. Forward Euler at 100 Hz is first order in a four times longer period.
    assert deviation["rk4"] < 3e-3
    assert deviation["euler"] > 0.01 and deviation["euler"] > 5 * deviation["rk4"]


# Sliding-mode control (sign of y - r) has no classical solution for an adaptive solver to
# converge to; it is checked separately below.
DISCONTINUOUS = {"sec233-nonlinear-damping.yaml"}
# The adaptive designs need their own step (2.5e-4: the update law subtracts two large
# filtered signals) and the testbed its stiff flexible modes; both are checked against
# solve_ivp at their steps in tests/test_adaptive.py and tests/test_identifier.py.
OWN_STEP = ("appendixA-adaptive-", "appendixC-testbed")
CATALOG = sorted(p.name for p in SPECS.glob("*.yaml")
                 if p.name not in DISCONTINUOUS and not p.stem.startswith(OWN_STEP))


def test_reference_engine_gives_up_on_sliding_mode_instead_of_hanging() -> None:
    system = spec_system(SPECS / "sec233-nonlinear-damping.yaml")
    batch = draw("constant", 1, system.loop.w_bound, seed=1)
    settings = SimulationSettings(horizon=4.0, max_evaluations=20_000)
    with pytest.raises(SolverError, match="discontinuous right-hand side"):
        simulate_batch(system, batch, settings, engine="reference")
    # The fast engine chatters around y = r within O(h) and tracks (docs/catalog.md: δ = 1).
    fast = simulate_batch(system, batch, settings)
    assert not fast.diverged[0] and abs(fast.final_error[0]) < 1e-2


@pytest.mark.parametrize("name", CATALOG)
def test_fast_engine_agrees_with_the_reference_on_the_catalog(name: str) -> None:
    system = spec_system(SPECS / name)
    batch = draw("constant", 3, system.loop.w_bound, seed=11, scale=0.5)
    sampled = system.sampling is not None
    settings = SimulationSettings(horizon=1.0 if sampled else 4.0, dt=None if sampled else
                                  1e-3, divergence_threshold=1e4)
    fast = simulate_batch(system, batch, settings)
    ref = simulate_batch(system, batch, settings, engine="reference")
    np.testing.assert_array_equal(fast.diverged, ref.diverged)
    ok = ~fast.diverged
    # RK4 at h <= 1e-3 on these smooth loops: global error far below 1e-6.
    scale = np.maximum(1.0, np.abs(ref.final_state[ok]))
    np.testing.assert_array_less(np.abs(fast.final_state[ok] - ref.final_state[ok]) / scale,
                                 1e-6)
    np.testing.assert_allclose(fast.sup_state[ok], ref.sup_state[ok], rtol=1e-6, atol=1e-9)
    # An escape is seen within a step (fast) of the located event (reference).
    np.testing.assert_allclose(fast.escape_time[~ok], ref.escape_time[~ok],
                               atol=2 * fast.grid.h if fast.grid else 0)


def test_exponential_growth_reaches_the_threshold_at_the_closed_form_time() -> None:
    system = spec_system(SPECS / "example11.yaml")
    # Example 11 with u2 = -0.6: y' = 0.2 y + 0.24, y = 1.2 (e^{0.2 t} - 1), which reaches
    # 10 at t = 5 ln(11.2 / 1.2); with u2 = 0 the loop is y' = -y from y(0) = 0.
    result = simulate_batch(system, constant(np.array([[0.0, -0.6], [0.0, 0.0]])),
                            SimulationSettings(horizon=15.0, divergence_threshold=10.0))
    np.testing.assert_array_equal(result.diverged, [True, False])
    np.testing.assert_allclose(result.escape_time[0], 5 * np.log(11.2 / 1.2), atol=2e-3)
    assert result.sup_state[1, 0] == 0.0


def test_trajectories_are_the_same_whatever_batch_and_engine_path(tmp_path: Path) -> None:
    system = spec_system(SPECS / "appendixC-discrete-model-follower.yaml")
    settings = SimulationSettings(horizon=1.0, error_estimate=True)
    bounds = np.array([0.2, 0.1])
    whole = simulate_batch(system, draw("multisine", 6, bounds, seed=5), settings)
    tail = simulate_batch(system, draw("multisine", 3, bounds, seed=5, start=3), settings)
    np.testing.assert_array_equal(whole.final_state[3:], tail.final_state)
    np.testing.assert_array_equal(whole.sup_error[3:], tail.sup_error)
    numpy = simulate_batch(system, draw("multisine", 3, bounds, seed=5, start=3), settings,
                           engine="numpy")
    np.testing.assert_allclose(numpy.final_state, tail.final_state, rtol=1e-10, atol=1e-12)
    assert whole.step_halving_error is not None and 0 <= whole.step_halving_error < 1e-6


def test_per_trajectory_parameters_match_separate_builds() -> None:
    loaded = load_spec_file(str(SPECS / "appendixC-discrete-model-follower.yaml"))
    symbolic = build_system(loaded, symbolic=["theta_hat"])
    values = np.array([1.0, 2.0, 3.0])
    zero = draw("zero", 3, symbolic.loop.w_bound, seed=0)
    settings = SimulationSettings(horizon=3.0)
    batch = simulate_batch(symbolic, zero, settings, parameters={"theta_hat": values})
    for k, v in enumerate(values):
        single = simulate_batch(build_system(loaded, {"theta_hat": float(v)}),
                                zero.select([k]), settings)
        np.testing.assert_allclose(batch.final_state[k], single.final_state[0], rtol=1e-12,
                                   atol=1e-14)


SAMPLED_LTI = """
nlverify: 1
name: sampled-lti
plant:
  states: {x1: 0, x2: 0}
  inputs: [u]
  outputs: {y: x1}
  dynamics: {x1: "x2", x2: "-3*x2 + u"}
controller:
  tf: {num: [4, 2], den: [1, 5]}
  sampling: {rate_hz: 20, method: METHOD}
reference: {step: 1.0}
"""


@pytest.mark.parametrize("method", ["zoh", "tustin"])
def test_sampled_lti_loop_matches_the_exact_discrete_recursion(tmp_path: Path,
                                                              method: str) -> None:
    (tmp_path / "s.yaml").write_text(SAMPLED_LTI.replace("METHOD", method))
    system = spec_system(tmp_path / "s.yaml")
    result = simulate_batch(system, draw("zero", 1, system.loop.w_bound, seed=0),
                            SimulationSettings(horizon=3.0, substeps=40))
    # With u held the plant is exactly its ZOH discretization; the controller is the
    # cont2discrete of C(s) = (4 s + 2)/(s + 5) on the held error e_k = 1 - y_k.
    Ap, Bp = np.array([[0.0, 1.0], [0.0, -3.0]]), np.array([[0.0], [1.0]])
    Ad, Bd, *_ = scipy.signal.cont2discrete((Ap, Bp, np.eye(2), np.zeros((2, 1))), 0.05)
    Ac, Bc, Cc, Dc, _ = scipy.signal.cont2discrete(
        scipy.signal.tf2ss([4.0, 2.0], [1.0, 5.0]), 0.05,
        method="bilinear" if method == "tustin" else "zoh")
    xp, xc = np.zeros(2), np.zeros(1)
    for _ in range(60):
        e = 1.0 - xp[0]
        u = (Cc @ xc + Dc[:, 0] * e)[0]
        xp, xc = Ad @ xp + Bd[:, 0] * u, Ac @ xc + Bc[:, 0] * e
    np.testing.assert_allclose(result.final_state[0], [*xp, *xc], rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(result.final_error[0], 1.0 - xp[0], rtol=1e-9, atol=1e-11)
