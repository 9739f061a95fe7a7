"""The lyapunov check and its certificates against closed forms and independent solvers.

Tolerances: bisection on the level stops at a relative 1e-3 (the default ``tolerance``),
so a certified bound lies within [exact, exact·(1 + 1e-3)]; rates from the LMI bisection
lie within [exact·(1 − 1e-3), exact].
"""

from __future__ import annotations

import json
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla

from nlverify.certify import exact
from nlverify.certify.linear import decay_rate, lyapunov_equation
from nlverify.certify.polynomial import constant, to_poly
from nlverify.certify.sos import SosProblem, solve_sos, total_degree
from nlverify.evidence import CertificateEvidence, Evidence

SPECS = Path(__file__).resolve().parent.parent / "specs"


def _certify(run_cli, path: Path | str, *args: str) -> tuple[int, dict]:
    code, out, err = run_cli("certify", str(path), "--json", "--no-store", *args)
    assert code in (0, 1, 3), err
    return code, json.loads(out)


def _result(data: dict, target: str) -> dict:
    return next(c for c in data["certificates"] if c["target"] == target) | next(
        c for c in data["checks"] if c["target"] == target)


def _spec(tmp_path: Path, name: str, body: str) -> Path:
    path = tmp_path / f"{name}.yaml"
    path.write_text(f"nlverify: 1\nname: {name}\n{body}")
    return path


# --- linear loops -------------------------------------------------------------------------

def test_lyapunov_equation_matches_the_closed_form_of_a_diagonal_matrix():
    a = np.diag([-1.0, -3.0])
    cert = lyapunov_equation(a)
    # A'P + PA + I = 0 with A diagonal: P = diag(1 / (2 |a_i|))
    np.testing.assert_allclose(cert.P, np.diag([0.5, 1 / 6]), rtol=1e-12)
    assert cert.verified and cert.rate > 0


def test_lyapunov_equation_agrees_with_scipy_on_a_companion_matrix():
    a = np.array([[0.0, 1.0], [-6.0, -5.0]])
    cert = lyapunov_equation(a)
    reference = sla.solve_continuous_lyapunov(a.T, -np.eye(2))
    np.testing.assert_allclose(cert.P, reference, rtol=1e-12)
    np.testing.assert_allclose(a.T @ cert.P + cert.P @ a, -np.eye(2), atol=1e-12)


def test_decay_rate_lmi_reaches_the_known_rate():
    # eigenvalues -2 and -3: the best quadratic decay rate is 2 (not attained exactly)
    cert = decay_rate([np.array([[0.0, 1.0], [-6.0, -5.0]])])
    assert cert.proved
    assert 2 * (1 - 1e-3) <= cert.rate <= 2


def test_polytope_without_common_quadratic_function_is_reported_infeasible():
    a1 = np.array([[-1.0, 10.0], [0.0, -1.0]])
    a2 = a1.T
    # each vertex is Hurwitz, but their average has the eigenvalue +4: no common V
    assert np.linalg.eigvals(a1).real.max() < 0 and np.linalg.eigvals(a2).real.max() < 0
    assert np.linalg.eigvals((a1 + a2) / 2).real.max() == pytest.approx(4.0)
    cert = decay_rate([a1, a2])
    assert not cert.proved and cert.status == "infeasible"


def test_linear_loop_rate_through_the_cli(run_cli, tmp_path):
    path = _spec(tmp_path, "linear2", "plant:\n  states: {x1: 0, x2: 0}\n  inputs: [u]\n"
                 "  outputs: {y: x1}\n  dynamics: {x1: x2, x2: u}\n"
                 "controller: {map: \"-6*y - 5*x2\"}\n"
                 "checks: {lyapunov: {certificates: [linearization]}}\n")
    path.write_text(path.read_text().replace("outputs: {y: x1}", "outputs: {y: x1, x2: x2}"))
    code, data = _certify(run_cli, path)
    result = _result(data, "linearization")
    assert code == 0 and result["verdict"] == "proved"
    assert 2 * (1 - 1e-3) <= result["metrics"]["rate"] <= 2
    assert "globally" in result["summary"]



