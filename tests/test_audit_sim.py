"""Audit of the simulation engines and ``nlverify simulate`` on specs the catalog lacks.

Every expected number comes from an independent computation written here: the matrix
exponential of the closed loop (scipy.linalg.expm), the exact sampled-data recursion
(plant discretized exactly, controller by scipy ``cont2discrete`` or by hand-written
Euler / RK4 steps), solve_ivp at rtol 1e-12 on a right-hand side written by hand, and
the closed form tan(t) of a finite escape. Everything goes through the CLI (``--json``).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import scipy.linalg
import scipy.signal
from scipy.integrate import solve_ivp

from nlverify.sim.disturbances import FAMILIES, draw
from tests.conftest import Cli

from .hang import no_hang

# A lightly damped oscillator 1/(s^2 + 0.2 s + 4) in state space, a lead compensator
# C(s) = (2 s + 3)/(0.1 s + 1) = 20 - 170/(s + 10), started off equilibrium.
OSCILLATOR = """
nlverify: 1
name: audit-oscillator-lead
plant:
  class: L
  output: [y]
  P: {ss: {A: [[0, 1], [-4, -0.2]], B: [[0], [1]], C: [[1, 0]]}}
  F: ["0"]
  x0: [0.5, -0.3]
controller:
  tf: {num: [2, 3], den: [0.1, 1]}
  SAMPLING
disturbances:
  u1: {bound: 0.3}
  u2: {bound: 0.05}
reference: REFERENCE
"""
A_OSC = np.array([[0.0, 1.0], [-4.0, -0.2]])
B_OSC = np.array([[0.0], [1.0]])
C_OSC = np.array([[1.0, 0.0]])
# The controller as xc' = -10 xc + e, u = -170 xc + 20 e (a realization of C(s)).
CTRL = (np.array([[-10.0]]), np.array([[1.0]]), np.array([[-170.0]]), np.array([[20.0]]))

# x' = -x^3 + u under u = 2 (r - y - u2) + u1.
CUBIC = """
nlverify: 1
name: audit-cubic
plant:
  states: {x: 0.8}
  inputs: [u]
  outputs: {y: x}
  dynamics: {x: "-x**3 + u"}
controller: {gain: 2}
disturbances:
  u1: {bound: 0.7}
  u2: {bound: 0.2}
reference: REFERENCE
"""

# x' = x^2 + u1 with u1 = +1 escapes at pi/2 (x = tan t); with u1 = -1, x = -tanh t.
TAN = """
nlverify: 1
name: audit-tan-escape
plant:
  states: {x: 0}
  inputs: [u]
  outputs: {y: x}
  dynamics: {x: "x**2 + u"}
controller: {gain: 0}
disturbances:
  u1: {bound: 1.0}
"""

# Three states, all measured, u = 6 (r - y1) - 11 y2 - 6 y3 (e = (r - y1, -y2, -y3)).
CHAIN3 = """
nlverify: 1
name: audit-chain3
plant:
  class: L
  output: [y1, y2, y3]
  P:
    ss:
      A: [[0, 1, 0], [0, 0, 1], [-1, -2, -0.5]]
      B: [[0], [0], [1]]
      C: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
  F: ["0"]
  x0: [1, -1, 0.5]
controller:
  gain: [[6, 11, 6]]
  SAMPLING
