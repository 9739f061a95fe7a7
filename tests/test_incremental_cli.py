"""`nlverify incremental` and the `incremental` check, against closed forms.

Expected numbers come from the mathematics: for F(y) = y² the worst increment over
|y| <= R, |v| <= δ is (R + δ)² − R² = 2Rδ + δ²; for y³ it is 3R²δ + 3Rδ² + δ³; for tanh
it is 2·tanh(δ/2) (the secant through −δ/2, δ/2) once R >= δ/2; for sat it is min(δ, 2);
for a linear map K y it is ‖K‖∞ δ (the maximal row sum).
"""

from __future__ import annotations

import json
import math
import sqlite3
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.conftest import SPECS

RADII = ("--radius", "1", "--radius", "10", "--radius", "100", "--radius", "1000")

L_SPEC = """\
nlverify: 1
name: {name}
plant:
  class: L
  output: [y]
  M: identity
  P: {{tf: {{num: [1], den: [1, 0]}}}}
  F: ["{F}"]
controller:
  {controller}
disturbances:
  u1: {{bound: 0.5}}
{u2}checks: [incremental]
"""


def write_l_spec(tmp_path: Path, F: str, *, name: str = "tmp", u2: bool = True,
                 controller: str = "undo: {C_P: {gain: 1}}") -> str:
    path = tmp_path / f"{name}.yaml"
    path.write_text(L_SPEC.format(name=name, F=F, controller=controller,
                                  u2="  u2: {bound: 0.5}\n" if u2 else ""))
    return str(path)


def _not_json(constant: str) -> None:
    raise AssertionError(f"{constant} in the JSON output")


def analyse(run_cli: Any, spec: str, *args: str) -> tuple[int, dict[str, Any]]:
    code, out, err = run_cli("incremental", spec, "--json", *args)
    assert out, err
    data = json.loads(out, parse_constant=_not_json)  # strict JSON: no NaN or Infinity
    by_target = {c["target"]: c for c in data["checks"]}
    for item in data["analysis"]:
        by_target[item["target"]]["evidence"] = item["evidence"]
    return code, by_target


