"""Slow transients are not divergence (issue 19, class 4): the montecarlo check on loops
whose modes are slow, against independent truths.

* A stable LTI loop with a pole at −0.01 (the plant's) or a slow controller pole, under
  bounded u1, u2, is never ``falsified``: its ℓ₁ bound decides, and it is the ℓ₁ norm of
  the impulse response computed by scipy (``scipy.linalg.expm``); the stored cases'
  peaks, re-simulated by ``solve_ivp`` at rtol 1e-10 from loops written out by hand,
  stay under it.
* A nonlinear loop with the same slow mode (no ℓ₁ bound) is judged on a horizon of ten
  of its time constants, and is not called unbounded either.
* A slowly unstable loop (pole at +0.01) is not called bounded: ``falsified`` with a
  replayable counterexample growing at 0.01/s, or, where the horizon budget stops the
  runs short of its time scale, ``inconclusive`` (docs/verdicts.md: "cannot tell", with
  the reason), never ``no_counterexample``.
* Example 11's divergence stays ``falsified`` (exponential below −0.5, linear at −0.5).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import scipy.linalg
from scipy.integrate import quad, solve_ivp

from nlverify.falsify.cases import CaseBatch, initial_states, random_cases
from nlverify.falsify.classify import KINKED, classify, linear_bound, time_scale
from nlverify.falsify.options import MonteCarloOptions
from nlverify.falsify.simulate import Simulator
from nlverify.model.build import build_system
from nlverify.model.system import System
from nlverify.sim.disturbances import constant, from_cases
from nlverify.spec.load import load_spec_file
from tests.conftest import SPECS, stored_results

pytestmark = pytest.mark.usefixtures("kernel_cache")

Cli = Callable[..., tuple[int, str, str]]

# u = u1 + C(s)(r − y − u2), r = 0. SLOW_PLANT: P = 1/(s − 0.99), C = 1, so that
# y' = −0.01 y + u1 − u2. SLOW_CONTROLLER: P = 1/(s + 1), C = 0.001/(s + 0.01), poles
# −0.999 and −0.01101.
LOOP = """nlverify: 1
name: NAME
plant:
  class: L
  P: {tf: {num: [1.0], den: [1.0, POLE]}}
  F: ["NONLINEAR"]
controller:
  tf: {num: [GAIN], den: CONTROLLER}
disturbances:
  u1: {bound: 1.0}
  u2: {bound: 1.0}
checks:
  structure:
  montecarlo: OPTIONS