reference: {step: 0.3}
"""


def write(tmp_path: Path, text: str, name: str = "spec.yaml", **fields: str) -> str:
    for key, value in fields.items():
        text = text.replace(key, value)
    path = tmp_path / name
    path.write_text(text.replace("  SAMPLING\n", ""))
    return str(path)


def simulate(run_cli: Cli, path: str, *args: str) -> dict[str, Any]:
    code, out, err = run_cli("simulate", path, "--json", *args)
    assert code == 0, err
    data: dict[str, Any] = json.loads(out)
    return data


def signal(params: dict[str, Any], t: float, level_at: float | None = None, m: int = 2
           ) -> np.ndarray:
    """A disturbance case's value at t, written from the documented common form, with
    the piecewise level of the instant level_at (default t; levels right-continuous)."""
    w = np.zeros(m) + np.asarray(params.get("offset", np.zeros(m)))
    if "amplitude" in params:
        a, f, ph = (np.asarray(params[k]) for k in ("amplitude", "frequency", "phase"))
        w += np.sum(a * np.sin(2 * np.pi * f * t + ph), axis=0)
    if "decay" in params:
        w += np.asarray(params["decay"]) * math.exp(-params["rate"] * t)
    if "levels" in params:
        levels = np.asarray(params["levels"])
        at = t if level_at is None else level_at
        w += levels[min(int(math.floor(at / params["hold"] + 1e-9)), len(levels) - 1)]
    return w


def assert_metrics(tr: dict[str, Any], t: np.ndarray, y: np.ndarray, u: np.ndarray,
                   r: np.ndarray, transient: float, tol: float) -> None:
    """The streamed metrics against those of an independent path on the same instants."""
    e = r - y
    np.testing.assert_allclose(tr["sup_y"][0], np.max(np.abs(y)), atol=tol)
    np.testing.assert_allclose(tr["sup_u"][0], np.max(np.abs(u)), atol=tol)
    np.testing.assert_allclose(tr["final_error"], e[-1], atol=tol)
    np.testing.assert_allclose(tr["sup_error"], np.max(np.abs(e[t >= transient - 1e-12])),
                               atol=tol)


# (1) continuous LTI loop against the matrix exponential ---------------------------------

@pytest.mark.parametrize("engine", ["fast", "reference"])
def test_oscillator_under_lead_matches_the_matrix_exponential(run_cli: Cli, tmp_path: Path,
                                                              engine: str) -> None:
    path = write(tmp_path, OSCILLATOR, REFERENCE="{step: 1.0}")
    data = simulate(run_cli, path, "--horizon", "5", "--engine", engine)
    tr = data["trajectories"][0]
    ac, bc, cc, dc = CTRL
    # z = (xp, xc, r) with r' = 0: z' = Acl z, u = cc xc + dc (r - y).
    acl = np.block([[A_OSC - B_OSC @ dc @ C_OSC, B_OSC @ cc, B_OSC @ dc],
                    [-bc @ C_OSC, ac, bc], [np.zeros((1, 4))]])
    t = np.arange(5001) * 1e-3  # the engines' grid: sups at the end of every step
    step = scipy.linalg.expm(acl * 1e-3)
    z = np.empty((len(t), 4))
    z[0] = [0.5, -0.3, 0.0, 1.0]
    for k in range(1, len(t)):
        z[k] = step @ z[k - 1]
    y, u = z[:, 0], -170.0 * z[:, 2] + 20.0 * (1.0 - z[:, 0])
    tol = 1e-10 if engine == "fast" else 1e-8
    assert_metrics(tr, t, y, u, np.ones_like(t), 2.5, tol)
    assert data["transient"] == 2.5
    np.testing.assert_allclose([tr["final_state"]["xp1"], tr["final_state"]["xp2"]],
                               z[-1, :2], atol=tol)
    np.testing.assert_allclose(tr["sup_state"]["xp2"], np.max(np.abs(z[:, 1])), atol=tol)


# (2, 3, 9) sampled at 50 Hz: the exact sampled-data recursion ------------------------------

def sampled_exact(method: str, u1: float, u2: float, reference: Callable[[float], float],
                  samples: int = 250, substeps: int = 10, period: float = 0.02
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Times, y, applied u and r of the oscillator loop with the controller sampled.

    Plant exact between grid points (ZOH of A, B on h = period / substeps); controller
    xc[k+1] from cont2discrete (zoh, bilinear), a forward Euler step, or one RK4 step of
    xc' = -10 xc + (r(t) - yhat_k) with the measurement held and r read at the stage times.
    """
    ac, bc, cc, dc = CTRL
    h = period / substeps
    adf, bdf, *_ = scipy.signal.cont2discrete((A_OSC, B_OSC, np.eye(2), np.zeros((2, 1))), h)
    if method in ("zoh", "tustin"):
        acd, bcd, ccd, dcd, _ = scipy.signal.cont2discrete(
            CTRL, period, method="bilinear" if method == "tustin" else "zoh")
    xp, xc = np.array([0.5, -0.3]), np.zeros(1)
    ts, ys, us, rs = [0.0], [xp[0]], [], [reference(0.0)]
    for k in range(samples):
        tk = k * period
        yhat = xp[0] + u2
        e = reference(tk) - yhat
        if method in ("zoh", "tustin"):
            u = float((ccd @ xc + dcd[:, 0] * e)[0])
            xc = acd @ xc + bcd[:, 0] * e
        else:
            u = float((cc @ xc + dc[:, 0] * e)[0])
            def f(s: float, x: np.ndarray, held: float = yhat) -> np.ndarray:
                return ac @ x + bc[:, 0] * (reference(s) - held)
            if method == "euler":
                xc = xc + period * f(tk, xc)
            else:
                k1 = f(tk, xc)
                k2 = f(tk + period / 2, xc + period / 2 * k1)
                k3 = f(tk + period / 2, xc + period / 2 * k2)
                k4 = f(tk + period, xc + period * k3)
                xc = xc + period / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if k == 0:
            us.append(u + u1)
        for j in range(substeps):
            xp = adf @ xp + bdf[:, 0] * (u + u1)
            t = tk + (j + 1) * h
            ts.append(t)
            ys.append(xp[0])
            us.append(u + u1)
            rs.append(reference(t))
    return np.array(ts), np.array(ys), np.array(us), np.array(rs)