def test_a_loop_that_is_a_bare_disturbance_is_an_integrator_not_a_crash(run_cli, tmp_path):
    # u = y cancels -x: x' = u1, a pure integrator of the disturbance (every x is an
    # equilibrium for w = 0, and |u1| <= 1/2 drifts x at up to 1/2 from every state), so
    # neither certificate can hold; the right-hand side is the bare symbol u1
    path = _spec(tmp_path, "drift", "plant:\n  states: {x: 0}\n  inputs: [u]\n"
                 "  outputs: {y: x}\n  dynamics: {x: \"-x + u\"}\n"
                 "controller: {map: \"y\"}\ndisturbances:\n  u1: {bound: 0.5}\n")
    code, data = _certify(run_cli, path, "--certificate", "ultimate_bound",
                          "--certificate", "linearization")
    assert code == 3
    assert {_result(data, t)["verdict"] for t in ("ultimate_bound", "linearization")} == {
        "inconclusive"}

# --- Lur'e systems: the circle criterion as a polytope of gains ----------------------------

def _circle_gain() -> float:
    """k_c = −1 / min_ω Re G(jω) for G(s) = 1/(s² + 3s + 2); with a = ω²,
    Re G = (2 − a)/(a² + 5a + 4), smallest at a = 2 + √18 (closed form)."""
    a = 2 + np.sqrt(18.0)
    return -1 / ((2 - a) / (a * a + 5 * a + 4))


LURE = ("parameters: {kappa: 0}\n"
        "plant:\n  states: {x1: 0, x2: 0}\n  inputs: [u]\n  outputs: {y: x1, x2: x2}\n"
        "  dynamics: {x1: x2, x2: \"-2*x1 - 3*x2 + u\"}\n"
        "controller: {map: \"-kappa*y\"}\n"
        "checks: {lyapunov: {certificates: [polytope], polytope: "
        "{parameters: {kappa: [0, KMAX]}}}}\n")


@pytest.mark.parametrize("factor, proved", [(0.9, True), (1.1, False)])
def test_lure_sector_inside_the_circle_criterion_is_proved_outside_not(
        run_cli, tmp_path, factor, proved):
    # x'' + 3x' + 2x = -phi(t, x) with phi in the sector [0, k]: a common quadratic
    # Lyapunov function of the two vertices (gain 0 and k, a rank-one difference) exists
    # exactly when the circle criterion 1 + k Re G(jw) > 0 holds.
    k = factor * _circle_gain()
    for gain in (0.0, k):  # both vertices are Hurwitz, so only the common V can fail
        assert np.linalg.eigvals(np.array([[0, 1], [-2 - gain, -3]])).real.max() < 0
    path = _spec(tmp_path, "lure", LURE.replace("KMAX", repr(float(k))))
    code, data = _certify(run_cli, path)
    result = _result(data, "polytope")
    assert result["verdict"] == ("proved" if proved else "inconclusive")
    assert code == (0 if proved else 3)


# --- ultimate bounds -----------------------------------------------------------------------

def _largest_root_of_the_worst_case(coefficients_of_y) -> float:
    roots = np.roots(coefficients_of_y)
    return float(max(r.real for r in roots if abs(r.imag) < 1e-9))


def test_example14_is_proved_with_a_bound_containing_the_reachable_set(run_cli):
    code, data = _certify(run_cli, SPECS / "example14.yaml")
    result = _result(data, "ultimate_bound")
    assert result["verdict"] == "proved"
    bounds = result["evidence"]["bounds"]
    # y' = u1 - u2 + y^2 - y - (y + u2)^2 - (y + u2)^3 decreases in u2 (its derivative
    # -1 - 2s - 3s^2, s = y + u2, has no real root), so the worst case is u1 = 1, u2 = -1:
    # y' = -y^3 + 3y^2 - 2y + 2, whose real root 2.5214 bounds the reachable set above
    worst = _largest_root_of_the_worst_case([-1, 3, -2, 2])
    assert bounds["y_min"] <= -1 and bounds["y_max"] >= 2.5214
    assert worst == pytest.approx(2.5214, abs=1e-4)
    assert worst <= bounds["y_max"] <= worst * (1 + 1e-3)


