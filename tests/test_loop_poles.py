"""Closed-loop pole verdicts: exact Routh–Hurwitz (no margin, any time scale), and sampled
loops judged by the poles of their one-step map, against the exact recursion, simulation
and python-control.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import control
import numpy as np
import pytest
import scipy.signal

from nlverify.analysis.sampled_loop import sampled_loop
from nlverify.model.build import build_system
from nlverify.model.stability import stability
from nlverify.spec.load import load_spec_file as load_spec
from tests.conftest import stored_results

LAG = """nlverify: 1
name: lag
plant: {class: L, P: {tf: {num: [NUM], den: [1.0, DEN]}}, F: ["0"]}
controller:
  gain: GAIN
SAMPLING
reference: {step: 1.0}
checks: [structure]
"""


def spec_text(num: float, den: float, gain: float, sampling: str = "") -> str:
    return (LAG.replace("NUM", repr(num)).replace("DEN", repr(den))
            .replace("GAIN", repr(gain)).replace("SAMPLING", sampling))


def structure(run_cli, db_path: Path, tmp_path: Path, text: str, target: str
              ) -> tuple[int, dict]:
    """Run ``check`` on the spec text; the exit code and the stored result of ``target``."""
    path = tmp_path / "spec.yaml"
    path.write_text(text)
    code, out, err = run_cli("check", str(path), "--json")
    assert code in (0, 1), err
    results = stored_results(db_path, json.loads(out)["run_id"], "structure")
    return code, next(c for c in results if c["target"] == target)


@pytest.mark.parametrize("a", [1e-10, 1e-5, 1.0, 1e5, 1e10])
def test_pole_verdicts_do_not_depend_on_the_time_scale(run_cli, db_path: Path,
                                                       tmp_path: Path, a: float) -> None:
    # P = a/(s + a) under gain 1: one pole at -2a, stable at every time scale.
    code, result = structure(run_cli, db_path, tmp_path, spec_text(a, a, 1.0), "loop poles")
    assert code == 0 and result["verdict"] == "proved"
    (re, im), = result["evidence"]["poles"]
    assert re == pytest.approx(-2 * a, rel=1e-12) and im == 0
    # P = a/(s - a) under gain 1: the pole is exactly 0, not asymptotically stable
    code, result = structure(run_cli, db_path, tmp_path, spec_text(a, -a, 1.0), "loop poles")
    assert code == 1 and result["verdict"] == "falsified"
    # ... and under gain 0.5 it is at +a/2
    code, result = structure(run_cli, db_path, tmp_path, spec_text(a, -a, 0.5), "loop poles")
    assert result["verdict"] == "falsified" and result["metrics"]["n_unstable"] == 1


def test_exact_stability_against_numpy_over_twenty_decades() -> None:
    rng = np.random.default_rng(7)
    for _ in range(200):
        n = int(rng.integers(1, 7))
        A = rng.normal(size=(n, n)) * 10.0 ** rng.uniform(-10, 10)
        poles = np.linalg.eigvals(A)
        if np.min(np.abs(poles.real)) < 1e-6 * np.max(np.abs(poles)):
            continue  # too close to the axis for numpy to be the judge
        verdict = stability(A)
        assert verdict.stable == bool(np.max(poles.real) < 0)
        assert verdict.unstable == int(np.sum(poles.real > 0))
        disc = A / np.max(np.abs(poles)) * rng.uniform(0.5, 1.5)
        radius = np.abs(np.linalg.eigvals(disc))
        if np.min(np.abs(radius - 1)) > 1e-6:
            assert stability(disc, "discrete").stable == bool(np.max(radius) < 1)


def critical_rate(gain: float) -> float:
    """P = 1/(s + 1) under a gain K with ZOH at period T: the loop pole is
    z = e^{-T} - K (1 - e^{-T}), in the unit disc iff T < ln((K + 1)/(K - 1))."""
    return 1.0 / math.log((gain + 1) / (gain - 1))


@pytest.mark.parametrize("rate", [10.0, 24.0, 26.0, 100.0])
def test_sampled_loop_poles_on_both_sides_of_the_boundary(run_cli, db_path: Path,
                                                          tmp_path: Path, rate: float) -> None:
    text = spec_text(1.0, 1.0, 50.0, f"  sampling: {{rate_hz: {rate}, method: zoh}}")
    code, result = structure(run_cli, db_path, tmp_path, text, "sampled loop poles")
    T = 1.0 / rate
    (re, im), = result["evidence"]["poles"]
    assert re == pytest.approx(math.exp(-T) - 50 * (1 - math.exp(-T)), rel=1e-12)
    stable = rate > critical_rate(50.0)  # 24.997 Hz
    assert result["verdict"] == ("proved" if stable else "falsified")
    assert code == (0 if stable else 1)
    # and the simulation agrees: bounded at the stable rates, diverging at the others
    path = tmp_path / "spec.yaml"
    code, out, err = run_cli("simulate", str(path), "--json", "--horizon", "30")
    assert code == 0, err
    (trajectory,) = json.loads(out)["trajectories"]
    assert trajectory["diverged"] is (not stable)


def two_state_spec(method: str, rate: float) -> str:
    return f"""nlverify: 1