@pytest.mark.parametrize("method", ["zoh", "tustin", "euler", "rk4"])
def test_sampled_controller_matches_the_exact_sampled_data_loop(run_cli: Cli, tmp_path: Path,
                                                                method: str) -> None:
    path = write(tmp_path, OSCILLATOR, REFERENCE='{expr: "sin(t)"}',
                 SAMPLING=f"sampling: {{rate_hz: 50, method: {method}}}")
    data = simulate(run_cli, path, "--horizon", "5", "--disturbance", "vertex", "-n", "4")
    assert data["step"] == pytest.approx(0.002, rel=1e-12)
    seen = set()
    for tr in data["trajectories"]:
        u1, u2 = tr["disturbance"]["params"]["offset"]
        seen.add((u1, u2))
        t, y, u, r = sampled_exact(method, u1, u2, math.sin)
        assert_metrics(tr, t, y, u, r, 2.5, 1e-10)
    assert seen == {(0.3, 0.05), (-0.3, 0.05), (0.3, -0.05), (-0.3, -0.05)}


def test_reference_engine_runs_the_same_sampled_loop(run_cli: Cli, tmp_path: Path) -> None:
    path = write(tmp_path, OSCILLATOR, REFERENCE="{step: 1.0}",
                 SAMPLING="sampling: {rate_hz: 50, method: tustin}")
    data = simulate(run_cli, path, "--horizon", "2", "--disturbance", "vertex", "-n", "2",
                    "--engine", "reference")
    for tr in data["trajectories"]:
        u1, u2 = tr["disturbance"]["params"]["offset"]
        t, y, u, r = sampled_exact("tustin", u1, u2, lambda s: 1.0, samples=100)
        assert_metrics(tr, t, y, u, r, 1.0, 1e-8)


# (4, 8) nonlinear plant: solve_ivp on a hand-written right-hand side ------------------------