def test_example11_is_not_proved_and_says_why(run_cli):
    code, data = _certify(run_cli, SPECS / "example11.yaml")
    result = _result(data, "ultimate_bound")
    assert result["verdict"] == "inconclusive"
    assert "infeasible" in result["summary"] and "montecarlo" in result["summary"]


def test_well_designed_undo_is_proved(run_cli, tmp_path):
    # y' = y^3 - (y + u2) - 2 (y + u2)^3 + u1: F = (.)^3, C_P = I + (.)^3
    path = _spec(tmp_path, "undo-cubic",
                 "plant: {class: L, output: [y], M: identity, P: {tf: {num: [1], den: [1, 0]}},"
                 " F: [\"y**3\"]}\ncontroller: {undo: {C_P: {map: [\"e + e**3\"]}}}\n"
                 "disturbances: {u1: {bound: 1.0}, u2: {bound: 1.0}}\n")
    code, data = _certify(run_cli, path)
    result = _result(data, "ultimate_bound")
    assert result["verdict"] == "proved"
    # y' decreases in u2 (derivative -1 - 6 (y + u2)^2): the worst case u1 = 1, u2 = -1
    # gives y' = y^3 - y + 1 - 2 (y - 1)^3 + 1 = -y^3 + 6y^2 - 7y + 4
    worst = _largest_root_of_the_worst_case([-1, 6, -7, 4])
    assert worst <= result["evidence"]["bounds"]["y_max"] <= worst * (1 + 1e-3)


@pytest.mark.parametrize("b", [0.5, 2.0])
def test_cubic_decay_has_its_exact_ultimate_bound(run_cli, tmp_path, b):
    # x' = -x^3 + u1, |u1| <= b: every trajectory enters |x| <= b^(1/3), and no smaller set
    path = _spec(tmp_path, "cubic", "plant: {states: {x: 0}, inputs: [u], outputs: {y: x},"
                 " dynamics: {x: \"-x**3 + u\"}}\ncontroller: {map: \"0\"}\n"
                 f"disturbances: {{u1: {{bound: {b}}}}}\n")
    code, data = _certify(run_cli, path, "--certificate", "ultimate_bound")
    result = _result(data, "ultimate_bound")
    assert code == 0 and result["verdict"] == "proved"
    exact_bound = b ** (1 / 3)
    assert exact_bound <= result["evidence"]["bounds"]["sup_abs_y"] <= exact_bound * (1 + 1e-3)


# --- regions of attraction and contraction --------------------------------------------------

def test_example2_region_of_attraction_lies_inside_the_escape_threshold(run_cli):
    from scipy.integrate import solve_ivp

    code, data = _certify(run_cli, SPECS / "example2-observer-cubic.yaml",
                          "--certificate", "region_of_attraction")
    result = _result(data, "region_of_attraction")
    assert result["verdict"] == "proved"
    d_max = result["metrics"]["u20_max"]
    # the escape threshold for y(0) = 0 is d(0) = 1.6194 (LSODA, rtol 1e-10, in the spec)
    assert 0.5 < d_max < 1.6194
    # independent check: from the certified edge the loop converges
    sol = solve_ivp(lambda t, x: [-(x[0] + x[1]) + x[0] ** 3 - (x[0] + x[1]) ** 3, -x[1]],
                    (0, 30), [0.0, d_max], rtol=1e-10, atol=1e-12)
    assert sol.success and abs(sol.y[0, -1]) < 1e-6
    # and on the stored samples V' < 0 wherever V <= c (x* = 0 aside)
    evidence = result["evidence"]
    P, c = np.array(evidence["P"]), evidence["level"]
    inside = [(x, vdot) for *x, vdot in evidence["samples"]
              if 0 < np.array(x) @ P @ np.array(x) <= c]
    assert inside and all(vdot < 0 for _, vdot in inside)


