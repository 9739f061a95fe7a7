"""Audit of `nlverify incremental` on maps the catalog does not contain, against closed forms.

Every expected number is derived by hand (and re-derived numerically in the comments):

- sin: |sin(u + v) − sin(u)| = 2|cos(u + v/2) sin(v/2)| <= 2 sin(δ/2) for δ <= π (u = −δ/2
  + π... attains it), 2 for δ >= π.
- 3u + tanh(u): the two terms move the same way, so ω = 3δ + 2 tanh(δ/2) (u = −δ/2).
- u·|u|: (R + δ)|R + δ| − R|R| = 2Rδ + δ² (p = 1); y1·y2 with y1 on the sup norm: the same.
- sat(2u): min(2δ, 2); max(u, 0): δ; sign: 2 for every δ > 0 (bounded, not continuous:
  incrementally stable in the sup sense of docs/mathematics.md §2, φ̃ ≡ 2).
- a linear map K u: ‖K‖∞ δ, the largest row sum of |K|.
- −(1 − cos t) y² (r = cos t): sup over t of 2(2Rδ + δ²) (t = π).
- dynamic lags x' = −a x + b h(y), out x, driven to steady state by constants: Δx → (b/a) ·
  sup Δh, so tanh: 2 tanh(δ/2), sat: min(δ, 2); x' = −0.05 x + y over t <= 160:
  20 δ (1 − e^{−8}); x'' + x = y is resonant: the deviation grows like t/2.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import scipy.integrate

RADII = ("--radius", "1", "--radius", "10", "--radius", "100", "--radius", "1000")
DELTAS = (0.1, 1.0, 10.0)

L_PLANT = """\
nlverify: 1
name: {name}
plant:
  class: L
  output: [{outputs}]
  M: identity
  P: {P}
  F: [{F}]
controller:
  undo: {{C_P: {{gain: 1}}}}
disturbances:
  u1: {{bound: 0.5}}
  u2: {{bound: 0.5}}
checks: [incremental]
"""
P1 = "{tf: {num: [1], den: [1, 0]}}"
P2 = "{ss: {A: [[0, 0], [0, 0]], B: [[1, 0], [0, 1]], C: [[1, 0], [0, 1]]}}"
P3 = ("{ss: {A: [[0, 0, 0], [0, 0, 0], [0, 0, 0]], B: [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "
      "C: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}}")

ODE_PLANT = """\
nlverify: 1
name: {name}
plant:
  states: {{x1: 0}}
  inputs: [u]
  outputs: {{y: x1}}
  dynamics: {{x1: "-x1 + u"}}
controller:
  {controller}
reference: {reference}
disturbances:
  u1: {{bound: 0.5}}
  u2: {{bound: 0.5}}
checks:
  incremental: {options}