def cubic_truth(params: dict[str, Any], reference: Callable[[float], float], horizon: float,
                hold: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """y and u of the cubic loop on the 1e-3 grid; piecewise signals piece by piece."""
    t = np.arange(round(horizon / 1e-3) + 1) * 1e-3

    def rhs(level_at: float | None) -> Callable[[float, np.ndarray], list[float]]:
        def f(s: float, x: np.ndarray) -> list[float]:
            w = signal(params, s, level_at)  # inside a piece: that piece's level
            return [-x[0] ** 3 + 2 * (reference(s) - x[0] - w[1]) + w[0]]
        return f

    jumps = [] if hold is None else [j * hold for j in range(1, int(horizon / hold) + 1)
                                     if j * hold < horizon - 1e-9]
    edges = [0.0, *jumps, horizon]
    y, x0 = np.empty(len(t)), [0.8]
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        inside = (t >= a - 1e-12) & (t <= b + 1e-12)
        sol = solve_ivp(rhs(None if hold is None else (a + b) / 2), (a, b), x0,
                        t_eval=np.clip(t[inside], a, b), rtol=1e-12, atol=1e-13,
                        method="DOP853", dense_output=True)
        y[inside] = sol.y[0]
        x0 = [sol.sol(b)[0]]
    u = np.array([2 * (reference(s) - yy - signal(params, s)[1]) + signal(params, s)[0]
                  for yy, s in zip(y, t, strict=True)])
    return t, y, u


@pytest.mark.parametrize(("family", "engine"), [("sinusoid", "fast"), ("noise", "fast"),
                                                ("decaying", "reference"),
                                                ("multisine", "reference")])
def test_cubic_plant_under_bias_and_sines_matches_solve_ivp(run_cli: Cli, tmp_path: Path,
                                                            family: str, engine: str) -> None:
    path = write(tmp_path, CUBIC, REFERENCE='{expr: "0.5*sin(t)"}')
    data = simulate(run_cli, path, "--disturbance", family, "-n", "2", "--seed", "11",
                    "--horizon", "6", "--engine", engine)
    for tr in data["trajectories"]:
        params = tr["disturbance"]["params"]
        t, y, u = cubic_truth(params, lambda s: 0.5 * math.sin(s), 6.0)
        # DOP853 at the reference engine's rtol 1e-9 is off by 5e-8 on one of these (as
        # plain solve_ivp at rtol 1e-9 is): global error, not the engine's doing.
        tol = 1e-9 if engine == "fast" else 2e-7
        assert_metrics(tr, t, y, u, 0.5 * np.sin(t), 3.0, tol)
        np.testing.assert_allclose(tr["final_state"]["x"], y[-1], atol=tol)


# The reference engine's solve_ivp restarts at every jump (its cost is per piece): 3 s
# holds 5 and 8 jumps of each trajectory, all the finding needs, for half the pieces of 6 s
@pytest.mark.parametrize(("hold", "engine", "n", "horizon"), [
    (0.5, "fast", 3, 6.0), (0.37, "fast", 3, 6.0), (0.5, "reference", 3, 3.0),
    (0.37, "reference", 3, 3.0), (0.37, "numpy", 1, 2.0)])
def test_piecewise_constant_disturbances_are_integrated_to_rk4_accuracy(
        run_cli: Cli, tmp_path: Path, hold: float, engine: str, n: int,
        horizon: float) -> None:
    # Finding: RK4 took the level after a jump at a step's last stage (and stepped across
    # jumps between grid points): errors of 1e-4 at h = 1e-3 where RK4 gives 1e-13; the
    # reference engine's solve_ivp stepped across jumps too (errors 4e-6, or gave up and
    # the trajectory was reported as escaping).
    path = write(tmp_path, CUBIC, REFERENCE="{step: 0.5}")
    data = simulate(run_cli, path, "--disturbance", f"piecewise:hold={hold}", "-n", str(n),
                    "--seed", "11", "--horizon", str(horizon), "--engine", engine)
    for tr in data["trajectories"]:
        params = tr["disturbance"]["params"]
        t, y, u = cubic_truth(params, lambda s: 0.5, horizon, hold=hold)
        assert not tr["diverged"]
        assert_metrics(tr, t, y, u, np.full_like(t, 0.5), horizon / 2, 1e-9)


def test_piecewise_levels_cover_the_whole_horizon(run_cli: Cli, tmp_path: Path) -> None:
    # Finding: simulate drew levels for 20 s whatever --horizon: past 20 s the
    # "random piecewise-constant" signal stayed constant.
    path = write(tmp_path, CUBIC, REFERENCE="{step: 0.5}")
    data = simulate(run_cli, path, "--disturbance", "piecewise:hold=2", "-n", "1",
                    "--horizon", "40")
    levels = np.asarray(data["trajectories"][0]["disturbance"]["params"]["levels"])
    assert len(levels) >= 20 and len({tuple(v) for v in levels[10:20]}) == 10


# (5) finite escape ----------------------------------------------------------------------

@pytest.mark.parametrize("engine", ["fast", "reference", "numpy"])
def test_x_squared_plus_one_escapes_at_pi_over_2(run_cli: Cli, tmp_path: Path,
                                                 engine: str) -> None:
    path = write(tmp_path, TAN)
    with no_hang("simulating tan(t) past its pole"):
        # horizon 2: past the pole at pi/2, and the numpy engine's cost is per step
        data = simulate(run_cli, path, "--disturbance", "vertex", "-n", "2", "--horizon", "2",
                        "--engine", engine)
    up, down = data["trajectories"]
    assert up["disturbance"]["params"]["offset"][0] == 1.0 and up["diverged"]
    # tan t reaches the threshold 1e6 at pi/2 - atan(1e-6); RK4 at h = 1e-3 lags the
    # pole, and the escape is dated at the end of the step that crosses the threshold.
    crossing = math.pi / 2 - math.atan(1e-6)
    tol = 2.5e-3 if engine != "reference" else 1e-8
    assert abs(up["escape_time"] - crossing) < tol
    assert up["sup_error"] is None and up["final_error"] is None
    if engine != "reference":  # the estimate compares the non-escaping trajectory only
        assert 0 <= data["step_halving_error"] < 1e-9
    # Only the escaping one: nothing to compare, and null rather than NaN (not JSON).
    code, out, _ = run_cli("simulate", path, "--json", "--disturbance", "vertex", "-n", "1",
                           "--horizon", "2", "--engine", engine)
    assert code == 0 and json.loads(out, parse_constant=lambda c: pytest.fail(c)) \
        ["step_halving_error"] is None
    assert not down["diverged"]
    np.testing.assert_allclose(down["final_state"]["x"], -math.tanh(2.0), rtol=1e-9)
    np.testing.assert_allclose(down["sup_y"][0], math.tanh(2.0), rtol=1e-9)


# (6) three states, continuous and sampled ----------------------------------------------

def test_three_state_loop_matches_expm_continuous_and_zoh_sampled(run_cli: Cli,
                                                                  tmp_path: Path) -> None:
    a = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, -2.0, -0.5]])
    b = np.array([[0.0], [0.0], [1.0]])
    k = np.array([[6.0, 11.0, 6.0]])
    x0, r = np.array([1.0, -1.0, 0.5]), 0.3
    # Continuous: x' = (A - B K) x + 6 r B, on the 1e-3 grid.
    data = simulate(run_cli, write(tmp_path, CHAIN3), "--horizon", "8")
    tr = data["trajectories"][0]
    aug = np.block([[a - b @ k, 6 * r * b], [np.zeros((1, 4))]])
    step = scipy.linalg.expm(aug * 1e-3)
    z = [np.r_[x0, 1.0]]
    for _ in range(8000):
        z.append(step @ z[-1])
    x = np.array(z)[:, :3]
    u = 6 * (r - x[:, 0]) - 11 * x[:, 1] - 6 * x[:, 2]
    t = np.arange(8001) * 1e-3
    assert_metrics(tr, t, x[:, 0], u, np.full_like(t, r), 4.0, 1e-10)
    np.testing.assert_allclose(tr["sup_y"], np.max(np.abs(x), axis=0), atol=1e-10)
    np.testing.assert_allclose(list(tr["final_state"].values()), x[-1], atol=1e-10)
    # Sampled at 25 Hz with a static gain: x[k+1] = Ad x[k] + Bd u[k] (exact ZOH).
    data = simulate(run_cli, write(tmp_path, CHAIN3, "z.yaml",
                                   SAMPLING="sampling: {rate_hz: 25, method: zoh}"),
                    "--horizon", "8")
    ad, bd, *_ = scipy.signal.cont2discrete((a, b, np.eye(3), np.zeros((3, 1))), 0.04)
    xs = x0.copy()
    for _ in range(200):
        xs = ad @ xs + bd[:, 0] * (6 * (r - xs[0]) - 11 * xs[1] - 6 * xs[2])
    final = data["trajectories"][0]["final_state"]
    np.testing.assert_allclose(list(final.values()), xs, atol=1e-11)