name: osc
plant:
  class: L
  P: {{tf: {{num: [2.0, 3.0], den: [1.0, 0.4, 9.0]}}}}
  F: ["0"]
controller:
  tf: {{num: [4.0, 1.0], den: [1.0, 10.0]}}
  sampling: {{rate_hz: {rate}, method: {method}}}
reference: {{step: 1.0}}
checks: [structure]
"""


def engine_recursion(method: str, rate: float, z0: np.ndarray, samples: int) -> np.ndarray:
    """The loop of :func:`two_state_spec` stepped as the simulator steps it (r = 0, no
    disturbances): ŷ_k = C_p x_p(t_k); u_k = C_c x_c + D_c e_k with e = -ŷ_k at once;
    x_c steps by cont2discrete (zoh, bilinear), a forward Euler step or one RK4 step of
    x_c' = A_c x_c + B_c e with e held; the plant is exact under the hold."""
    T = 1.0 / rate
    Ap, Bp, Cp, _ = scipy.signal.tf2ss([2.0, 3.0], [1.0, 0.4, 9.0])
    ctrl = scipy.signal.tf2ss([4.0, 1.0], [1.0, 10.0])
    Phi, Gamma, *_ = scipy.signal.cont2discrete((Ap, Bp, Cp, np.zeros((1, 1))), T)
    if method in ("zoh", "tustin"):
        Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete(
            ctrl, T, method="bilinear" if method == "tustin" else "zoh")
    Ac, Bc, Cc, Dc = ctrl
    xp, xc = z0[:2].copy(), z0[2:].copy()
    out = [z0]
    for _ in range(samples - 1):
        e = -float(Cp[0] @ xp)
        if method in ("zoh", "tustin"):
            u = float(Cd[0] @ xc + Dd[0, 0] * e)
            xc = Ad @ xc + Bd[:, 0] * e
        else:
            u = float(Cc[0] @ xc + Dc[0, 0] * e)

            def f(x: np.ndarray, held: float = e) -> np.ndarray:
                return Ac @ x + Bc[:, 0] * held
            if method == "euler":
                xc = xc + T * f(xc)
            else:
                k1 = f(xc)
                k2 = f(xc + T / 2 * k1)
                k3 = f(xc + T / 2 * k2)
                k4 = f(xc + T * k3)
                xc = xc + T / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        xp = Phi @ xp + Gamma[:, 0] * u
        out.append(np.concatenate([xp, xc]))
    return np.array(out)