"""


def l_spec(tmp_path: Path, name: str, F: list[str], outputs: str = "y", P: str = P1) -> str:
    path = tmp_path / f"{name}.yaml"
    path.write_text(L_PLANT.format(name=name, F=", ".join(f'"{f}"' for f in F),
                                   outputs=outputs, P=P))
    return str(path)


def ode_spec(tmp_path: Path, name: str, controller: str, reference: str = "{step: 1.0}",
             options: str = "{radii: [1, 10, 100, 1000]}") -> str:
    path = tmp_path / f"{name}.yaml"
    path.write_text(ODE_PLANT.format(name=name, controller=controller, reference=reference,
                                     options=options))
    return str(path)


def _strict(constant: str) -> None:
    raise AssertionError(f"{constant} in the JSON output")


def analyse(run_cli: Any, spec: str, *args: str) -> tuple[int, dict[str, Any]]:
    code, out, err = run_cli("incremental", spec, "--json", "--no-store", *args)
    assert out, err
    data = json.loads(out, parse_constant=_strict)
    assert "checks" in data, data
    by_target = {c["target"]: c for c in data["checks"]}
    for item in data["analysis"]:
        by_target[item["target"]]["evidence"] = item["evidence"]
    return code, by_target


def phi(result: dict[str, Any], delta: float) -> float:
    return float(result["metrics"][f"phi_tilde({delta:g})"])


def omega_table(result: dict[str, Any]) -> np.ndarray:
    rows = result["evidence"]["table"]["omega"]
    return np.array([[np.nan if w is None else w for w in row] for row in rows])


def check_witness(result: dict[str, Any], H: Any) -> None:
    """The witness really attains the reported ω: recomputed here, inside its boxes."""
    w = result["evidence"]["witness"]
    u, v = np.array(w["u"]), np.array(w["v"])
    assert np.max(np.abs(u)) <= w["R"] * (1 + 1e-12)
    assert np.max(np.abs(v)) <= w["delta"] * (1 + 1e-12)
    value = np.max(np.abs(np.asarray(H(u + v)) - np.asarray(H(u))))
    assert value == pytest.approx(w["omega"], rel=1e-9, abs=1e-12)


# --- algebraic maps -------------------------------------------------------------------


def test_sin_is_proved_with_phi_two_sin_half_delta(run_cli, tmp_path) -> None:
    code, r = analyse(run_cli, l_spec(tmp_path, "sin", ["sin(y)"]), "--map", "F", *RADII)
    F = r["F"]
    assert code == 0 and F["verdict"] == "proved"
    for d in DELTAS:
        expected = 2 * math.sin(d / 2) if d <= math.pi else 2.0
        assert phi(F, d) == pytest.approx(expected, rel=1e-3)
    check_witness(F, lambda u: [math.sin(u[0])])


def test_a_certificate_decides_even_where_small_radii_saturate(run_cli, tmp_path) -> None:
    # With R = 1, 10 and δ = 10, ω(10, 1) = 1 + sin 1 < ω(10, 10) = 2: the fitted slope
    # (0.036) fell in the 'cannot tell' band although min(δ, 2) is a proof.
    code, r = analyse(run_cli, l_spec(tmp_path, "sin2", ["sin(y)"]), "--map", "F",
                      "--radius", "1", "--radius", "10")
    F = r["F"]
    assert F["verdict"] == "proved" and code == 0
    assert omega_table(F)[2, 0] == pytest.approx(1 + math.sin(1.0), rel=1e-6)


def test_linear_plus_tanh_has_phi_three_delta_plus_two_tanh(run_cli, tmp_path) -> None:
    code, r = analyse(run_cli, l_spec(tmp_path, "lt", ["3*y + tanh(y)"]), "--map", "F", *RADII)
    F = r["F"]
    assert code == 0 and F["verdict"] == "proved"
    assert F["metrics"]["lipschitz"] == pytest.approx(4.0)  # 3 + 1, a valid global bound
    for d in DELTAS:
        assert phi(F, d) == pytest.approx(3 * d + 2 * math.tanh(d / 2), rel=1e-3)
        assert phi(F, d) <= 4 * d * (1 + 1e-12)
    check_witness(F, lambda u: [3 * u[0] + math.tanh(u[0])])


@pytest.mark.parametrize(("F", "expected"), [
    ("sat(2*y)", lambda d: min(2 * d, 2.0)),
    ("max(y, 0)", lambda d: d),
    ("sign(y)", lambda d: 2.0),
    ("y**2 - y**2", lambda d: 0.0),
])
def test_bounded_and_lipschitz_maps_are_proved(run_cli, tmp_path, F: str, expected: Any
                                               ) -> None:
    code, r = analyse(run_cli, l_spec(tmp_path, "b", [F]), "--map", "F", *RADII)
    assert code == 0 and r["F"]["verdict"] == "proved", r["F"]["summary"]
    for d in DELTAS:
        assert phi(r["F"], d) == pytest.approx(expected(d), rel=1e-6, abs=1e-12)


def test_bounded_function_of_a_polynomial_is_proved(run_cli, tmp_path) -> None:
    # sin(y²) moves by at most 2 whatever y does; exp(sin y) is e-Lipschitz with spread
    # e − 1/e (reached at δ = 10: sin goes from −1 to 1).
    code, r = analyse(run_cli, l_spec(tmp_path, "bp", ["sin(y1**2)", "exp(sin(y2))"],
                                      "y1, y2", P2), "--map", "F", *RADII)
    F = r["F"]
    assert code == 0 and F["verdict"] == "proved", F["summary"]
    # the sup norm over the two outputs: max(2, e − 1/e)
    assert phi(F, 10.0) == pytest.approx(max(2.0, math.e - 1 / math.e), rel=1e-6)
    assert F["metrics"]["spread"] == pytest.approx(max(2.0, math.e - 1 / math.e))


def test_u_abs_u_grows_with_exponent_one(run_cli, tmp_path) -> None:
    code, r = analyse(run_cli, l_spec(tmp_path, "ua", ["y*abs(y)"]), "--map", "F", *RADII)
    F = r["F"]
    assert code == 1 and F["verdict"] == "falsified"
    assert F["metrics"]["p"] == pytest.approx(1.0, abs=0.02)
    R = 1000.0
    for i, d in enumerate(DELTAS):
        assert omega_table(F)[i, -1] == pytest.approx(2 * R * d + d * d, rel=1e-6)
    check_witness(F, lambda u: [u[0] * abs(u[0])])


def test_exp_grows_faster_than_any_power_and_overflow_is_not_finite(run_cli, tmp_path
                                                                    ) -> None:
    code, r = analyse(run_cli, l_spec(tmp_path, "ex", ["exp(y)"]), "--map", "F")
    F = r["F"]
    assert code == 1 and F["verdict"] == "falsified"
    assert "faster than any power of R" in F["summary"]
    assert F["metrics"]["superpolynomial"] == 1.0
    # exp overflows beyond R ≈ 709: those cells have no sup to show
    radii = np.array(F["evidence"]["table"]["radii"])
    table = omega_table(F)
    assert np.all(np.isnan(table[:, radii > 800]))
    # ω(δ, R) = e^R (e^δ − 1) where it is finite (u = R, v = δ)
    j = int(np.flatnonzero(radii == 100.0)[0])
    assert table[1, j] == pytest.approx(math.exp(100) * (math.e - 1), rel=1e-6)
    assert "faster than any power" in r["theory"]["summary"]
    check_witness(F, lambda u: [math.exp(u[0])])


def test_tan_is_never_proved(run_cli, tmp_path) -> None:
    code, r = analyse(run_cli, l_spec(tmp_path, "tn", ["tan(y)"]), "--map", "F", *RADII)
    assert code == 3 and r["F"]["verdict"] == "inconclusive"
    assert "not defined" in r["F"]["summary"]


def test_two_outputs_product_grows_like_r(run_cli, tmp_path) -> None:
    code, r = analyse(run_cli, l_spec(tmp_path, "pr", ["y1*y2", "y1"], "y1, y2", P2),
                      "--map", "F", *RADII)
    F = r["F"]
    assert code == 1 and F["verdict"] == "falsified"
    assert F["metrics"]["growth_order"] == 1.0
    assert omega_table(F)[1, -1] == pytest.approx(2 * 1000.0 + 1.0, rel=1e-6)
    check_witness(F, lambda u: [u[0] * u[1], u[0]])


def test_three_by_three_gain_phi_is_the_max_row_sum(run_cli, tmp_path) -> None:
    K = np.array([[-0.5, 0.25, -1.0], [0.0, 0.0, 0.0], [0.0, 0.0, 4.0]])
    code, r = analyse(run_cli, l_spec(tmp_path, "k3", ["-0.5*y1 + 0.25*y2 - y3", "0",
                                                       "4*y3"], "y1, y2, y3", P3),
                      "--map", "F", *RADII)
    F = r["F"]
    assert code == 0 and F["verdict"] == "proved"
    norm = float(np.max(np.abs(K).sum(axis=1)))  # 4
    for d in DELTAS:
        assert phi(F, d) == pytest.approx(norm * d, rel=1e-9)
    check_witness(F, lambda u: K @ u)


def test_two_by_two_bounded_mix(run_cli, tmp_path) -> None:
    code, r = analyse(run_cli, l_spec(tmp_path, "mx", ["tanh(y1 - y2)", "sat(y1) + sin(y2)"],
                                      "y1, y2", P2), "--map", "F", *RADII)
    F = r["F"]
    assert code == 0 and F["verdict"] == "proved"
    for d in DELTAS:
        second = min(d, 2.0) + (2 * math.sin(d / 2) if d <= math.pi else 2.0)
        assert phi(F, d) == pytest.approx(max(2 * math.tanh(d), second), rel=1e-3)


# --- time-varying maps: t and r(t) ---------------------------------------------------


def test_a_map_growing_with_t_is_not_proved_at_t_zero(run_cli, tmp_path) -> None:
    # −y − t y² was frozen at t = 0 (−y) and 'proved' with φ̃ = δ.
    code, r = analyse(run_cli, ode_spec(tmp_path, "tv", 'map: "-y - t*y**2"'))
    c = r["controller"]
    assert code == 1 and c["verdict"] == "falsified"
    assert c["metrics"]["growth_order"] == 1.0


def test_a_map_through_a_cosine_reference_is_judged_over_t(run_cli, tmp_path) -> None:
    code, r = analyse(run_cli, ode_spec(tmp_path, "rc", 'map: "-y**2*(1 - r)"',
                                        reference='{expr: "cos(t)"}'))
    c = r["controller"]
    assert code == 1 and c["verdict"] == "falsified"
    w = c["evidence"]["witness"]
    t = w["parameters"]["t"]
    assert math.cos(t) < -0.99  # the worst time is near an odd multiple of π
    assert w["omega"] == pytest.approx(2 * (2 * 1000.0 + 1.0), rel=2e-3)


def test_a_bounded_time_varying_gain_is_evidence_not_proof(run_cli, tmp_path) -> None:
    code, r = analyse(run_cli, ode_spec(tmp_path, "rs", 'map: "-y*r"',
                                        reference='{expr: "sin(t)"}'))
    c = r["controller"]
    assert code == 0 and c["verdict"] == "no_counterexample"  # sup over t: |sin t| <= 1
    assert "t in [0, 20]" in c["summary"]
    assert phi(c, 1.0) == pytest.approx(1.0, rel=1e-3)


# --- command line -------------------------------------------------------------------


@pytest.mark.parametrize("args", [("--radius", "5", "--radius", "5"),
                                  ("--radius", "1e400", "--radius", "10")])
def test_degenerate_radii_exit_2(run_cli, tmp_path, args: tuple[str, ...]) -> None:
    code, _, err = run_cli("incremental", l_spec(tmp_path, "d", ["sin(y)"]), *args)
    assert code == 2 and "--radius" in err


def test_repeated_radii_in_the_spec_are_refused(run_cli, tmp_path) -> None:
    code, _, err = run_cli("check", ode_spec(tmp_path, "rr", 'map: "-y"',
                                             options="{radii: [5, 5]}"))
    assert code == 2 and "two different radii" in err


# --- dynamic maps --------------------------------------------------------------------

LAG = 'ode: {{states: {{xc: 0}}, dynamics: {{xc: "{rhs}"}}, output: "xc"}}'
# RK4 at dt = 0.02 (1000 steps over the horizon 20, 8000 over its 160 s re-run) instead of
# 0.01: the paired simulations' cost is per step, and on these lags (|λ| <= 1, signals of
# frequency <= a few rad/s) RK4's error at 0.02 is ~1e-8, far below the 1e-3 of the asserts
COARSE = "{radii: [1, 10, 100, 1000], steps: 1000}"


@pytest.mark.parametrize(("rhs", "expected"), [
    ("-xc + tanh(y)", lambda d: 2 * math.tanh(d / 2)),
    ("-xc + sat(y)", lambda d: min(d, 2.0)),
])
def test_saturating_lags_find_the_centred_pair(run_cli, tmp_path, rhs: str, expected: Any
                                               ) -> None:
    # The family had only |u| = R: at R = 1e4 tanh no longer moves, and ω(δ, R) fell with R
    # (φ̃(1) ≈ 0.006 instead of 2 tanh(1/2) = 0.924).
    code, r = analyse(run_cli, ode_spec(tmp_path, "lag", LAG.format(rhs=rhs), options=COARSE))
    c = r["controller"]
    assert code == 0 and c["verdict"] == "no_counterexample", c["summary"]
    table = omega_table(c)
    assert np.all(np.diff(table, axis=1) >= 0)  # nested boxes: nondecreasing in R
    for d in DELTAS:
        assert phi(c, d) == pytest.approx(expected(d), rel=1e-3)


def test_lag_witness_replays_with_an_independent_solver(run_cli, tmp_path) -> None:
    code, r = analyse(run_cli, ode_spec(tmp_path, "rp", LAG.format(rhs="-xc + tanh(y)"),
                                        options=COARSE))
    w = r["controller"]["evidence"]["witness"]

    def signal(s: dict[str, Any], t: float) -> float:
        return s["const"][0] + s["amplitude"][0] * math.sin(s["freq"] * t + s["phase"][0])

    def run(perturbed: bool) -> float:
        def f(t: float, x: np.ndarray) -> list[float]:
            y = signal(w["u_signal"], t) + (signal(w["v_signal"], t) if perturbed else 0.0)
            return [-x[0] + math.tanh(y)]

        sol = scipy.integrate.solve_ivp(f, (0.0, w["horizon"]), [0.0], rtol=1e-10, atol=1e-12)
        return float(sol.y[0, -1])

    assert abs(run(True) - run(False)) == pytest.approx(2 * math.tanh(0.5), rel=1e-3)


@pytest.mark.slow
def test_slow_lag_is_not_called_unstable(run_cli, tmp_path) -> None:
    # x' = −0.05 x + y rises by ×1.61 between t = 10 and t = 20: it was 'not stable'.
    code, r = analyse(run_cli, ode_spec(tmp_path, "sl", LAG.format(rhs="-0.05*xc + y"),
                                        options=COARSE))
    c = r["controller"]
    assert code == 0 and c["verdict"] == "proved", c["summary"]  # linear, A = −0.05
    table = omega_table(c)
    for i, d in enumerate(DELTAS):
        assert phi(c, d) == pytest.approx(20 * d, rel=1e-4)  # ‖h‖₁ = 1/0.05
        # the simulations reach 20 δ (1 − e^{−8}) over the 160 s re-run of growing pairs
        assert table[i, -1] == pytest.approx(20 * d * (1 - math.exp(-8)), rel=1e-3)


@pytest.mark.slow
def test_fast_lag_is_not_called_divergent(run_cli, tmp_path) -> None:
    # |λ| dt = 10 at the default step: RK4 blew up and the lag was called divergent.
    code, r = analyse(run_cli, ode_spec(tmp_path, "fl", LAG.format(rhs="-1000*xc + 1000*y"),
                                        options="{radii: [1, 10, 100, 1000], horizon: 2}"))
    c = r["controller"]
    assert code == 0 and c["verdict"] == "proved", c["summary"]
    for d in DELTAS:
        assert phi(c, d) == pytest.approx(d, rel=1e-4)
        assert np.max(omega_table(c)) <= 10.0 * (1 + 1e-3)


@pytest.mark.slow
def test_cubic_damping_is_never_falsified_by_a_numerical_blowup(run_cli, tmp_path) -> None:
    # x' = −x³ + y is stable; at |y| = 1000, |∂f/∂x| = 3 x² ≈ 300 makes RK4 at dt = 0.01
    # blow up, which Radau does not confirm.
    code, r = analyse(run_cli, ode_spec(tmp_path, "cd", LAG.format(rhs="-xc**3 + y")))
    c = r["controller"]
    assert c["verdict"] != "falsified", c["summary"]


@pytest.mark.slow
def test_resonant_controller_keeps_growing(run_cli, tmp_path) -> None:
    ctrl = 'ode: {states: {a: 0, b: 0}, dynamics: {a: "b", b: "-a + y"}, output: "a"}'
    code, r = analyse(run_cli, ode_spec(tmp_path, "rs2", ctrl, options=COARSE))
    c = r["controller"]
    assert code == 1 and c["verdict"] == "falsified"
    assert "keeps growing" in c["summary"] and "t = 160" in c["summary"]
    # v = δ sin t on x'' + x = v: the envelope is δ t / 2, about 80 δ by t = 160
    assert c["metrics"]["omega_R_max"] == pytest.approx(80.0, rel=0.03)


# --- unimodularity of M and the theory verdict ------------------------------------------

M_PLANT = """\
nlverify: 1
name: {name}
plant:
  class: L
  output: [y]
  M: {M}
  P: {{tf: {{num: [1], den: [1, 0]}}}}
  F: ["sat(y)"]