"""
SLOW_PLANT = {"NAME": "slow-plant", "POLE": -0.99, "NONLINEAR": "0", "GAIN": 1.0,
              "CONTROLLER": [1.0]}
SLOW_CONTROLLER = {"NAME": "slow-controller", "POLE": 1.0, "NONLINEAR": "0", "GAIN": 0.001,
                   "CONTROLLER": [1.0, 0.01]}
# the same loops written out by hand: x' = A x + B (u1, u2), y = C x
MATRICES = {
    "slow-plant": (np.array([[-0.01]]), np.array([[1.0, -1.0]]), np.array([[1.0]])),
    "slow-controller": (np.array([[-1.0, 0.001], [-1.0, -0.01]]),
                        np.array([[1.0, 0.0], [0.0, -1.0]]), np.array([[1.0, 0.0]])),
}
# slow loops: a plant step of 0.01 s resolves them (and keeps the long runs cheap)
CHEAP = "{samples: 16, optimizer_iterations: 1, optimizer_population: 4, dt: 0.01}"


def spec_text(loop: dict[str, Any], options: str = CHEAP, **changes: Any) -> str:
    text = LOOP
    for key, value in ({**loop, **changes} | {"OPTIONS": options}).items():
        text = text.replace(key, str(value))
    return text


def write(tmp_path: Path, text: str) -> str:
    path = tmp_path / "spec.yaml"
    path.write_text(text)
    return str(path)


def system_of(tmp_path: Path, text: str) -> System:
    return build_system(load_spec_file(write(tmp_path, text)))


def l1_truth(A: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
    """∫₀^∞ |c e^{At} b| dt: the impulse response by scipy (``scipy.linalg.expm``)
    integrated by adaptive quadrature, piece by piece per decade of t, to far past the
    slowest mode (the tail is below e^-40)."""
    def h(t: float) -> float:
        return float(c @ scipy.linalg.expm(A * t) @ b)

    slowest = float(np.min(np.abs(np.linalg.eigvals(A).real)))
    edges = [0.0, *(e for e in 10.0 ** np.arange(-1, 6) if e < 40.0 / slowest),
             40.0 / slowest]
    return sum(quad(lambda t: abs(h(t)), lo, hi, epsabs=1e-14, epsrel=1e-13,
                    limit=500)[0] for lo, hi in zip(edges, edges[1:], strict=False))


def peak_of(name: str, case: dict[str, Any], horizon: float) -> float:
    """sup|y| over [0, horizon] of a stored case, by solve_ivp at rtol 1e-10 on the
    hand-written loop (the disturbance rebuilt from the stored record)."""
    A, B, C = MATRICES[name]
    signal = from_cases([dict(case["disturbance"]) | {"n_channels": 2}])

    def f(t: float, x: np.ndarray) -> np.ndarray:
        return A @ x + B @ signal.evaluate(t)[0]

    t = np.linspace(0.0, horizon, 20_001)
    out = solve_ivp(f, (0.0, horizon), np.asarray(case["x0"], dtype=float), t_eval=t,
                    rtol=1e-10, atol=1e-12, max_step=0.05)
    assert out.success
    return float(np.max(np.abs(C @ out.y)))


@pytest.mark.parametrize("loop", [SLOW_PLANT, SLOW_CONTROLLER], ids=lambda d: d["NAME"])
def test_a_stable_lti_loop_with_a_slow_pole_is_bounded_by_its_l1_bound(
        run_cli: Cli, db_path: Path, tmp_path: Path, loop: dict[str, Any]) -> None:
    code, out, err = run_cli("check", write(tmp_path, spec_text(loop)), "--json")
    assert code == 0, out + err
    run_id = json.loads(out)["run_id"]
    (summary,) = [c["summary"] for c in json.loads(out)["checks"]
                  if c["check"] == "montecarlo"]
    (structure, poles) = stored_results(db_path, run_id, "structure")
    assert poles["verdict"] == "proved"  # the same run proves the poles ...
    (result,) = stored_results(db_path, run_id, "montecarlo")
    assert result["verdict"] == "no_counterexample"  # ... and montecarlo agrees
    assert result["evidence"]["failures"] == {"random": 0, "vertex": 0, "optimizer": 0}
    A, B, C = MATRICES[loop["NAME"]]
    truth = sum(l1_truth(A, B[:, j], C[0]) for j in range(2))  # |u1|, |u2| <= 1, x0 = 0
    bound = result["metrics"]["l1_bound_y"]
    assert truth <= bound <= truth * (1 + 1e-6)
    assert "linear time-invariant with stable poles" in summary
    for case in result["evidence"]["cases"]:
        assert case["kind"] == "bounded"
        assert peak_of(loop["NAME"], case, 20.0) <= bound
    if loop is SLOW_PLANT:  # h > 0 from u1, < 0 from u2: (1, −1) is the worst input
        worst = {"disturbance": {"family": "constant", "params": {"offset": [1.0, -1.0]}},
                 "x0": [0.0]}
        assert bound * (1 - 1e-6) <= peak_of("slow-plant", worst, 2000.0) <= bound


def test_a_transient_that_outgrew_the_old_fixed_horizon_is_bounded(tmp_path: Path) -> None:
    # The slow controller's loop under its box vertices: y rises over [50, 100] by more
    # than the growth ratio (its double slow mode), which a test on [0, 5T] called
    # unbounded; the l1 bound now decides, and every case is bounded by it.
    system = system_of(tmp_path, spec_text(SLOW_CONTROLLER))
    w = np.array([[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]])
    cases = CaseBatch("test", constant(w), initial_states(system.loop, np.zeros((4, 0))),
                      np.arange(4))
    sim = Simulator(system, MonteCarloOptions())
    judged = classify(sim, cases, sim.run(cases))
    bound = linear_bound(sim)
    assert bound is not None
    assert list(judged.kind) == ["bounded"] * 4
    assert all("sup|y| <=" in r for r in judged.reason)
    assert np.all(judged.outcomes.sup_output <= bound.y)
    # a state bound below what the loop reaches (sup|x| <= 181.8, the controller state):
    # crossing it is no divergence of a loop proved bounded
    low = Simulator(system, MonteCarloOptions(state_bound=5.0))
    judged = classify(low, cases, low.run(cases))
    assert judged.outcomes.diverged.any()
    assert list(judged.kind) == ["bounded"] * 4
    assert any("reaches the state bound 5" in r for r in judged.reason)


def test_a_nonlinear_loop_with_a_slow_mode_is_judged_on_its_own_time_scale(
        run_cli: Cli, tmp_path: Path) -> None:
    # y' = −0.01 y − 0.001 y³ + u1 − u2: no l1 bound (not linear), the linearization's
    # slowest mode a = 0.01 gives E = 10/a = 1000 (within the budget 100 T = 2000)
    text = spec_text(SLOW_PLANT, NONLINEAR="-0.001*y**3", NAME="slow-nonlinear")
    system = system_of(tmp_path, text)
    sim = Simulator(system, MonteCarloOptions(dt=0.01))
    assert linear_bound(sim) is None
    scale = time_scale(sim, 20.0)
    assert scale.horizon == pytest.approx(1000.0) and scale.covered
    assert scale.slowest == pytest.approx(0.01)
    # the random draws that were called unbounded on [0, 100]: now bounded
    cases = random_cases(system.loop, ["piecewise", "sinusoid"], 60, 0, 20.0)
    judged = classify(sim, cases, sim.run(cases))
    assert set(judged.kind) == {"bounded"}
    code, out, err = run_cli("check", write(tmp_path, text), "--json", "--no-store")
    assert code == 0, out + err
    verdicts = {c["target"]: c["verdict"] for c in json.loads(out)["checks"]
                if c["check"] == "montecarlo"}
    assert verdicts == {"loop": "no_counterexample"}


def test_the_budget_and_kinks_set_the_horizon_and_say_so(tmp_path: Path) -> None:
    # a pole at −0.0005 asks for 10/a = 20000 s, beyond the budget 100 T = 2000
    slower = system_of(tmp_path, spec_text(SLOW_PLANT, POLE=-0.9995,
                                           NONLINEAR="-0.001*y**3"))
    scale = time_scale(Simulator(slower, MonteCarloOptions()), 20.0)
    assert scale.horizon == pytest.approx(2000.0) and not scale.covered
    assert "beyond the budget" in scale.reason
    # the slow controller's pole counts even where the loop's linearization is faster
    # (here both are the loop's: the plant's pole −1 and the controller's −0.01 move)
    system = system_of(tmp_path, spec_text(SLOW_CONTROLLER, NONLINEAR="-0.001*y**3"))
    scale = time_scale(Simulator(system, MonteCarloOptions()), 20.0)
    assert "controller's poles" in scale.reason
    assert scale.slowest == pytest.approx(0.01, rel=0.15)
    # a kink: one Jacobian averages the pieces, so the horizon is KINKED·extend·T
    kinked = system_of(tmp_path, spec_text(SLOW_PLANT, NONLINEAR="-0.001*sat(y)"))
    sim = Simulator(kinked, MonteCarloOptions())
    scale = time_scale(sim, 20.0)
    assert scale.horizon == pytest.approx(KINKED * 5 * 20.0)
    assert "the loop has kinks" in scale.reason
    cases = random_cases(kinked.loop, ["piecewise"], 40, 1, 20.0)
    judged = classify(sim, cases, sim.run(cases))
    assert not judged.failed.any()


def slowly_unstable(tmp_path: Path, options: str = CHEAP, pole: float = -1.01) -> str:
    # y' = 0.01 y + u1 − u2 (pole +0.01), or +0.0005
    return write(tmp_path, spec_text(SLOW_PLANT, options, POLE=pole, NAME="slow-unstable"))


def test_a_slowly_unstable_loop_is_falsified_with_a_replayable_case(
        run_cli: Cli, db_path: Path, tmp_path: Path) -> None:
    code, out, err = run_cli("check", slowly_unstable(
        tmp_path, "{samples: 8, adversarial: false, dt: 0.01}"), "--json")
    assert code == 1, out + err
    run_id = json.loads(out)["run_id"]
    (result,) = stored_results(db_path, run_id, "montecarlo")
    assert result["verdict"] == "falsified"
    cases = result["evidence"]["cases"]
    # the worst first: a case growing at the pole's rate (a time-varying input whose
    # response is still small at E/4 may stay undecided; none is called bounded)
    assert cases[0]["kind"] == "unbounded"
    assert cases[0]["growth_rate"] == pytest.approx(0.01, rel=0.05)
    assert {c["kind"] for c in cases} <= {"unbounded", "undecided"}
    code, out, _ = run_cli("replay", run_id, "--json")
    data = json.loads(out)
    assert code == 0 and data["exact"] is True
    assert all(c["stored"] == c["replayed"] for c in data["cases"])


def test_sustained_growth_below_the_state_bound_is_unbounded(tmp_path: Path) -> None:
    # With B = 1e12 the vertices stay below B on [0, E = 1000] (|y| <= 200 (e^10 − 1)):
    # the growth test decides, on the distance to the unstable equilibrium, e^(0.01 t)
    path = slowly_unstable(tmp_path)
    system = build_system(load_spec_file(path))
    w = np.array([[1.0, -1.0], [-1.0, 1.0], [0.5, 0.0]])
    cases = CaseBatch("test", constant(w), initial_states(system.loop, np.zeros((3, 0))),
                      np.arange(3))
    sim = Simulator(system, MonteCarloOptions(state_bound=1e12, dt=0.01))
    judged = classify(sim, cases, sim.run(cases))
    assert list(judged.kind) == ["unbounded"] * 3
    np.testing.assert_allclose(judged.growth_rate, 0.01, rtol=1e-3)
    assert all("sustained" in r for r in judged.reason)


def test_growth_on_a_horizon_cut_short_by_the_budget_is_inconclusive(
        run_cli: Cli, tmp_path: Path) -> None:
    # pole +0.0005: 10/a = 20000 s, the budget 10 T = 200 s stops it; the growth seen
    # there cannot be told from a slow transient: inconclusive, never no_counterexample
    path = slowly_unstable(tmp_path, "{samples: 12, adversarial: false, horizon_budget: 10, "
                           "dt: 0.01}", pole=-1.0005)
    code, out, err = run_cli("check", path, "--json", "--no-store")
    assert code == 1, out + err  # the structure check falsifies the pole +0.0005
    (result,) = [c for c in json.loads(out)["checks"] if c["check"] == "montecarlo"]
    assert result["verdict"] == "inconclusive"
    assert "still growing at T = 200" in result["summary"]
    assert "beyond the budget" in result["summary"]
    assert result["metrics"]["undecided"] >= 1


def test_example11_divergence_stays_falsified() -> None:
    # y' = −(1 + 2 u2) y − u2 − u2² + u1: exponential growth below u2 = −0.5, linear at
    # −0.5 (sustained like t¹ over ten time constants of the nominal mode −1), bounded
    # above; at −0.4999 the equilibrium y* = 1250 is stable with the mode −0.0002, whose
    # approach looks like linear growth on [0, 100]: undecided, not unbounded
    system = build_system(load_spec_file(SPECS / "example11.yaml"))
    w = np.array([[0.0, -0.52], [0.0, -0.5], [0.3, -0.5], [0.0, -0.48], [1.0, -1.0],
                  [0.0, -0.4999]])
    cases = CaseBatch("test", constant(w), initial_states(system.loop, np.zeros((6, 0))),
                      np.arange(6))
    sim = Simulator(system, MonteCarloOptions())
    judged = classify(sim, cases, sim.run(cases))
    assert list(judged.kind) == ["unbounded", "unbounded", "unbounded", "bounded",
                                 "unbounded", "undecided"]
    assert "slowest mode at a = 0.0002/s" in judged.reason[5]
    assert judged.growth_rate[0] == pytest.approx(0.04, rel=1e-3)
    assert "t^1" in judged.reason[1] and "t^1" in judged.reason[2]
    assert judged.growth_rate[4] == pytest.approx(1.0, rel=0.05)


def test_options_horizon_budget_below_extend_is_refused(run_cli: Cli, tmp_path: Path
                                                        ) -> None:
    path = write(tmp_path, spec_text(SLOW_PLANT, "{extend: 5, horizon_budget: 2}"))
    code, _, err = run_cli("check", path, "--no-store")
    assert code == 2 and "horizon_budget" in err
