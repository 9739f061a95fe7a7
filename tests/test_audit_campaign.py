"""Black-box audit of the montecarlo check (bisect, sweeps, tracking, slow divergence),
``nlverify replay`` and the structure check, on specs the project had not seen
(tests/audit_specs/campaign/). Every expected number is a closed form worked in the
spec's description or here, or numpy.roots of a characteristic polynomial written by hand.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from tests.conftest import stored_results

AUDIT = Path(__file__).resolve().parent / "audit_specs" / "campaign"


def results(run_cli: Any, db_path: Path, spec: Path | str, *args: str
            ) -> tuple[int, dict[str, dict[str, Any]], str]:
    """Run ``nlverify check SPEC --json ARGS``: the exit code, the results by target (the
    printed summary and metrics with the stored evidence) and stderr."""
    code, out, err = run_cli("check", str(spec), "--json", *args)
    if code == 2:
        return code, {}, err
    return code, by_target(json.loads(out), db_path), err


def by_target(printed: dict[str, Any], db_path: Path) -> dict[str, dict[str, Any]]:
    """The printed results of a run by target, with their stored evidence."""
    by: dict[str, dict[str, Any]] = {}
    for c in printed["checks"]:
        by[c["target"]] = dict(c)
    for check in {c["check"] for c in printed["checks"]}:
        for row in stored_results(db_path, printed["run_id"], check):
            by[row["target"]]["evidence"] = row["evidence"]
    return by


def montecarlo(run_cli: Any, db_path: Path, spec: Path | str, *args: str
               ) -> tuple[int, dict[str, dict[str, Any]]]:
    """Run the montecarlo check only; its results by target."""
    code, by, err = results(run_cli, db_path, spec, "--only", "montecarlo", *args)
    assert code in (0, 1), err
    return code, by


def escape_time(b: float) -> float:
    """x' = -x + x^2 + b from 0 for b > 1/4: x' = (x - 1/2)^2 + e, e = b - 1/4, reaches
    infinity at (pi/2 + atan(1/(2 sqrt e)))/sqrt e."""
    e = b - 0.25
    return (math.pi / 2 + math.atan(0.5 / math.sqrt(e))) / math.sqrt(e)


@pytest.fixture(scope="module")
def saddle_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[int, dict[str, Any], Path]:
    """One ``nlverify check saddle_node_u1.yaml --json`` (its only check is montecarlo) in a
    database of its own, shared by the bisect test and the replay tests, which read the
    same run: its exit code, printed JSON and database."""
    from nlverify.cli import main

    db = tmp_path_factory.mktemp("saddle") / "results.db"
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        try:
            main(["check", str(AUDIT / "saddle_node_u1.yaml"), "--json", "--db", str(db)])
            code = 0
        except SystemExit as exc:
            code = int(exc.code or 0)
    return code, json.loads(out.getvalue()), db


def test_saddle_node_bisect_finds_a_quarter_and_the_escape_times(saddle_run) -> None:
    code, printed, db = saddle_run
    assert code == 1 and {c["check"] for c in printed["checks"]} == {"montecarlo"}
    by = by_target(printed, db)
    loop, bis = by["loop"], by["bisect:u1+"]
    tol = bis["metrics"]["tolerance"]
    # bounded iff b <= 1/4: the smallest falsifying bias lies in (1/4, 1/4 + tol]
    assert 0.25 < bis["metrics"]["threshold"] <= 0.25 + tol
    assert bis["metrics"]["passing"] <= 0.25
    # beyond 1/4 the loop escapes in finite time after the slow passage past x = 1/2
    # (not 'unbounded' growth): the stored case says so, at the closed-form time
    case = bis["evidence"]["cases"][0]
    assert case["kind"] == "escape" and "finite escape" in bis["summary"]
    t = escape_time(bis["metrics"]["threshold"])
    assert t > 20.0  # only the extended run sees it
    assert case["metrics"]["escape_time"] == pytest.approx(t, abs=0.02)
    # the fastest escape of the box is the constant bias 1/2 (comparison principle):
    # t = 2 (pi/2 + pi/4) = 4.712
    assert loop["verdict"] == "falsified"
    assert loop["metrics"]["worst_escape_time"] == pytest.approx(escape_time(0.5), abs=0.005)
    assert {c["kind"] for c in loop["evidence"]["cases"]} == {"escape"}


def test_sensor_bias_threshold_other_than_example11(run_cli, db_path: Path) -> None:
    # y' = -(2 + 2b) y - b (2 + b) + c under constant u2 = b, u1 = c: unbounded iff b <= -1
    code, by = montecarlo(run_cli, db_path, AUDIT / "sensor_bias_gain2.yaml")
    assert code == 1
    minus, plus, loop = by["bisect:u2-"], by["bisect:u2+"], by["loop"]
    tol = minus["metrics"]["tolerance"]
    assert -1.0 - tol <= minus["metrics"]["threshold"] <= -1.0
    assert minus["metrics"]["passing"] > -1.0
    # just past -1 the drift is e^((-2 - 2b) t): the stored rate is that of the closed form
    b = minus["metrics"]["threshold"]
    assert minus["evidence"]["cases"][0]["kind"] == "unbounded"
    assert f"{-2 - 2 * b:.3g}/s" in minus["summary"]
    assert plus["verdict"] == "no_counterexample"
    # the fastest growth in the box: constant b = -1.5, rate -(2 + 2b) = 1
    rates = [c["growth_rate"] for c in loop["evidence"]["cases"] if c["kind"] == "unbounded"]
    assert rates and max(rates) == pytest.approx(1.0, abs=0.05)


def test_linear_stable_loop_has_no_counterexample_with_the_rule_of_three(
        run_cli, db_path: Path) -> None:
    # independent: s (s + 1)^3 + (s + 0.5) is Hurwitz, so the loop is BIBO stable
    roots = np.roots(np.polyadd(np.polymul([1, 0], [1, 3, 3, 1]), [1, 0.5]))
    assert roots.real.max() < 0
    code, by = montecarlo(run_cli, db_path, AUDIT / "linear_stable_3state.yaml")
    loop = by["loop"]
    assert code == 0 and loop["verdict"] == "no_counterexample"
    n = loop["metrics"]["samples"]
    assert n == sum(loop["evidence"]["tried"].values()) >= 40
    # No failure in n samples: P(no failure | p) = (1 - p)^n = 0.05 at the 95% bound.
    assert (1 - loop["metrics"]["failure_bound"]) ** n == pytest.approx(0.05, rel=1e-9)
    assert loop["metrics"]["failure_bound"] == pytest.approx(3.0 / n, rel=0.05)
    assert "3/N" in loop["summary"]
    assert f"{loop['metrics']['failure_bound']:.2g}" in loop["summary"]


@pytest.mark.slow
def test_sweep_of_a_sampled_gain_stops_below_two_over_h(run_cli, db_path: Path) -> None:
    # x[n+1] = (1 - k h) x[n] + h (u1 - k u2), h = 0.1: stable iff |1 - k h| < 1, k < 20
    code, by = montecarlo(run_cli, db_path, AUDIT / "sampled_gain_sweep.yaml")
    assert code == 1
    sweep = by["sweep:k"]
    assert sweep["metrics"]["limit"] == 19.5
    assert sweep["metrics"]["first_failing"] == 20.5
    for k in (5, 19, 19.5):
        assert by[f"k={k:g}"]["verdict"] == "no_counterexample"
    # |1 - 2.1| = 1.1 per 0.1 s: growth at ln(1.1)/0.1 = 0.953/s
    rates = [c["growth_rate"] for c in by["k=21"]["evidence"]["cases"]
             if c["kind"] == "unbounded"]
    assert rates and max(rates) == pytest.approx(math.log(1.1) / 0.1, rel=0.03)


@pytest.mark.slow
def test_tracking_bound_fails_and_holds_by_the_computed_margin(run_cli, db_path: Path,
                                                               tmp_path: Path) -> None:
    k, b2, tol = 49.0, 0.01, 0.05
    # plant step 5e-3 (h lambda = -0.25 for lambda = -50): RK4's fixed point under constant
    # inputs is the exact equilibrium and its step weights stay positive, so the closed forms
    # below hold as at 1e-3, for a fifth of the steps
    step = ("--option", "dt=0.005")
    code, by = montecarlo(run_cli, db_path, AUDIT / "tracking_margin.yaml", *step)
    worst = (1 + k * b2 + 1.5) / (1 + k)  # u1 = -1.5, u2 = +0.01
    loop = by["loop"]
    assert code == 1 and loop["verdict"] == "falsified"
    assert loop["metrics"]["worst_final_error"] == pytest.approx(worst, rel=1e-6)
    assert loop["metrics"]["worst_margin"] == pytest.approx(worst / tol, rel=1e-6)
    assert {c["kind"] for c in loop["evidence"]["cases"]} == {"tracking"}
    # |u1| <= 0.5: (1 + 0.49 + 0.5)/50 = 0.0398 < 0.05 (a first-order lag with a positive
    # impulse response: no bounded signal does worse than the constant)
    easy = tmp_path / "easy.yaml"
    easy.write_text((AUDIT / "tracking_margin.yaml").read_text().replace(
        "u1: {bound: 1.5}", "u1: {bound: 0.5}"))
    code, by = montecarlo(run_cli, db_path, easy, *step)
    loop = by["loop"]
    assert code == 0 and loop["verdict"] == "no_counterexample"
    assert loop["metrics"]["worst_margin"] == pytest.approx((1 + k * b2 + 0.5) / (1 + k) / tol,
                                                            rel=1e-6)


def test_slow_exponential_divergence_is_unbounded_at_any_amplitude(run_cli, db_path: Path
                                                                  ) -> None:
    # x' = 0.01 x + b: x = (b/0.01)(e^(0.01 t) - 1) is unbounded for every b > 0, however
    # small; x(20) = 22 b, far from any state bound
    code, by = montecarlo(run_cli, db_path, AUDIT / "slow_divergence.yaml")
    assert code == 1
    loop, bis = by["loop"], by["bisect:u1+"]
    kinds = {c["kind"] for c in loop["evidence"]["cases"]}
    assert kinds == {"unbounded"}
    tol = bis["metrics"]["tolerance"]
    assert 0 < bis["metrics"]["threshold"] <= tol and bis["metrics"]["passing"] == 0
    assert "0.01/s" in bis["summary"]  # the rate e^(eps t), from the unstable equilibrium
    # the criterion says what stays undecided: growth that is not sustained, or seen on a
    # horizon the budget cut short
    assert "criterion" in loop["evidence"] and "undecided" in loop["evidence"]["criterion"]


def test_slow_but_stable_constant_bias_is_bounded(run_cli, db_path: Path) -> None:
    # x' = -0.003 x + b settles on b/0.003 with time constant 333 s: bounded for every b,
    # although it halves its distance to x* only every 231 s (the extended run is 100 s)
    code, by = montecarlo(run_cli, db_path, AUDIT / "slow_divergence.yaml",
                          "--set", "eps=-0.003")
    assert by["bisect:u1+"]["verdict"] == "no_counterexample"
    # scipy: the trajectory of the largest bias approaches b/0.003 monotonically
    sol = solve_ivp(lambda t, x: -0.003 * x + 1.0, (0, 2000), [0.0], rtol=1e-10,
                    atol=1e-12)
    assert sol.y[0].max() < 1.0 / 0.003


@pytest.mark.slow
def test_slow_stable_loop_under_time_varying_disturbances_is_bounded(run_cli, db_path: Path
                                                                      ) -> None:
    # x' = -0.02 x + w, |w| <= 1: |x| <= |w|_inf * int_0^inf e^(-0.02 t) dt = 50 for every
    # admissible w, but a random piecewise w raises sup|x| from 14 on [0, 50] to 22 on
    # [0, 100] (time constant 50 s): that is no divergence
    code, by = montecarlo(run_cli, db_path, AUDIT / "slow_divergence.yaml",
                          "--set", "eps=-0.02")
    loop = by["loop"]
    assert code == 0 and loop["verdict"] == "no_counterexample"
    assert all(c["metrics"]["sup_state"] <= 50.0 for c in loop["evidence"]["cases"])


def test_sensor_bias_just_inside_the_threshold_is_not_flagged(run_cli, db_path: Path,
                                                              tmp_path: Path) -> None:
    # b = -0.997: y' = -0.006 y + 0.997 * 1.003 settles on 166.7 at the rate 0.006/s, so
    # slowly that the extended run (E = 100 s) covers less than one of its time constants
    # (10/0.006 s would be needed): no bias in [-0.997, 0] may be flagged; the constant
    # cases that approach y* so slowly are undecided, so the loop is inconclusive at most
    b = -0.997
    assert -(2 + 2 * b) < 0 and -b * (2 + b) / (2 + 2 * b) == pytest.approx(166.7, abs=0.1)
    spec = tmp_path / "inside.yaml"
    spec.write_text((AUDIT / "sensor_bias_gain2.yaml").read_text()
                    .replace("u1: {bound: 0.2}, u2: {bound: 1.5}", f"u2: {{bound: {-b}}}")
                    .replace("sign: both", "sign: negative"))
    code, by, err = results(run_cli, db_path, spec, "--only", "montecarlo")
    assert code in (0, 3), err
    assert by["bisect:u2-"]["verdict"] == "no_counterexample"
    assert by["loop"]["verdict"] in ("no_counterexample", "inconclusive")


@pytest.fixture
def stored_run(saddle_run) -> tuple[str, int, str]:
    """The shared saddle-node run: its id, number of stored cases and database."""
    code, printed, db = saddle_run
    assert code == 1
    run_id = printed["run_id"]
    rows = stored_results(db, run_id, "montecarlo")
    return run_id, sum(len(r["evidence"].get("cases", [])) for r in rows), str(db)


def test_replay_reproduces_every_stored_case_exactly(run_cli, stored_run) -> None:
    run_id, n, db = stored_run
    code, out, _ = run_cli("replay", run_id, "--json", "--db", db)
    replay = json.loads(out)
    assert code == 0 and replay["exact"] is True and len(replay["cases"]) == n
    assert all(c["stored"] == c["replayed"] for c in replay["cases"])
    last = replay["cases"][-1]
    assert last["target"] == "bisect:u1+" and last["kind"] == "escape"
    code, out, _ = run_cli("replay", run_id[:8], "--case", str(n - 1), "--db", db)
    assert code == 0 and "reproduced exactly" in out


def test_replay_bad_arguments_exit_2_and_create_nothing(run_cli, stored_run,
                                                        tmp_path: Path) -> None:
    run_id, n, db = stored_run
    code, _, err = run_cli("replay", run_id, "--case", str(n), "--db", db)
    assert code == 2 and f"cases 0 to {n - 1}" in err and "Traceback" not in err
    code, _, err = run_cli("replay", "feedfacecafe", "--db", db)
    assert code == 2 and "no run" in err
    missing = tmp_path / "elsewhere.db"
    code, _, err = run_cli("replay", run_id, "--db", str(missing))
    assert code == 2 and "no results database" in err and not missing.exists()


# --- structure: S(P, C_P) against numpy.roots of den_P den_C + num_P num_C ------------

def structure_spec(tmp_path: Path, plant_P: str, C_P: str, M: str = "identity") -> Path:
    path = tmp_path / "structure.yaml"
    path.write_text(f"nlverify: 1\nname: audit-structure\nplant: {{class: L, P: {plant_P}, "
                    f"F: [\"0*y\"], M: {M}}}\ncontroller: {{undo: {{C_P: {C_P}}}}}\n"
                    "disturbances: {u1: {bound: 0.1}, u2: {bound: 0.1}}\n"
                    "checks: [structure]\n")
    return path


def structure(run_cli: Any, db_path: Path, spec: Path
              ) -> tuple[int, dict[str, dict[str, Any]], str]:
    return results(run_cli, db_path, spec)


def poles_of(summary: str) -> np.ndarray:
    listed = summary.split("poles ", 1)[1].split(", ")
    return np.array([complex(p.replace("j", "") + "j") if "j" in p else complex(float(p))
                     for p in listed])


@pytest.mark.parametrize(("C_P", "num_c", "den_c"), [
    ("{tf: {num: [4, 8], den: [1, 5]}}", [4, 8], [1, 5]),  # lead-lag 4 (s + 2)/(s + 5)
    ("{zpk: {zeros: [-2], poles: [[-1, 2]], gain: 3}}", [3, 6], [1, 2, 5]),
    # C(sI - A)^-1 B + D = 1/(s^2 + 3s + 2) + 2 = (2 s^2 + 6 s + 5)/(s^2 + 3 s + 2)
    ("{ss: {A: [[0, 1], [-2, -3]], B: [[0], [1]], C: [[1, 0]], D: [[2]]}}",
     [2, 6, 5], [1, 3, 2]),
    ("{gain: -1}", [-1], [1]),  # positive feedback: unstable
    ("{zpk: {zeros: [], poles: [[-1, 2]], gain: -10}}", [-10], [1, 2, 5]),
])
def test_closed_loop_poles_match_the_characteristic_polynomial(
        run_cli, db_path: Path, tmp_path: Path, C_P: str, num_c: list[float],
        den_c: list[float]) -> None:
    num_p, den_p = [1], [1, 1, 0]  # P = 1/(s (s + 1))
    spec = structure_spec(tmp_path, "{tf: {num: [1], den: [1, 1, 0]}}", C_P)
    code, by, _ = structure(run_cli, db_path, spec)
    expected = np.roots(np.polyadd(np.polymul(den_p, den_c), np.polymul(num_p, num_c)))
    result = by["S(P, C_P)"]
    assert by["loop"]["metrics"]["n_admitted"] == 2  # u1 and u2, both bounded by 0.1
    stable = expected.real.max() < 0
    assert result["verdict"] == ("proved" if stable else "falsified")
    assert code == (0 if stable else 1)
    assert result["metrics"]["spectral_abscissa"] == pytest.approx(expected.real.max(),
                                                                   abs=1e-9)
    got = poles_of(result["summary"])
    assert len(got) == len(expected)
    assert np.sort_complex(got) == pytest.approx(np.sort_complex(expected), abs=1e-3)


@pytest.mark.parametrize(("plant_P", "C_P", "words"), [
    ("{tf: {num: [1], den: [1, 1, 0]}}", "{tf: {num: [1, 2, 3], den: [1, 5]}}",
     "improper transfer function"),
    ("{ss: {A: [[0]], B: [[1]], C: [[1]], D: [[1]]}}", "{gain: 1}", "strictly proper"),
    ("{tf: {num: [1], den: [0, 0]}}", "{gain: 1}", "denominator"),
    ("{tf: {num: [1], den: [1, 0]}}", "{ss: {A: [[0, 1], [-2, -3]], B: [[0], [1]], "
     "C: [[1, 0]], D: [[0, 1]]}}", "D must be"),
])
def test_improper_or_algebraic_loop_specs_get_one_clear_line(
        run_cli, db_path: Path, tmp_path: Path, plant_P: str, C_P: str, words: str) -> None:
    spec = structure_spec(tmp_path, plant_P, C_P)
    code, out, err = run_cli("check", str(spec))
    assert code == 2 and words in err and out == ""
    assert not db_path.exists()  # nothing written
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert err.startswith("error: ") and "structure.yaml:" in err


def test_inverse_of_a_map_that_is_not_onto_is_reported_not_nan(run_cli, db_path: Path,
                                                               tmp_path: Path) -> None:
    # M = exp: no real preimage for z <= 0, about half the samples of |z| <= 100
    spec = structure_spec(tmp_path, "{tf: {num: [1], den: [1, 0]}}", "{gain: 1}",
                          M='{map: ["exp(y)"]}')
    code, by, _ = structure(run_cli, db_path, spec)
    m = by["M"]
    assert code == 1 and m["verdict"] == "falsified"
    assert "not finite" in m["summary"] and "nan" not in m["summary"]
    assert m["evidence"]["z"][0] <= 0
    assert 0.4 < m["metrics"]["non_finite"] / m["metrics"]["samples"] < 0.6
    # a unimodular M with a Newton inverse: M(M^-1(z)) = z
    spec = structure_spec(tmp_path, "{tf: {num: [1], den: [1, 0]}}", "{gain: 1}",
                          M='{map: ["2*y + sin(y)"]}')
    code, by, _ = structure(run_cli, db_path, spec)
    assert code == 0 and by["M"]["verdict"] == "proved"
    assert by["M"]["metrics"]["max_relative_residual"] < 1e-9


def test_a_stiff_stable_loop_is_inconclusive_not_a_finite_escape(run_cli, db_path: Path
                                                                ) -> None:
    # k = 10^6: x' = -(1 + k) x + k (1 - u2) + u1 is stable (lambda = -1000001) and tracks
    # r = 1 to within 1e-6, but RK4 at the default step 1e-3 (h lambda = -1000, limit
    # -2.785) blows up: the check must say so instead of reporting an escape
    code, by, _ = results(run_cli, db_path, AUDIT / "tracking_margin.yaml", "--only",
                          "montecarlo", "--set", "k=1e6")
    loop = by["loop"]
    assert code == 3 and loop["verdict"] == "inconclusive"
    assert loop["metrics"]["fastest_mode"] == pytest.approx(1e6 + 1)
    assert loop["metrics"]["stiffness"] == pytest.approx((1e6 + 1) * 1e-3)
    assert "too stiff" in loop["summary"] and "dt <= 2e-06" in loop["summary"]


def _decaying_error_escapes(d0: float) -> bool:
    """Reference solver (solve_ivp, rtol 1e-10): y' = y^2 - y - d0 e^(-t) from 0 reaches 1e6."""
    def big(t: float, x: np.ndarray) -> float:
        return abs(x[0]) - 1e6
    big.terminal = True  # type: ignore[attr-defined]
    sol = solve_ivp(lambda t, x: [x[0] ** 2 - x[0] - d0 * math.exp(-t)], (0, 200), [0.0],
                    rtol=1e-10, atol=1e-12, events=big)
    return sol.status == 1


@pytest.mark.slow
def test_bisect_on_a_generated_disturbance_matches_scipy(run_cli, db_path: Path) -> None:
    lo, hi = 0.0, -5.0  # independent bisection on d(0) < 0 with solve_ivp at rtol 1e-10
    assert _decaying_error_escapes(hi) and not _decaying_error_escapes(lo)
    for _ in range(30):
        mid = (lo + hi) / 2
        lo, hi = (lo, mid) if _decaying_error_escapes(mid) else (mid, hi)
    critical = (lo + hi) / 2  # -1.44580
    assert not _decaying_error_escapes(5.0)
    code, by = montecarlo(run_cli, db_path, AUDIT / "decaying_sensor_error.yaml")
    minus = by["bisect:u2-"]
    tol = minus["metrics"]["tolerance"]
    assert code == 1 and minus["verdict"] == "falsified"
    assert critical - tol - 1e-3 <= minus["metrics"]["threshold"] <= critical + 1e-3
    assert minus["evidence"]["cases"][0]["kind"] == "escape"
    assert by["bisect:u2+"]["verdict"] == "no_counterexample"