controller:
  undo: {{C_P: {{gain: 2}}}}
disturbances:
  u1: {{bound: 0.5}}
  u2: {{bound: 0.5}}
checks: [incremental]
"""
CARDANO = ("(z/2 + sqrt(z**2/4 + 1/27))**(1/3) - 1/(3*(z/2 + sqrt(z**2/4 + 1/27))**(1/3))")


def test_an_exact_inverse_that_cancels_in_floats_is_not_called_wrong(run_cli, tmp_path
                                                                     ) -> None:
    # Cardano's real root of y + y³ = z is exact, but z/2 + sqrt(z²/4 + 1/27) cancels in
    # double precision for z ≈ −8e5: the residual 4e−4 made 'M is not bijective'.
    path = tmp_path / "cardano.yaml"
    path.write_text(M_PLANT.format(name="cardano", M='{map: ["y + y**3"], inverse: '
                                   f'["{CARDANO}"]}}'))
    code, r = analyse(run_cli, str(path), *RADII)
    u = r["unimodular(M)"]
    assert u["verdict"] == "no_counterexample", u["summary"]
    assert u["metrics"]["max_relative_residual"] <= 1e-8
    # the inverse of y + y³ moves by at most δ (slope 1/(1 + 3y²) <= 1); at δ = 10 the
    # worst pair straddles 0: 2 y(5) with y(5) + y(5)³ = 5
    y5 = float(np.real_if_close(max(np.roots([1, 0, 1, -5]), key=lambda x: x.real)).real)
    assert phi(r["M_inverse"], 10.0) == pytest.approx(2 * y5, rel=1e-3)
    assert r["M"]["verdict"] == "falsified" and r["M"]["metrics"]["growth_order"] == 2.0


@pytest.mark.slow
def test_lemma10_is_not_proved_while_unimodularity_is_only_sampled(run_cli, tmp_path) -> None:
    # M = 2y + sin y (3-Lipschitz, proved) has only a Newton inverse: its unimodularity rests
    # on samples, so the Lemma 10 conclusion does too.
    path = tmp_path / "m.yaml"
    path.write_text(M_PLANT.format(name="m", M='{map: ["2*y + sin(y)"]}'))
    code, r = analyse(run_cli, str(path), *RADII)
    assert r["M"]["verdict"] == "proved" and r["F"]["verdict"] == "proved"
    assert r["unimodular(M)"]["verdict"] == "no_counterexample"
    assert r["theory"]["verdict"] == "no_counterexample"
    assert "Lemma 10 applies" in r["theory"]["summary"]
    for d in DELTAS:  # sup over |v| <= δ of 2|v| + 2|sin(v/2)| (u = −v/2 aligns the terms)
        v = np.linspace(0.0, d, 200_001)
        expected = float(np.max(2 * v + 2 * np.abs(np.sin(v / 2))))
        assert phi(r["M"], d) == pytest.approx(expected, rel=1e-3)


def test_a_complex_constant_gets_no_bounded_function_rule() -> None:
    # cos(y·(y + √2 i)) is not bounded by 1 (cos of an imaginary number is cosh); the
    # parser refuses such constants, and the library rule must not certify them either.
    import sympy as sp

    from nlverify.analysis.symbolic_bounds import NoRule, increment_bound

    y = sp.Symbol("y", real=True)
    with pytest.raises(NoRule):
        increment_bound(sp.cos(y * (y + sp.sqrt(2) * sp.I)), [y])
    assert increment_bound(sp.cos(y**2), [y]).spread == 2.0


def test_a_bounded_function_of_t_and_y_is_proved_for_every_t(run_cli, tmp_path) -> None:
    # |sin(t y + v t) − sin(t y)| <= 2 whatever t is: a proof, not a sampled range
    code, r = analyse(run_cli, ode_spec(tmp_path, "st", 'map: "-sin(t*y)"'))
    c = r["controller"]
    assert code == 0 and c["verdict"] == "proved", c["summary"]
    assert c["metrics"]["spread"] == 2.0
    assert phi(c, 10.0) == pytest.approx(2.0, rel=1e-3)


def test_linear_second_order_controller_gain_is_the_l1_norm(run_cli, tmp_path) -> None:
    # x'' + 0.4 x' + x = y: the sampled family (constants, sinusoids) only reaches
    # |H(j·1)| = 2.5, but φ̃(δ) = ‖h‖₁ δ, h(t) = e^{−0.2t} sin(ω t)/ω, ω = √0.96
    w = math.sqrt(0.96)
    l1 = scipy.integrate.quad(lambda t: abs(math.exp(-0.2 * t) * math.sin(w * t) / w),
                              0, 300, limit=4000)[0]
    ctrl = 'ode: {states: {a: 0, b: 0}, dynamics: {a: "b", b: "-a - 0.4*b + y"}, output: "a"}'
    code, r = analyse(run_cli, ode_spec(tmp_path, "o2", ctrl))
    c = r["controller"]
    assert code == 0 and c["verdict"] == "proved", c["summary"]
    assert c["metrics"]["incremental_gain"] == pytest.approx(l1, rel=1e-4)
    assert np.max(omega_table(c)[1]) <= l1 * (1 + 1e-3)


def test_a_linear_but_unstable_controller_is_not_proved(run_cli, tmp_path) -> None:
    code, r = analyse(run_cli, ode_spec(tmp_path, "un", LAG.format(rhs="0.1*xc + y"),
                                        options=COARSE))
    assert code == 1 and r["controller"]["verdict"] == "falsified"


def test_an_ode_plant_function_cube_has_growth_order_two(run_cli, tmp_path) -> None:
    # a spec function f(s) = s³ of an ODE plant: (R + δ)³ − R³ = 3R²δ + 3Rδ² + δ³
    path = tmp_path / "cube.yaml"
    path.write_text(ODE_PLANT.format(name="cube", controller='map: "-y"',
                                     reference="{step: 1.0}", options="{}")
                    .replace('  dynamics: {x1: "-x1 + u"}',
                             '  functions: {f: "s**3"}\n  dynamics: {x1: "-x1 + f(x1) + u"}'))
    code, r = analyse(run_cli, str(path), "--map", "f", *RADII)
    f = r["f"]
    assert code == 1 and f["verdict"] == "falsified"
    assert f["metrics"]["growth_order"] == 2.0
    R = 1000.0
    for i, d in enumerate(DELTAS):
        assert omega_table(f)[i, -1] == pytest.approx(3 * R * R * d + 3 * R * d * d + d**3,
                                                      rel=1e-9)
    check_witness(f, lambda u: [u[0] ** 3])


def test_a_linear_controller_too_stiff_to_simulate_is_proved_from_a(run_cli, tmp_path) -> None:
    # pole −1e5: 2 000 000 RK4 steps over t <= 20; A Hurwitz alone proves it, γ = 1
    code, r = analyse(run_cli, ode_spec(tmp_path, "st2", LAG.format(rhs="-1e5*xc + 1e5*y")))
    c = r["controller"]
    assert code == 0 and c["verdict"] == "proved", c["summary"]
    assert "not simulated" in c["summary"]
    assert c["metrics"]["incremental_gain"] == pytest.approx(1.0, rel=1e-4)


def test_a_nonlinear_controller_too_stiff_to_simulate_is_inconclusive(run_cli, tmp_path
                                                                       ) -> None:
    code, r = analyse(run_cli, ode_spec(tmp_path, "st3",
                                        LAG.format(rhs="-1e5*xc + 1e5*tanh(y)")))
    c = r["controller"]
    assert code == 3 and c["verdict"] == "inconclusive"
    assert "RK4 steps" in c["summary"]
