"""The linearization certificate of sampled loops, and certificates listed as not sought.

Independent truths: the one-step map of the Appendix C loop integrated by scipy solve_ivp
(rtol 1e-12) with u held, the controller's RK4 step written out here, differentiated by
central differences; closed-form discrete poles (x' = x + u, u = −k y: z = e^T − k(e^T − 1));
python-control's c2d of plant (zoh) and controller (tustin) in feedback.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

SPECS = Path(__file__).resolve().parent.parent / "specs"
APPENDIX_C = SPECS / "appendixC-discrete-model-follower.yaml"


def _check(run_cli, path: Path, *args: str) -> tuple[int, dict]:
    code, out, err = run_cli("check", str(path), "--only", "lyapunov", "--json", *args)
    assert code in (0, 1, 3), err
    return code, json.loads(out)


def _target(data: dict, target: str) -> dict:
    return next(c for c in data["checks"] if c["target"] == target)


def _spec(tmp_path: Path, name: str, body: str) -> Path:
    path = tmp_path / f"{name}.yaml"
    path.write_text(f"nlverify: 1\nname: {name}\n{body}")
    return path


def _one_step_jacobian(system, z0: np.ndarray, rate: float, h: float = 1e-6) -> np.ndarray:
    """Central differences of the sampled loop's one-step map, built here from the spec's
    expressions: ŷ = measured(x_p), u = output(x_c, ŷ), x_c by one classic RK4 step with ŷ
    held, x_p by solve_ivp over one period with u held."""
    period = 1.0 / rate
    xp, xc = system.plant.states, system.controller.states
    r = sp.Symbol("r", real=True)
    f = sp.lambdify([xp, system.u], list(system.plant.dynamics))
    meas = sp.lambdify([xp], list(system.measured))
    g = sp.lambdify([xc, system.yhat], [e.subs(r, system.reference)
                                        for e in system.controller.dynamics])
    out = sp.lambdify([xc, system.yhat], [e.subs(r, system.reference)
                                          for e in system.controller.outputs])
    n_p = len(xp)

    def step(z: np.ndarray) -> np.ndarray:
        p, c = z[:n_p], z[n_p:]
        y = np.array(meas(p), dtype=float)
        u = np.array(out(c, y), dtype=float)
        k1 = np.array(g(c, y), dtype=float)
        k2 = np.array(g(c + period / 2 * k1, y), dtype=float)
        k3 = np.array(g(c + period / 2 * k2, y), dtype=float)
        k4 = np.array(g(c + period * k3, y), dtype=float)
        c_next = c + period / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        sol = solve_ivp(lambda t, x: np.array(f(x, u), dtype=float), (0, period), p,
                        rtol=1e-12, atol=1e-14, method="DOP853")
        return np.concatenate([sol.y[:, -1], c_next])

    n = len(z0)
    J = np.zeros((n, n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = h
        J[:, j] = (step(z0 + e) - step(z0 - e)) / (2 * h)
    return J


@pytest.fixture(scope="module")
def appendix_c():
    """The enclosure of the Appendix C loop's Jacobian and its central differences."""
    from nlverify.certify.loop import certification_loop
    from nlverify.certify.sampled import sampled_jacobian
    from nlverify.model.build import build_system
    from nlverify.spec.load import load_spec_file

    system = build_system(load_spec_file(str(APPENDIX_C)))
    cert_loop = certification_loop(system)
    z0 = np.array([float(c) for c in cert_loop.center])
    return sampled_jacobian(system, cert_loop), _one_step_jacobian(system, z0, 400.0)


def test_appendix_c_jacobian_matches_finite_differences_of_the_integrated_map(appendix_c):
    jac, fd = appendix_c
    assert jac.mid is not None and jac.radius is not None and jac.exact_fixed_point
    # central differences at h = 1e-6: truncation ~h², rounding ~1e-16/h
    np.testing.assert_allclose(jac.mid, fd, atol=1e-8)
    assert max(float(v) for row in jac.radius for v in row) < 1e-15


def test_appendix_c_400_hz_gets_a_sampled_linearization_certificate(run_cli, appendix_c):
    code, data = _check(run_cli, APPENDIX_C, "--no-store")
    lin = _target(data, "linearization")
    assert lin["verdict"] == "proved", lin["summary"]
    assert "400 Hz" in lin["summary"] and "rk4" in lin["summary"]
    # the spectral radius of the differenced map (a double eigenvalue, so its error is
    # about the square root of the differences' 1e-10)
    rho = lin["metrics"]["spectral_radius"]
    assert rho == pytest.approx(float(np.max(np.abs(np.linalg.eigvals(appendix_c[1])))),
                                abs=1e-7)
    # near the continuous loop's e^{-0.0929143 T} (spectral abscissa of
    # appendixA-model-follower), shifted O(T) by the hold
    assert rho == pytest.approx(math.exp(-0.0929143 / 400), abs=1e-6)
    # the certified contraction lies between the spectral radius and 1, within the
    # bisection's 1e-3 of (1 - rho²)
    certified = lin["metrics"]["rho"]
    assert rho <= certified < 1
    assert certified**2 - rho**2 <= 2e-3 * (1 - rho**2)
    assert code == 0 and data["verdict"] == "passed"