def test_contraction_rate_of_the_tanh_loop(run_cli, tmp_path):
    # x' = -x + 0.5 tanh(x) + u1: slopes in [-1, -0.5], so the rate is 0.5 with P = 1
    path = _spec(tmp_path, "tanh", "plant: {states: {x: 0}, inputs: [u], outputs: {y: x},"
                 " dynamics: {x: \"-x + 0.5*tanh(x) + u\"}}\ncontroller: {map: \"0\"}\n"
                 "disturbances: {u1: {bound: 1.0}}\n"
                 "checks: {lyapunov: {certificates: [contraction], region: {x: [-50, 50]}}}\n")
    code, data = _certify(run_cli, path)
    result = _result(data, "contraction")
    assert code == 0 and result["verdict"] == "proved"
    assert 0.5 * (1 - 1e-6) <= result["metrics"]["rate"] <= 0.5
    # incremental gain from u1 to x: 1 / rate = 2 (P = 1)
    assert result["metrics"]["incremental_gain"] == pytest.approx(2.0, rel=1e-3)


# --- trust ---------------------------------------------------------------------------------

def test_exact_psd_check():
    half = Fraction(1, 2)
    assert exact.is_psd([[Fraction(1), Fraction(1)], [Fraction(1), Fraction(1)]])
    assert not exact.is_psd([[Fraction(1), Fraction(1)], [Fraction(1), Fraction(1)]],
                            strict=True)
    assert not exact.is_psd([[Fraction(1), Fraction(2)], [Fraction(2), Fraction(1)]])
    # a zero diagonal entry with a nonzero row is not PSD
    assert not exact.is_psd([[Fraction(0), half], [half, Fraction(1)]])


def test_sos_of_a_polynomial_that_is_negative_somewhere_is_not_verified():
    import sympy as sp

    x = sp.Symbol("x", real=True)
    target = to_poly(x ** 4 - x ** 2, (x,))  # negative at x = 0.5
    problem = SosProblem(1, target, (), total_degree(target, []))
    assert not solve_sos(problem).verified
    shifted = to_poly(x ** 4 - x ** 2 + sp.Rational(1, 4), (x,))  # (x^2 - 1/2)^2
    assert solve_sos(SosProblem(1, shifted, (), 4)).verified
    box = (("1 - x^2", to_poly(1 - x ** 2, (x,))),)
    # 1 - x^2 >= 0 on the box: an S-procedure identity exists; without the box none
    assert solve_sos(SosProblem(1, constant(1, 1) | {(2,): Fraction(-1)}, box, 2)).verified


@pytest.mark.parametrize("status", ["optimal_inaccurate", "infeasible", "solver_error"])
def test_a_status_other_than_optimal_never_proves(run_cli, monkeypatch, status):
    import nlverify.certify.linear as linear
    import nlverify.certify.sos as sos

    monkeypatch.setattr(sos, "solve", lambda problem: status)
    monkeypatch.setattr(linear, "solve", lambda problem: status)
    code, data = _certify(run_cli, SPECS / "example14.yaml")
    assert code == 1  # the spec expects proved
    for result in data["checks"]:
        assert result["verdict"] == "inconclusive"


def test_no_proof_without_the_exact_re_verification(run_cli, monkeypatch):
    import nlverify.certify.sos as sos

    monkeypatch.setattr(sos, "verify", lambda *args: (False, "tampered", {}))
    code, data = _certify(run_cli, SPECS / "example14.yaml", "--certificate", "ultimate_bound")
    assert _result(data, "ultimate_bound")["verdict"] == "inconclusive"


def test_stored_multipliers_reproduce_the_identity_of_example14(run_cli):
    # the stored σ's satisfy p = σ0 + Σ σ_k g_k up to the floats they are printed as
    code, data = _certify(run_cli, SPECS / "example14.yaml", "--certificate", "ultimate_bound")
    evidence = _result(data, "ultimate_bound")["evidence"]
    (sigmas,) = evidence["rechecked"]["multipliers"]
    assert evidence["rechecked"]["variables"] == ["xp1", "u1", "u2"]
    assert set(sigmas) >= {"sigma0", "V - c"}
    rng = np.random.default_rng(0)
    c, eps = evidence["level"], evidence["margins"]["epsilon"]

    def value(poly, point):
        return sum(q * np.prod([x ** int(k) for x, k in zip(point, m.split(","), strict=True)])
                   for m, q in poly.items())

    for y, u1, u2 in rng.uniform(-3, 3, size=(20, 3)):
        f = u1 - u2 + y ** 2 - y - (y + u2) ** 2 - (y + u2) ** 3
        p = -2 * y * f - eps * (y ** 2 - c)
        g = {"V - c": y ** 2 - c, "|u1| <= 1": 1 - u1 ** 2, "|u2| <= 1": 1 - u2 ** 2,
             "(|u1| <= 1) (|u2| <= 1)": (1 - u1 ** 2) * (1 - u2 ** 2)}
        point = (y, u1, u2)
        rhs = value(sigmas["sigma0"], point) + sum(value(sigmas[k], point) * g[k]
                                                   for k in sigmas if k != "sigma0")
        assert rhs == pytest.approx(p, rel=1e-6, abs=1e-6)