# (7) disturbances: bounds and replayability -------------------------------------------

@pytest.mark.parametrize("family", [f for f in FAMILIES if f != "zero"])
def test_every_family_stays_within_the_spec_bounds_and_is_batch_independent(
        run_cli: Cli, tmp_path: Path, family: str) -> None:
    path = write(tmp_path, CUBIC, REFERENCE="{step: 0.5}")
    five = simulate(run_cli, path, "--disturbance", family, "-n", "5", "--seed", "4",
                    "--horizon", "2")
    two = simulate(run_cli, path, "--disturbance", family, "-n", "2", "--seed", "4",
                   "--horizon", "2")
    assert two["trajectories"] == five["trajectories"][:2]
    bounds = np.array(five["disturbance_bounds"])
    times = np.linspace(0.0, 2.0, 2001)
    for tr in five["trajectories"]:
        values = np.array([signal(tr["disturbance"]["params"], s) for s in times])
        assert np.all(np.abs(values) <= bounds * (1 + 1e-12))
    batch = draw(family, 3, bounds, seed=4, start=2, horizon=2.0) if family == "piecewise" \
        else draw(family, 3, bounds, seed=4, start=2)
    for k in range(3):
        case = five["trajectories"][2 + k]["disturbance"]
        assert case == json.loads(json.dumps(batch.case(k)))


