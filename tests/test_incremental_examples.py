"""Example 15 and dynamic maps through `nlverify incremental`, against closed forms.

Example 15: x1' = x2 + f(x1), x2' = x3, x3' = u, y = x, with f = tanh, in the form
L(Φ, chain of integrators, F): ζ = Φ(x) = (x1, x2 + f(x1), x3 + f'(x1)(x2 + f(x1))) and
F(x) = f''(x1)(x2 + f(x1))² + f'(x1)(x3 + f'(x1)(x2 + f(x1))). f is incrementally stable,
but Φ₃ and F are not: at |x2| = R their increments in x1 grow like R and R².
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from tests.test_incremental_cli import RADII, analyse, omega, write_l_spec

EXAMPLE15 = """\
nlverify: 1
name: example15-tanh
plant:
  class: L
  output: [x1, x2, x3]
  functions: {f: "tanh(s)"}
  M:
    map: ["x1", "x2 + f(x1)", "x3 + diff(f(x1), x1)*(x2 + f(x1))"]
  P: {ss: {A: [[0, 1, 0], [0, 0, 1], [0, 0, 0]], B: [[0], [0], [1]],
           C: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}}
  F: ["diff(f(x1), x1, 2)*(x2 + f(x1))**2 + diff(f(x1), x1)*(x3 + diff(f(x1), x1)*(x2 + f(x1)))"]
controller:
  gain: [[6, -11, -6]]
disturbances:
  u1: {bound: 0.1}
  u2: {bound: 0.1}