def omega(result: dict[str, Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = result["evidence"]["table"]
    return np.array(t["radii"]), np.array(t["deltas"]), np.array(t["omega"])


def test_square_is_not_incrementally_stable_with_growth_order_one(run_cli, tmp_path) -> None:
    code, r = analyse(run_cli, write_l_spec(tmp_path, "y**2"), *RADII)
    F = r["F"]
    assert F["verdict"] == "falsified"
    assert F["metrics"]["growth_order"] == 1
    assert F["metrics"]["p"] == pytest.approx(1.0, abs=0.02)
    radii, deltas, w = omega(F)
    expected = 2 * radii[None, :] * deltas[:, None] + deltas[:, None] ** 2
    np.testing.assert_allclose(w, expected, rtol=1e-9)
    u, v = F["evidence"]["witness"]["u"][0], F["evidence"]["witness"]["v"][0]
    assert abs((u + v) ** 2 - u**2) == pytest.approx(F["metrics"]["omega_R_max"], rel=1e-12)
    assert "Theorem 13" in r["theory"]["summary"]
    assert r["theory"]["verdict"] == "inconclusive"
    assert code == 1


def test_cube_has_growth_order_two(run_cli, tmp_path) -> None:
    _, r = analyse(run_cli, write_l_spec(tmp_path, "y**3"), *RADII)
    F = r["F"]
    assert F["verdict"] == "falsified"
    assert F["metrics"]["growth_order"] == 2
    assert F["metrics"]["p"] == pytest.approx(2.0, abs=0.05)
    radii, deltas, w = omega(F)
    R, d = radii[None, :], deltas[:, None]
    np.testing.assert_allclose(w, 3 * R**2 * d + 3 * R * d**2 + d**3, rtol=1e-9)


@pytest.mark.parametrize(("name", "h", "spread"), [
    ("tanh", math.tanh, 2.0), ("atan", math.atan, math.pi)])
def test_sigmoids_are_proved_with_phi_twice_h_of_half_delta(run_cli, tmp_path, name: str,
                                                            h, spread: float) -> None:
    # Odd, increasing, concave on y > 0: the largest increment is the secant through ±δ/2.
    code, r = analyse(run_cli, write_l_spec(tmp_path, f"{name}(y)"), *RADII)
    F = r["F"]
    assert F["verdict"] == "proved"
    assert F["metrics"]["lipschitz"] == 1.0
    assert F["metrics"]["spread"] == pytest.approx(spread, rel=1e-12)
    for d in (0.1, 1.0, 10.0):
        assert F["metrics"][f"phi_tilde({d:g})"] == pytest.approx(2 * h(d / 2), rel=0.01)
    assert abs(F["metrics"]["p"]) < 0.03
    assert r["theory"]["verdict"] == "proved"
    assert "Lemma 10 applies" in r["theory"]["summary"]
    assert code == 0


def test_sat_phi_is_min_delta_two(run_cli, tmp_path) -> None:
    _, r = analyse(run_cli, write_l_spec(tmp_path, "sat(y)"), *RADII,
                   "--delta", "0.5", "--delta", "1", "--delta", "3")
    F = r["F"]
    assert F["verdict"] == "proved"
    for d in (0.5, 1.0, 3.0):
        assert F["metrics"][f"phi_tilde({d:g})"] == pytest.approx(min(d, 2.0), rel=1e-9)


def test_scalar_gain_phi_is_abs_k_delta(run_cli, tmp_path) -> None:
    _, r = analyse(run_cli, write_l_spec(tmp_path, "-3*y"), *RADII)
    F = r["F"]
    assert F["verdict"] == "proved"
    assert F["metrics"]["lipschitz"] == 3.0
    _, deltas, w = omega(F)
    np.testing.assert_allclose(w, np.repeat(3 * deltas[:, None], w.shape[1], axis=1),
                               rtol=1e-12)


def test_matrix_gain_phi_is_infinity_norm_times_delta(run_cli, tmp_path) -> None:
    spec = tmp_path / "k.yaml"
    spec.write_text("""\
nlverify: 1
name: kmatrix
plant:
  class: L
  output: [y1, y2]
  P: {ss: {A: [[0, 0], [0, 0]], B: [[1, 0], [0, 1]], C: [[1, 0], [0, 1]]}}
  F: ["2*y1 - 3*y2", "y1 + 0.5*y2"]
controller:
  undo: {C_P: {gain: 1}}
disturbances:
  u1: {bound: 0.1}
  u2: {bound: 0.1}
checks: [incremental]
""")
    K = np.array([[2.0, -3.0], [1.0, 0.5]])
    norm = np.abs(K).sum(axis=1).max()  # ‖K‖∞ = 5
    _, r = analyse(run_cli, str(spec), *RADII)
    F = r["F"]
    assert F["verdict"] == "proved"
    assert F["metrics"]["lipschitz"] == pytest.approx(norm)
    _, deltas, w = omega(F)
    np.testing.assert_allclose(w, np.repeat(norm * deltas[:, None], w.shape[1], axis=1),
                               rtol=1e-9)
    assert r["theory"]["verdict"] == "proved"


def test_y_sin_y_is_not_incrementally_stable(run_cli, tmp_path) -> None:
    _, r = analyse(run_cli, write_l_spec(tmp_path, "y*sin(y)"), *RADII)
    F = r["F"]
    assert F["verdict"] == "falsified"
    assert F["metrics"]["p"] == pytest.approx(1.0, abs=0.1)
    assert "growth_order" not in F["metrics"]  # not a polynomial: fitted, not exact
    u, v = F["evidence"]["witness"]["u"][0], F["evidence"]["witness"]["v"][0]
    assert abs(u) <= 1000 and abs(v) <= 1.0
    assert abs((u + v) * math.sin(u + v) - u * math.sin(u)) == pytest.approx(
        F["metrics"]["omega_R_max"], rel=1e-9)


@pytest.mark.parametrize(("F", "words"), [
    ("sin(y)/y", "removable"),
    ("sqrt(y)", "not defined"),
    ("log(y)", "not defined"),
    ("tan(y)", "not defined"),
])
def test_singular_or_nan_maps_are_inconclusive_with_the_reason(run_cli, tmp_path, F: str,
                                                               words: str) -> None:
    code, r = analyse(run_cli, write_l_spec(tmp_path, F), "--radius", "1", "--radius", "10",
                      "--radius", "100")
    assert r["F"]["verdict"] == "inconclusive"
    assert words in r["F"]["summary"]
    assert r["theory"]["verdict"] == "inconclusive"
    assert code == 3


def test_example11_theorem13_verdict(run_cli) -> None:
    code, r = analyse(run_cli, str(SPECS / "example11.yaml"))
    assert r["F"]["verdict"] == "falsified"
    assert r["F"]["metrics"]["growth_order"] == 1
    assert r["M"]["verdict"] == "proved"
    theory = r["theory"]
    assert theory["verdict"] == "inconclusive"
    assert "Lemma 10 does not apply" in theory["summary"]
    assert "Theorem 13" in theory["summary"] and "checked directly" in theory["summary"]
    assert "Fact 12" not in theory["summary"]  # the spec has a sensor bound


def test_fact12_warning_when_the_spec_has_no_sensor_disturbance(run_cli, tmp_path) -> None:
    _, r = analyse(run_cli, write_l_spec(tmp_path, "tanh(y)", u2=False), *RADII)
    assert "Fact 12" in r["theory"]["summary"]
    assert r["theory"]["evidence"]["warnings"]


def test_unstable_s_p_cp_falsifies_the_undo_design(run_cli, tmp_path) -> None:
    spec = write_l_spec(tmp_path, "tanh(y)", controller="undo: {C_P: {gain: -1}}")
    _, r = analyse(run_cli, spec, *RADII)
    assert r["theory"]["verdict"] == "falsified"
    assert r["theory"]["metrics"]["spectral_abscissa"] == pytest.approx(1.0)


def test_map_option_restricts_the_analysis(run_cli, tmp_path) -> None:
    # M is the identity here, so F alone decides the theory verdict
    _, r = analyse(run_cli, write_l_spec(tmp_path, "y**2"), "--map", "F", *RADII)
    assert set(r) == {"F", "theory"}
    _, r = analyse(run_cli, write_l_spec(tmp_path, "y**2"), "--map", "M", *RADII)
    assert set(r) == {"M"}


def test_bad_arguments_exit_2_and_write_nothing(run_cli, tmp_path, db_path) -> None:
    spec = write_l_spec(tmp_path, "y**2")
    code, _, err = run_cli("incremental", spec, "--map", "G")
    assert code == 2 and "no map named 'G'" in err
    code, _, err = run_cli("incremental", spec, "--radius", "0")
    assert code == 2
    code, _, err = run_cli("incremental", spec, "--radius", "10")
    assert code == 2 and "at least two radii" in err
    if db_path.exists():
        with sqlite3.connect(db_path) as conn:
            assert conn.execute("select count(*) from runs").fetchone() == (0,)


def test_table_output_and_stored_run(run_cli, tmp_path, db_path) -> None:
    code, out, _ = run_cli("incremental", write_l_spec(tmp_path, "y**2"), *RADII)
    assert code == 1
    assert "ω(δ, R)" in out and "falsified" in out and "stored" in out
    assert "2001" in out  # ω(1, 1000) = 2·1000·1 + 1
    with sqlite3.connect(db_path) as conn:
        rows = conn.execute("select target, verdict, evidence from check_results "
                            "where check_name = 'incremental'").fetchall()
    stored = {t: (v, json.loads(e)) for t, v, e in rows}
    assert stored["F"][0] == "falsified"
    assert stored["F"][1]["table"]["omega"][1][-1] == pytest.approx(2001.0)


def test_incremental_runs_inside_check_with_expectations(run_cli, tmp_path) -> None:
    path = Path(write_l_spec(tmp_path, "y**2"))
    path.write_text(path.read_text().replace(
        "checks: [incremental]",
        "checks:\n  incremental: {radii: [1, 10, 100], deltas: [1]}\n"
        "expect: {incremental: falsified}"))
    code, out, _ = run_cli("check", str(path), "--json")
    data = json.loads(out)
    assert [e["met"] for e in data["expectations"]] == [True]
    assert code == 0


def test_overflow_of_exp_is_growth_not_a_domain_problem(run_cli, tmp_path) -> None:
    # exp(y + δ) − exp(y) = (e^δ − 1) e^y: not incrementally stable; the values overflow
    # beyond y ≈ 709, so the growth is fitted on the radii that stayed finite.
    _, r = analyse(run_cli, write_l_spec(tmp_path, "exp(y)"), *RADII)
    F = r["F"]
    assert F["verdict"] == "falsified"
    assert "overflows" in F["summary"]
    R, d = F["metrics"]["R_max"], F["metrics"]["delta"]
    assert R == 100.0  # the last radius below the overflow at 709
    assert F["metrics"]["omega_R_max"] == pytest.approx((math.exp(d) - 1) * math.exp(R),
                                                        rel=1e-9)


def test_a_design_without_maps_has_nothing_to_analyse(run_cli, tmp_path) -> None:
    spec = tmp_path / "ode.yaml"
    spec.write_text("""\
nlverify: 1
name: ode
plant:
  states: {x: 0}
  inputs: [u]
  outputs: {y: x}
  dynamics: {x: "-x + u"}
controller:
  gain: 1
checks: [incremental]
""")
    code, out, _ = run_cli("incremental", str(spec))
    assert code == 3  # nothing was checked: inconclusive, never passed
    assert "nothing to analyse" in out


def test_the_analysis_is_seeded_and_repeatable(run_cli, tmp_path) -> None:
    spec = write_l_spec(tmp_path, "y*sin(y)")
    _, first = analyse(run_cli, spec, *RADII)
    _, second = analyse(run_cli, spec, *RADII)
    assert first["F"]["evidence"]["table"] == second["F"]["evidence"]["table"]
    assert first["F"]["evidence"]["witness"] == second["F"]["evidence"]["witness"]