def test_certificate_evidence_round_trips():
    e = CertificateEvidence(method="ultimate_bound", states=["y"], V="y**2", P=[[1.0]],
                            level=float("inf"), bounds={"sup_abs_y": 2.5}, status="optimal")
    assert Evidence.from_json(e.to_json()) == e


# --- applicability and options -------------------------------------------------------------

def test_non_polynomial_loop_is_skipped_with_the_reason(run_cli, tmp_path):
    path = _spec(tmp_path, "tanh-sos", "plant: {states: {x: 0}, inputs: [u], outputs: {y: x},"
                 " dynamics: {x: \"-x + tanh(x) + u\"}}\ncontroller: {map: \"0\"}\n"
                 "checks: {lyapunov: {certificates: [ultimate_bound]}}\n")
    code, out, err = run_cli("check", str(path), "--no-store")
    assert "skipped lyapunov" in out and "tanh" in out


def test_bad_option_is_one_located_line(run_cli, tmp_path):
    path = _spec(tmp_path, "bad", "plant: {states: {x: 0}, inputs: [u], outputs: {y: x},"
                 " dynamics: {x: \"-x + u\"}}\ncontroller: {map: \"0\"}\n"
                 "checks: {lyapunov: {region: {x: [2, 1]}}}\n")
    code, out, err = run_cli("certify", str(path), "--no-store")
    assert code == 2 and "checks.lyapunov.region" in err and "lo < hi" in err
    assert len(err.strip().splitlines()) == 1


def test_a_flat_right_hand_side_is_not_taken_for_an_equilibrium(run_cli, tmp_path):
    # x' = -x^63 is below 1e-18 at x = 0.5 but that is no equilibrium: no linearization
    path = _spec(tmp_path, "flat", "plant: {states: {x: 0.5}, inputs: [u], outputs: {y: x},"
                 " dynamics: {x: \"-x**63 + u\"}}\ncontroller: {map: \"0\"}\n"
                 "checks: {lyapunov: {certificates: [linearization]}}\n")
    code, out, err = run_cli("check", str(path), "--no-store")
    assert "skipped lyapunov" in out and "no equilibrium" in out


def test_irrational_constants_are_taken_as_the_doubles_simulated(run_cli, tmp_path):
    # x' = -pi x^3 + sqrt(2) u1, |u1| <= 0.5: the bound solves pi x^3 = sqrt(2)/2 exactly
    path = _spec(tmp_path, "pi", "plant: {states: {x: 0}, inputs: [u], outputs: {y: x},"
                 " dynamics: {x: \"-pi*x**3 + sqrt(2)*u\"}}\ncontroller: {map: \"0\"}\n"
                 "disturbances: {u1: {bound: 0.5}}\n")
    code, data = _certify(run_cli, path, "--certificate", "ultimate_bound")
    exact_bound = (np.sqrt(2) / 2 / np.pi) ** (1 / 3)
    sup = _result(data, "ultimate_bound")["evidence"]["bounds"]["sup_abs_y"]
    assert exact_bound <= sup <= exact_bound * (1 + 1e-3)


@pytest.mark.slow
@pytest.mark.parametrize("spec", ["example14.yaml", "example11.yaml",
                                  "sec233-nonlinear-damping.yaml",
                                  "example2-observer-cubic.yaml",
                                  "appendixA-model-follower.yaml"])