# Unusual but valid, and invalid, inputs -------------------------------------------------

@pytest.mark.parametrize("engine", ["fast", "reference", "numpy"])
def test_a_state_starting_beyond_the_threshold_escapes_at_zero(run_cli: Cli, tmp_path: Path,
                                                               engine: str) -> None:
    # Finding: the engines dated it at the first step (fast) or at 4e-13 (reference).
    path = write(tmp_path, CUBIC.replace("{x: 0.8}", "{x: 2000000}"), REFERENCE="{step: 0}")
    tr = simulate(run_cli, path, "--engine", engine, "--horizon", "1")["trajectories"][0]
    assert tr["diverged"] and tr["escape_time"] == 0.0
    assert tr["final_state"] == {"x": 2e6}


@pytest.mark.parametrize(("args", "message"), [
    (("--seed", "-1", "--disturbance", "sinusoid"), "seed must be a whole number >= 0"),
    (("--disturbance", "noise:components=2.5"), "components must be a whole number"),
    (("--disturbance", "multisine:components=1e9"), "components must be a whole number"),
    (("--disturbance", "piecewise:hold=1e-9"), "levels"),
    (("--disturbance", "sinusoid:fmax=inf"), "finite"),
    (("--horizon", "1e9"), "steps"),
])
def test_out_of_range_options_exit_2_with_one_line(run_cli: Cli, tmp_path: Path,
                                                   args: tuple[str, ...], message: str) -> None:
    # Findings: a negative seed was an internal error (exit 4); components=0.5 silently
    # gave a zero signal; components=1e9 and --horizon 1e9 ran until killed.
    path = write(tmp_path, CUBIC, REFERENCE="{step: 0.5}")
    with no_hang("refusing an option"):
        code, out, err = run_cli("simulate", path, *args)
    assert code == 2 and message in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("engine", ["fast", "reference", "numpy"])
def test_a_model_undefined_at_the_start_is_a_non_finite_trajectory(run_cli: Cli,
                                                                  tmp_path: Path,
                                                                  engine: str) -> None:
    # Findings: r = 1/t is infinite at t = 0. The compiled kernel raised 1/0 inside a
    # numba cfunc, which cannot propagate: the step went on with stale outputs and the
    # trajectory was reported bounded (sup |u| 1992). The reference engine stopped with an
    # internal error (ZeroDivisionError, exit 4). Now all engines call it non-finite.
    path = write(tmp_path, CUBIC, REFERENCE='{expr: "1/t"}')
    tr = simulate(run_cli, path, "--engine", engine, "--horizon", "1")["trajectories"][0]
    assert tr["diverged"] and tr["escape_time"] <= 1e-3 + 1e-12
    assert tr["sup_error"] is None and tr["final_error"] is None


@pytest.mark.parametrize("engine", ["fast", "reference"])
def test_a_square_root_going_negative_is_caught_where_it_happens(run_cli: Cli,
                                                                tmp_path: Path,
                                                                engine: str) -> None:
    # r = sqrt(1 - t) is undefined from t = 1 on (math domain error in the reference
    # engine's right-hand side, an internal error before).
    path = write(tmp_path, CUBIC, REFERENCE='{expr: "sqrt(1 - t)"}')
    tr = simulate(run_cli, path, "--engine", engine, "--horizon", "2")["trajectories"][0]
    assert tr["diverged"] and 1.0 <= tr["escape_time"] <= 1.0 + 1.5e-3