def test_fast_enough_static_loop_is_proved_with_the_closed_form_pole(run_cli, tmp_path):
    # x' = x + u, u = -2y at 100 Hz: z = e^T - 2(e^T - 1) = 2 - e^0.01
    path = _spec(tmp_path, "sampled", "plant: {states: {x: 0}, inputs: [u], outputs: {y: x},"
                 " dynamics: {x: \"x + u\"}}\n"
                 "controller: {map: \"-2*y\", sampling: {rate_hz: 100, method: euler}}\n"
                 "checks: [lyapunov]\n")
    code, data = _check(run_cli, path, "--no-store")
    lin = _target(data, "linearization")
    assert lin["verdict"] == "proved" and "globally" in lin["summary"]
    assert lin["metrics"]["spectral_radius"] == pytest.approx(2 - math.exp(0.01), rel=1e-12)
    assert lin["metrics"]["rho"] == pytest.approx(2 - math.exp(0.01), rel=1e-9)
    # the continuous certificates are listed as not sought, and do not count
    bound = _target(data, "ultimate_bound")
    assert bound["counts"] is False and "sampled" in bound["summary"]
    assert code == 0 and data["design_verdict"] == "proved"


def test_too_slow_static_loop_is_falsified_by_its_unstable_pole(run_cli, tmp_path):
    # x' = x + u, u = -3y: stable in continuous time (pole -2); at 1 Hz the discrete pole
    # is 3 - 2e = -2.44, outside the unit circle
    path = _spec(tmp_path, "slow", "plant: {states: {x: 0}, inputs: [u], outputs: {y: x},"
                 " dynamics: {x: \"x + u\"}}\n"
                 "controller: {map: \"-3*y\", sampling: {rate_hz: 1, method: rk4}}\n"
                 "checks: [lyapunov]\n")
    code, data = _check(run_cli, path, "--no-store")
    lin = _target(data, "linearization")
    assert lin["verdict"] == "falsified", lin["summary"]
    assert lin["metrics"]["spectral_radius"] == pytest.approx(2 * math.e - 3, rel=1e-12)
    assert code == 1


@pytest.mark.parametrize(("rate", "stable"), [(20.0, True), (2.0, False)])
def test_pd_loop_with_tustin_agrees_with_python_control(run_cli, tmp_path, rate, stable):
    import control

    # double integrator under a filtered PD, 10 (s + 1)/(0.05 s + 1), sampled by tustin
    num, den = [10.0, 10.0], [0.05, 1.0]
    path = _spec(tmp_path, "pd", "plant: {states: {x1: 0, x2: 0}, inputs: [u], "
                 "outputs: {y: x1}, dynamics: {x1: \"x2\", x2: \"u\"}}\n"
                 f"controller: {{tf: {{num: {num}, den: {den}}}, "
                 f"sampling: {{rate_hz: {rate}, method: tustin}}}}\n"
                 "reference: {step: 0}\nchecks: [lyapunov]\n")
    plant = control.ss([[0, 1], [0, 0]], [[0], [1]], [[1, 0]], [[0]])
    period = 1 / rate
    loop = control.feedback(control.c2d(plant, period, "zoh")
                            * control.c2d(control.tf(num, den), period, "tustin"), 1)
    truth = float(np.max(np.abs(control.poles(loop))))
    assert (truth < 1) == stable
    code, data = _check(run_cli, path, "--no-store")
    lin = _target(data, "linearization")
    assert lin["metrics"]["spectral_radius"] == pytest.approx(truth, rel=1e-9)
    assert lin["verdict"] == ("proved" if stable else "falsified"), lin["summary"]


def _example15(run_cli) -> dict:
    code, out, err = run_cli("check", str(SPECS / "example15.yaml"), "--only", "lyapunov",
                             "--json")
    assert code in (0, 1, 3), err
    return json.loads(out)


def test_default_certificates_that_do_not_apply_are_listed_as_not_sought(run_cli):
    # Example 15 has tanh in the loop: the SOS ultimate bound does not apply; listed with
    # the reason, stored, and without weight in any verdict
    data = _example15(run_cli)
    bound = _target(data, "ultimate_bound")
    assert bound["counts"] is False and "not sought" in bound["summary"]
    assert "tanh" in bound["summary"]
    counted = [c["verdict"] for c in data["checks"] if c.get("counts", True)]
    expected = ("falsified" if "falsified" in counted else
                "inconclusive" if "inconclusive" in counted else "passed")
    assert data["verdict"] == expected
    shown = run_cli("results", "show", data["run_id"])[1]
    assert "ultimate_bound" in shown and "not sought" in shown.replace("\n", " ")


def test_the_html_report_shows_not_sought_instead_of_a_verdict(run_cli, tmp_path):
    page = tmp_path / "report.html"
    code, out, err = run_cli("report", _example15(run_cli)["run_id"], "-o", str(page))
    assert code == 0, err
    assert "not sought</td>" in page.read_text()


def test_explicitly_asked_certificate_that_does_not_apply_stays_inconclusive(run_cli,
                                                                             tmp_path):
    path = _spec(tmp_path, "asked", "plant: {states: {x: 0}, inputs: [u], outputs: {y: x},"
                 " dynamics: {x: \"x + u\"}}\n"
                 "controller: {map: \"-2*y\", sampling: {rate_hz: 100, method: euler}}\n"
                 "checks: {lyapunov: {certificates: [linearization, ultimate_bound]}}\n")
    code, data = _check(run_cli, path, "--no-store")
    bound = _target(data, "ultimate_bound")
    assert bound["verdict"] == "inconclusive" and "counts" not in bound
    assert "not applicable" in bound["summary"] and code == 3