def test_catalog_lyapunov_expectations_hold(run_cli, spec):
    code, data = _certify(run_cli, SPECS / spec)
    assert code == 0, [(c["target"], c["verdict"], c["summary"]) for c in data["checks"]]
    assert data["expectations"] and all(e["met"] for e in data["expectations"])


@pytest.mark.parametrize("overrides, epsilon, proved", [
    ((), 1.9, True), (("delta=2",), 1.9, True), ((), 2.1, False), (("delta=0",), 1.9, False)])
def test_sec233_damping_proves_exponential_tracking(run_cli, overrides, epsilon, proved):
    # e = y - r, V = e^2: V' = -2e^2 + 2e (2 y d1 + d1^2 + d2 - delta sgn(e)(2 + 2|y|)).
    # For delta >= 1 the bracket is <= 0 on every sign piece (|2 y d1| <= 2|y|,
    # d1^2 + d2 <= 2), so V' <= -2V, with equality at d1 = d2 = 1, y > r, delta = 1: the
    # rate 1.9 is proved and 2.1 is not. delta = 0 with a constant d1 = 1 gives
    # e' = e + 3 (r = 1): unbounded, so no ultimate bound can be proved.
    args = [a for o in overrides for a in ("--set", o)]
    code, data = _certify(run_cli, SPECS / "sec233-nonlinear-damping.yaml", "--certificate",
                          "ultimate_bound", "--set", f"checks.lyapunov.epsilon={epsilon}",
                          *args)
    result = _result(data, "ultimate_bound")
    assert result["verdict"] == ("proved" if proved else "inconclusive")
    if proved:
        assert result["evidence"]["level"] == 0  # V' <= -eps V: tracking, not a bound
        assert "exponentially" in result["summary"]


@pytest.mark.parametrize("k, proved", [(2.0, False), (0.5, True)])
def test_a_worst_case_inside_the_box_is_not_reduced_to_its_vertices(run_cli, tmp_path, k,
                                                                     proved):
    # x' = (-1 + k (1 - u1^2)) x, |u1| <= 1: at the vertices u1 = +-1, x' = -x, but u1 = 0
    # gives x' = (k - 1) x, unstable for k = 2. V' is convex in u1 there, so only the box
    # program is sound: it must fail for k = 2 and prove x -> 0 for k = 0.5 (rate 1/2).
    path = _spec(tmp_path, "peak", "plant: {states: {x: 1}, inputs: [u], outputs: {y: x},"
                 f" dynamics: {{x: \"-x + {k}*(1 - u**2)*x\"}}}}\ncontroller: {{map: \"0\"}}\n"
                 "disturbances: {u1: {bound: 1.0}}\n"
                 "checks: {lyapunov: {certificates: [ultimate_bound]}}\n")
    code, data = _certify(run_cli, path)
    result = _result(data, "ultimate_bound")
    assert result["verdict"] == ("proved" if proved else "inconclusive")
    if proved:
        assert result["evidence"]["level"] == 0


# --- polynomial V of a chosen degree --------------------------------------------------------

DUFFING = ("plant: {states: {x1: 0, x2: 0}, inputs: [u], outputs: {y: x1, x2: x2},"
           " dynamics: {x1: x2, x2: \"-x1**3 - x2 + u\"}}\ncontroller: {map: \"0\"}\n"
           "disturbances: {u1: {bound: 1.0}}\n")


def _bang_bang_amplitude() -> float:
    """sup |x1| on the limit cycle of x1'' + x1' + x1^3 = sign(x1'), an admissible input
    (|u1| <= 1) that pumps energy in: a lower bound of any ultimate bound (scipy,
    rtol 1e-9; the switching is located by events)."""
    from scipy.integrate import solve_ivp

    x, t, peak = [0.0, 1e-9], 0.0, 0.0
    while t < 60:
        sign = 1.0 if x[1] > 0 else -1.0

        def turn(t, x):
            return x[1]
        turn.terminal, turn.direction = True, -sign
        sol = solve_ivp(lambda t, x, sign=sign: [x[1], -x[0] ** 3 - x[1] + sign], (t, 60), x,
                        rtol=1e-9, atol=1e-12, events=turn, dense_output=True)
        if t > 30:
            peak = max(peak, float(np.abs(sol.y[0]).max()))
        t, x = float(sol.t[-1]), [float(sol.y[0, -1]), -sign * 1e-12]
    return peak