@pytest.mark.parametrize("method", ["zoh", "tustin", "euler", "rk4"])
def test_sampled_loop_matrix_is_the_engines_recursion(tmp_path: Path, method: str) -> None:
    path = tmp_path / "osc.yaml"
    path.write_text(two_state_spec(method, 20.0))
    loop = sampled_loop(build_system(load_spec(path)), 20.0, method)
    assert loop.matrix is not None
    z = [np.array([0.7, -0.2, 0.3])]
    for _ in range(39):
        z.append(loop.matrix @ z[-1])
    np.testing.assert_allclose(np.array(z), engine_recursion(method, 20.0, z[0], 40),
                               rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("method", ["zoh", "tustin", "euler"])
def test_sampled_loop_poles_against_python_control(tmp_path: Path, method: str) -> None:
    # python-control: plant c2d under ZOH, controller c2d by the method, u_k = C(ŷ_k)
    # without delay, negative feedback: the poles of feedback(Pd Cd).
    path = tmp_path / "osc.yaml"
    for rate in (2.0, 5.0, 20.0, 100.0):
        path.write_text(two_state_spec(method, rate))
        loop = sampled_loop(build_system(load_spec(path)), rate, method)
        assert loop.matrix is not None
        T = 1.0 / rate
        P = control.c2d(control.tf([2.0, 3.0], [1.0, 0.4, 9.0]), T, "zoh")
        name = {"zoh": "zoh", "tustin": "bilinear", "euler": "euler"}[method]
        C = control.c2d(control.tf([4.0, 1.0], [1.0, 10.0]), T, name)
        expected = control.feedback(P * C, 1).poles()
        got = np.linalg.eigvals(loop.matrix)
        np.testing.assert_allclose(np.sort_complex(got), np.sort_complex(expected),
                                   rtol=1e-7, atol=1e-9)


def test_a_nonlinear_sampled_loop_says_why_it_has_no_poles(run_cli, tmp_path: Path) -> None:
    code, out, err = run_cli("check", "specs/appendixC-discrete-model-follower.yaml",
                             "--only", "structure", "--json", "--no-store")
    loop = next(c for c in json.loads(out)["checks"] if c["target"] == "loop")
    assert "sampled-loop poles not computed (400 Hz, rk4)" in loop["summary"]
    assert "not linear" in loop["summary"]


@pytest.mark.slow
def test_a_rate_sweep_finds_the_sampling_boundary(run_cli, tmp_path: Path) -> None:
    # The montecarlo sweep over rate_hz brackets the boundary the poles give (24.997 Hz).
    text = spec_text(1.0, 1.0, 50.0, "  sampling: {rate_hz: 100, method: zoh}").replace(
        "checks: [structure]",
        "disturbances: {u2: {bound: 0.1}}\nchecks:\n  montecarlo: {samples: 2, adversarial: "
        "false, horizon: 10, sweep: {parameter: rate_hz, values: [100, 25.5, 24.5, 10]}}")
    path = tmp_path / "sweep.yaml"
    path.write_text(text)
    code, out, err = run_cli("check", str(path), "--json", "--no-store")
    sweep = next(c for c in json.loads(out)["checks"] if c["target"] == "sweep:rate_hz")
    assert sweep["metrics"]["limit"] == 25.5
    assert sweep["metrics"]["first_failing"] == 24.5
    assert 24.5 < critical_rate(50.0) < 25.5


def test_tustin_at_a_pole_of_its_bilinear_map_is_a_located_spec_error(run_cli, db_path: Path,
                                                                       tmp_path: Path) -> None:
    path = tmp_path / "tustin.yaml"
    path.write_text("nlverify: 1\nname: t\n"
                    "plant: {class: L, P: {tf: {num: [1.0], den: [1.0, 1.0]}}, F: ['0']}\n"
                    "controller:\n  tf: {num: [1], den: [1, -200]}\n"
                    "  sampling: {rate_hz: 100, method: tustin}\n")
    code, out, err = run_cli("check", str(path))
    assert code == 2 and not db_path.exists()
    assert f"{path}:6:28: controller.sampling.method" in err
    assert "s = 2·rate_hz = 200" in err and "pole there" in err


@pytest.mark.parametrize(("operator", "field"), [
    ("zpk: {zeros: [], poles: [-1], gain: 0}", "controller.zpk.gain"),
    ("tf: {num: [0], den: [1, 2]}", "controller.tf.num")])
def test_a_zero_transfer_function_is_a_spec_error_without_warnings(
        run_cli, tmp_path: Path, operator: str, field: str) -> None:
    path = tmp_path / "zero.yaml"
    path.write_text("nlverify: 1\nname: z\n"
                    "plant: {class: L, P: {tf: {num: [1.0], den: [1.0, 1.0]}}, F: ['0']}\n"
                    f"controller:\n  {operator}\n")
    code, out, err = run_cli("check", str(path), "--no-store")
    assert code == 2 and field in err and "identically zero" in err
    assert "BadCoefficients" not in err and "Warning" not in err


def test_zpk_realization_is_scipys(tmp_path: Path) -> None:
    path = tmp_path / "zpk.yaml"
    path.write_text("nlverify: 1\nname: z\n"
                    "plant: {class: L, P: {zpk: {zeros: [-2], poles: [[-1, 3], -4], "
                    "gain: 2.5}}, F: ['0']}\ncontroller:\n  gain: 1\n")
    P = build_system(load_spec(path)).structure.P  # type: ignore[union-attr]
    A, B, C, D = scipy.signal.zpk2ss([-2], [-1 + 3j, -1 - 3j, -4], 2.5)
    for got, want in zip((P.A, P.B, P.C, P.D), (A, B, C, D), strict=True):
        np.testing.assert_array_equal(got, np.real(want))



def test_check_json_lists_every_pole(run_cli, tmp_path: Path) -> None:
    # P = (2s + 3)/(s² + 0.4s + 9) under C = (4s + 1)/(s + 10), continuous: the poles of
    # python-control's feedback(P C), in full precision in --json.
    path = tmp_path / "osc.yaml"
    path.write_text(two_state_spec("zoh", 1.0).replace("  sampling: {rate_hz: 1.0, method: zoh}\n",
                                                       ""))
    code, out, err = run_cli("check", str(path), "--json", "--no-store")
    assert code == 0, err
    metrics = next(c for c in json.loads(out)["checks"] if c["target"] == "loop poles")["metrics"]
    got = np.array([complex(metrics[f"pole{k}_re"], metrics[f"pole{k}_im"])
                    for k in range(1, int(metrics["n_poles"]) + 1)])
    expected = control.feedback(control.tf([2.0, 3.0], [1.0, 0.4, 9.0])
                                * control.tf([4.0, 1.0], [1.0, 10.0]), 1).poles()
    np.testing.assert_allclose(np.sort_complex(got), np.sort_complex(expected), rtol=1e-10)


def test_irrational_coefficients_are_judged_too(run_cli, tmp_path: Path) -> None:
    # x1' = -sqrt(2) x1 + u, u = pi e = -pi x1: one pole at -(sqrt(2) + pi)
    path = tmp_path / "irr.yaml"
    path.write_text("nlverify: 1\nname: irr\nplant:\n  states: {x1: 0}\n  inputs: [u]\n"
                    "  outputs: {y: x1}\n  dynamics: {x1: '-sqrt(2)*x1 + u'}\n"
                    "controller:\n  map: ['pi*e']\nchecks: [structure]\n")
    code, out, err = run_cli("check", str(path), "--json", "--no-store")
    assert code == 0, err
    result = next(c for c in json.loads(out)["checks"] if c["target"] == "loop poles")
    assert result["verdict"] == "proved"
    assert result["metrics"]["pole1_re"] == pytest.approx(-(math.sqrt(2) + math.pi), rel=1e-14)