checks: [incremental]
"""


def _f(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.tanh(x)
    return t, 1 - t**2, -2 * t * (1 - t**2)


def phi(x: np.ndarray) -> np.ndarray:
    f, df, _ = _f(x[0])
    return np.array([x[0], x[1] + f, x[2] + df * (x[1] + f)])


def F(x: np.ndarray) -> np.ndarray:
    f, df, ddf = _f(x[0])
    return np.array([ddf * (x[1] + f) ** 2 + df * (x[2] + df * (x[1] + f))])


@pytest.fixture(scope="module")
def example15(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("ex15") / "example15.yaml"
    path.write_text(EXAMPLE15)
    return path


def _witness_increment(result: dict, H) -> float:
    u = np.array(result["evidence"]["witness"]["u"])
    v = np.array(result["evidence"]["witness"]["v"])
    assert np.max(np.abs(v)) <= result["evidence"]["witness"]["delta"] * (1 + 1e-12)
    assert np.max(np.abs(u)) <= result["evidence"]["witness"]["R"] * (1 + 1e-12)
    return float(np.max(np.abs(H(u + v) - H(u))))


def test_example15_f_stable_but_F_and_M_not(run_cli, example15: Path) -> None:
    _, r = analyse(run_cli, str(example15), *RADII)
    f = r["f"]
    assert f["verdict"] == "proved"
    for d in (0.1, 1.0, 10.0):
        assert f["metrics"][f"phi_tilde({d:g})"] == pytest.approx(2 * math.tanh(d / 2),
                                                                  rel=0.01)
    # F: the f''(x1) x2² term makes ω grow like R².
    assert r["F"]["verdict"] == "falsified"
    assert r["F"]["metrics"]["p"] == pytest.approx(2.0, abs=0.1)
    assert _witness_increment(r["F"], F) == pytest.approx(r["F"]["metrics"]["omega_R_max"],
                                                          rel=1e-9)
    # M = Φ: the x2 f'(x1) term grows like R, with slope c = sup |f'(a + b) − f'(a)|, |b| <= δ.
    M = r["M"]
    assert M["verdict"] == "falsified"
    assert M["metrics"]["p"] == pytest.approx(1.0, abs=0.05)
    assert _witness_increment(M, phi) == pytest.approx(M["metrics"]["omega_R_max"], rel=1e-9)
    a = np.linspace(-4, 4, 4001)[:, None]
    b = np.linspace(-1, 1, 2001)[None, :]
    c = np.max(np.abs(_f(a + b)[1] - _f(a)[1]))
    assert M["metrics"]["delta"] == 1.0
    assert M["metrics"]["omega_R_max"] / M["metrics"]["R_max"] == pytest.approx(c, rel=0.01)
    # Φ is still a bijection with a continuous inverse: unimodular.
    assert r["unimodular(M)"]["verdict"] == "proved"
    assert "theory" not in r  # a linear controller, not an undo design


def test_map_option_selects_a_spec_function(run_cli, example15: Path) -> None:
    _, r = analyse(run_cli, str(example15), "--map", "f", *RADII)
    assert set(r) == {"f"}


def test_dynamic_controller_first_order_lag_has_phi_delta(run_cli, tmp_path) -> None:
    # u = C(r − ŷ) with C = 1/(s + 1): ‖C‖_L1 = 1, and a constant v reaches δ(1 − e^{−t}).
    spec = write_l_spec(tmp_path, "y**2", controller="tf: {num: [1], den: [1, 1]}")
    _, r = analyse(run_cli, spec, "--map", "controller", *RADII)
    c = r["controller"]
    # linear with A = −1 Hurwitz: proved, φ̃(δ) = ‖h‖₁ δ = δ (the simulations reach
    # δ(1 − e^{−20}) by t = 20 and stay below it)
    assert c["verdict"] == "proved"
    assert abs(c["metrics"]["p"]) < 0.03
    assert c["metrics"]["incremental_gain"] == pytest.approx(1.0, rel=1e-4)
    for d in (0.1, 1.0, 10.0):
        assert c["metrics"][f"phi_tilde({d:g})"] == pytest.approx(d, rel=1e-4)
    assert np.max(omega(c)[2][2]) == pytest.approx(10.0 * (1 - math.exp(-20)), rel=1e-6)


def test_dynamic_integrating_controller_is_not_stable(run_cli, tmp_path) -> None:
    spec = write_l_spec(tmp_path, "y**2", controller="tf: {num: [1], den: [1, 0]}")
    _, r = analyse(run_cli, spec, "--map", "controller", *RADII)
    c = r["controller"]
    assert c["verdict"] == "falsified"
    assert "keeps growing with time" in c["summary"]
    # a constant v = δ integrates to δ t: twice as large at the horizon as at half of it
    assert c["metrics"]["time_growth"] == pytest.approx(2.0, rel=0.01)


def test_dynamic_undo_controller_with_square_grows_like_r(run_cli, tmp_path) -> None:
    spec = write_l_spec(tmp_path, "y**2",
                        controller="undo: {C_P: {tf: {num: [1], den: [1, 1]}}}")
    _, r = analyse(run_cli, spec, *RADII)
    assert r["controller"]["verdict"] == "falsified"
    assert r["controller"]["metrics"]["p"] == pytest.approx(1.0, abs=0.05)
    assert r["F"]["verdict"] == "falsified"
    theory = r["theory"]
    assert theory["verdict"] == "inconclusive" and "Theorem 13" in theory["summary"]
    # S(1/s, 1/(s + 1)): s² + s + 1, poles −1/2 ± j√3/2
    assert theory["metrics"]["spectral_abscissa"] == pytest.approx(-0.5)


def test_linear_algebraic_c_p_gives_lemma10(run_cli, tmp_path) -> None:
    spec = write_l_spec(tmp_path, "sat(y)", controller='undo: {C_P: {map: ["2*e"]}}')
    _, r = analyse(run_cli, spec, *RADII)
    assert r["C_P"]["verdict"] == "proved"
    assert r["C_P"]["metrics"]["lipschitz"] == 2.0
    assert r["theory"]["verdict"] == "proved"
    # S(1/s, 2): the pole of s + 2
    assert r["theory"]["metrics"]["spectral_abscissa"] == pytest.approx(-2.0)


def test_nonlinear_c_p_leaves_lemma10_undecided(run_cli, tmp_path) -> None:
    # Example 14's C_P = I + (.)^3 on an incrementally stable F: S(P, C_P) is not LTI
    spec = write_l_spec(tmp_path, "tanh(y)", controller='undo: {C_P: {map: ["e + e**3"]}}')
    _, r = analyse(run_cli, spec, *RADII)
    assert r["C_P"]["verdict"] == "falsified"
    assert r["C_P"]["metrics"]["growth_order"] == 2
    assert r["theory"]["verdict"] == "inconclusive"
    assert "nonlinear C_P" in r["theory"]["summary"]


def test_algebraic_controller_map_is_analysed(run_cli, tmp_path) -> None:
    spec = write_l_spec(tmp_path, "y**2", controller='map: ["-y - y**3"]')
    _, r = analyse(run_cli, spec, "--map", "controller", *RADII)
    c = r["controller"]
    assert c["verdict"] == "falsified"
    assert c["metrics"]["growth_order"] == 2
    radii, deltas, w = (np.array(c["evidence"]["table"][k]) for k in ("radii", "deltas", "omega"))
    R, d = radii[None, :], deltas[:, None]
    # |Δ(y + y³)| at y = R, v = δ: δ + 3R²δ + 3Rδ² + δ³
    np.testing.assert_allclose(w, d + 3 * R**2 * d + 3 * R * d**2 + d**3, rtol=1e-9)


def test_progress_reports_fractions_in_order() -> None:
    from nlverify.checks.incremental import IncrementalCheck, IncrementalOptions
    from nlverify.checks.registry import RunContext
    from nlverify.model.build import build_system
    from nlverify.spec.load import load_spec_file
    from tests.conftest import SPECS

    seen: list[float] = []
    system = build_system(load_spec_file(str(SPECS / "example11.yaml")))
    IncrementalCheck().run(system, IncrementalOptions(radii=[1, 10, 100], deltas=[1]),
                           RunContext(progress=lambda m, f: seen.append(f)))
    assert seen and all(0.0 <= f <= 1.0 for f in seen)
    assert seen == sorted(seen) and seen[-1] == 1.0


def test_dynamic_controller_with_finite_escape_is_not_stable(run_cli, tmp_path) -> None:
    # xc' = xc² + y: a constant input y = 1 gives xc = tan(t), which escapes at t = π/2
    spec = write_l_spec(tmp_path, "y**2", controller=(
        'ode: {states: {xc: 0}, dynamics: {xc: "xc**2 + y"}, output: "xc"}'))
    code, r = analyse(run_cli, spec, "--map", "controller", *RADII)
    c = r["controller"]
    assert c["verdict"] == "falsified"
    assert "diverges under the bounded input" in c["summary"]
    assert code == 1


def test_dynamic_witness_replays_with_an_independent_solver(run_cli, tmp_path) -> None:
    # The stored pair (u, u + v) for C = 1/(s + 1), re-simulated with scipy's solve_ivp.
    from scipy.integrate import solve_ivp

    spec = write_l_spec(tmp_path, "y**2", controller="tf: {num: [1], den: [1, 1]}")
    _, r = analyse(run_cli, spec, "--map", "controller", *RADII)
    c = r["controller"]
    wit = c["evidence"]["witness"]

    def signal(p: dict, t: float) -> float:
        return p["const"][0] + p["amplitude"][0] * math.sin(p["freq"] * t + p["phase"][0])

    def rhs(t: float, x: np.ndarray) -> list[float]:
        # x = (nominal, perturbed) controller states; x' = −x + e with e = r − ŷ, r = 0
        u = signal(wit["u_signal"], t)
        return [-x[0] - u, -x[1] - (u + signal(wit["v_signal"], t))]

    t = np.linspace(0, 20, 4001)
    sol = solve_ivp(rhs, (0, 20), [0.0, 0.0], t_eval=t, rtol=1e-11, atol=1e-12)
    deviation = np.max(np.abs(sol.y[1] - sol.y[0]))
    assert deviation == pytest.approx(c["metrics"]["omega_R_max"], rel=1e-6)


def test_bad_check_options_in_the_spec_exit_2(run_cli, tmp_path) -> None:
    path = Path(write_l_spec(tmp_path, "y**2"))
    path.write_text(path.read_text().replace("checks: [incremental]",
                                             "checks:\n  incremental: {radii: [-1, 10]}"))
    code, _, err = run_cli("check", str(path))
    assert code == 2
    assert "radii" in err and "positive" in err