@pytest.mark.slow
def test_duffing_needs_a_quartic_v(run_cli, tmp_path):
    # x1' = x2, x2' = -x1^3 - x2 + u1: no quadratic V = x'Px works, for along
    # x2 = -lam x1^3 V' = 2 lam (p22 - lam (p22 - p12)) x1^6 + O(x1^4) -> +inf for small
    # lam > 0. A quartic V does: the certified bound must contain the limit cycle that the
    # admissible u1 = sign(x2) drives (|x1| up to about 1.304).
    quadratic = _spec(tmp_path, "duffing2", DUFFING)
    code, data = _certify(run_cli, quadratic, "--certificate", "ultimate_bound")
    assert _result(data, "ultimate_bound")["verdict"] == "inconclusive"
    quartic = _spec(tmp_path, "duffing4", DUFFING + "checks: {lyapunov: {degree: 4}}\n")
    code, data = _certify(run_cli, quartic, "--certificate", "ultimate_bound")
    result = _result(data, "ultimate_bound")
    assert result["verdict"] == "proved", result["summary"]
    reached = _bang_bang_amplitude()
    assert reached == pytest.approx(1.3043, abs=1e-3)
    bound = result["evidence"]["bounds"]["sup_abs_y"]
    assert reached <= bound < 1.5
    # the stored V and s satisfy V >= s x1^2 and V' <= -eps (V - 1) on random samples
    evidence = result["evidence"]
    coefficients = evidence["rechecked"]["V_coefficients"]
    s, eps = evidence["margins"]["s"], evidence["margins"]["epsilon"]

    def V(x1, x2):
        return sum(c * x1 ** int(m.split(",")[0]) * x2 ** int(m.split(",")[1])
                   for m, c in coefficients.items())

    rng = np.random.default_rng(1)
    for x1, x2, u in rng.uniform(-3, 3, size=(200, 3)) * [1, 1, 1 / 3]:
        h = 1e-6
        dv1 = (V(x1 + h, x2) - V(x1 - h, x2)) / (2 * h)
        dv2 = (V(x1, x2 + h) - V(x1, x2 - h)) / (2 * h)
        vdot = dv1 * x2 + dv2 * (-x1 ** 3 - x2 + u)
        assert V(x1, x2) >= s * x1 ** 2 - 1e-9
        assert vdot <= -eps * (V(x1, x2) - 1) + 1e-6


def test_quartic_v_tightens_example14s_lower_bound(run_cli, tmp_path):
    # The reachable set is [-1, 2.5214]: y' decreases in u2, so the extremes are the roots
    # of the worst cases u1 = -u2 = 1 (2.5214) and u1 = -u2 = -1 (y' = -2 + y^2 - y -
    # (y + 1)^2 - (y + 1)^3, root -1). V = p y^2 (centred at x* = 0) gives a symmetric
    # interval, so its lower end is at most -2.5214; an asymmetric quartic V gets close to -1.
    # (--set writes the whole number 4 as the integer the option needs)
    code, data = _certify(run_cli, SPECS / "example14.yaml", "--certificate", "ultimate_bound",
                          "--set", "checks.lyapunov.degree=4")
    result = _result(data, "ultimate_bound")
    assert result["verdict"] == "proved", result["summary"]
    bounds = result["evidence"]["bounds"]
    worst = _largest_root_of_the_worst_case([-1, 3, -2, 2])
    assert worst <= bounds["y_max"] <= worst * 1.01
    # y' at u1 = -u2 = -1 is -y^3 - 3y^2 - 6y - 4 = -(y + 1)(y^2 + 2y + 4): one real root
    assert _largest_root_of_the_worst_case([-1, -3, -6, -4]) == pytest.approx(-1.0)
    assert -1.2 <= bounds["y_min"] <= -1


def test_quartic_v_of_the_cubic_decay_meets_its_exact_bound(run_cli, tmp_path):
    # x' = -x^3 + u1, |u1| <= 2: the exact ultimate bound is 2^(1/3); a quartic V found by
    # SOS (epsilon searched on a grid) comes within 1 %
    path = _spec(tmp_path, "cubic4", "plant: {states: {x: 0}, inputs: [u], outputs: {y: x},"
                 " dynamics: {x: \"-x**3 + u\"}}\ncontroller: {map: \"0\"}\n"
                 "disturbances: {u1: {bound: 2.0}}\n"
                 "checks: {lyapunov: {degree: 4, certificates: [ultimate_bound]}}\n")
    code, data = _certify(run_cli, path)
    result = _result(data, "ultimate_bound")
    assert code == 0 and result["verdict"] == "proved"
    exact_bound = 2 ** (1 / 3)
    assert exact_bound <= result["evidence"]["bounds"]["sup_abs_y"] <= exact_bound * 1.01


def test_quartic_v_without_the_exact_re_verification_is_not_proved(run_cli, tmp_path,
                                                                   monkeypatch):
    import nlverify.certify.polylyap as polylyap

    monkeypatch.setattr(polylyap, "verify", lambda *args: (False, "tampered", {}))
    path = _spec(tmp_path, "cubic4", "plant: {states: {x: 0}, inputs: [u], outputs: {y: x},"
                 " dynamics: {x: \"-x**3 + u\"}}\ncontroller: {map: \"0\"}\n"
                 "disturbances: {u1: {bound: 2.0}}\n"
                 "checks: {lyapunov: {degree: 4, certificates: [ultimate_bound]}}\n")
    code, data = _certify(run_cli, path)
    result = _result(data, "ultimate_bound")
    assert result["verdict"] == "inconclusive" and "tampered" in result["summary"]


def test_odd_degree_is_one_located_line(run_cli, tmp_path):
    path = _spec(tmp_path, "odd", "plant: {states: {x: 0}, inputs: [u], outputs: {y: x},"
                 " dynamics: {x: \"-x + u\"}}\ncontroller: {map: \"0\"}\n"
                 "checks: {lyapunov: {degree: 3}}\n")
    code, out, err = run_cli("certify", str(path), "--no-store")
    assert code == 2 and "checks.lyapunov.degree" in err and "even" in err
    assert len(err.strip().splitlines()) == 1


def test_a_solver_panic_is_a_solver_error_not_a_crash() -> None:
    """Clarabel reports an internal failure as pyo3's PanicException, a BaseException."""
    from nlverify.certify.solver import solve

    class PanicException(BaseException):  # the name pyo3 gives it
        pass

    class Panicking:
        status = "never set"

        def solve(self, **options: object) -> None:
            raise PanicException("Eigval error: Eigen(1)")

    class Interrupted:
        def solve(self, **options: object) -> None:
            raise KeyboardInterrupt

    assert solve(Panicking()) == "solver_error"
    with pytest.raises(KeyboardInterrupt):
        solve(Interrupted())


def test_a_loop_on_which_clarabel_panics_is_inconclusive(run_cli, tmp_path: Path) -> None:
    # x1' = -2 x1 + 2.75 x2 - x1^3/2, x2' = 1.75 x1 - x2: Clarabel 0.11 panicked in its PSD
    # cone near the level 50 of the ultimate-bound bisection (the CLI printed a traceback
    # and exited 1); the saddle (eigenvalues 3/4, -15/4) has no ultimate bound to prove
    spec = tmp_path / "panic.yaml"
    spec.write_text('nlverify: 1\nname: panic\nplant:\n  states: {x1: 0, x2: 0}\n'
                    '  inputs: [u]\n  outputs: {y: x1}\n'
                    '  dynamics: {x1: "(-2.0)*x1 + (2.75)*x2 + (-0.5)*x1**3 + u", '
                    'x2: "(1.75)*x1 + (-1.0)*x2"}\ncontroller: {map: "0"}\n'
                    'checks: {lyapunov: {certificates: [ultimate_bound]}}\n')
    code, out, err = run_cli("check", str(spec), "--no-store", "--json")
    assert code == 3, err
    assert "Traceback" not in err
    (result,) = json.loads(out)["checks"]
    assert result["target"] == "ultimate_bound" and result["verdict"] == "inconclusive"
