"""The ``adaptive`` controller form and the montecarlo check's adaptive metrics.

Truths: the closed form of the scalar MRAC loop x' = θx + u, u = −kx − xψ̂,
ψ̂' = γ x e (e = x from x(0) = x0, r = 0), a Riccati equation in e_ψ = θ − ψ̂; for the
gradient laws and the report's loops, scipy ``solve_ivp`` of the same equations written
here (their own realizations: scipy.signal.tf2ss).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.signal import tf2ss

THETA, K, X0 = 1.0, 2.0, 1.0

SCALAR = """\
nlverify: 1
name: scalar-adaptive
parameters: {{gamma: {gamma}}}
plant:
  states: {{x: {x0}}}
  inputs: [u]
  outputs: {{y: x}}
  parameters: {{theta: {theta}}}
  dynamics: {{x: "theta*x + u"}}
controller:
  adaptive:
    C: {{gain: {k}}}
    psi:
      p: {{truth: {truth}, regressor: x, initial: {initial}}}
    law: {law}
reference: {{step: 0}}
checks:
  montecarlo: {{samples: 1, families: [zero], adversarial: false, horizon: {horizon},
               extend: 2{extra}}}
  lyapunov:
  incremental:
"""


def scalar_spec(tmp_path: Path, *, law: str = "", gamma: float = 5.0, initial: float = 0.0,
                horizon: float = 3.0, extra: str = "", truth: str = "theta") -> str:
    law = law or "{kind: augmented_error, gamma: gamma, h1: {tf: {num: [1], den: [1, 2]}}}"
    path = tmp_path / "scalar.yaml"
    path.write_text(SCALAR.format(gamma=gamma, x0=X0, theta=THETA, k=K, truth=truth,
                                  initial=initial, law=law, horizon=horizon, extra=extra))
    return str(path)


def checked(run_cli: Callable[..., tuple[int, str, str]], *args: str
            ) -> tuple[int, dict[str, dict]]:
    code, out, err = run_cli("check", *args, "--json", "--no-store")
    data = json.loads(out)
    return code, {r["target"]: r for r in data["checks"]} | {
        f"skipped:{s['check']}": s for s in data["skipped"]}


def test_closed_form_mrac(run_cli, tmp_path):
    # e_ψ' = −γ x², x' = (e_ψ − k) x  =>  e_ψ' = (e_ψ − k)² − a², a² = (k − e0)² + γ x0²:
    # e_ψ = k − a tanh(a t + φ0), x² = a² sech²(a t + φ0) / γ, φ0 = atanh((k − e0)/a).
    gamma, T = 5.0, 3.0
    _, results = checked(run_cli, scalar_spec(tmp_path, gamma=gamma, horizon=T))
    m = results["adaptive"]["metrics"]
    e0 = THETA - 0.0
    a = np.sqrt((K - e0) ** 2 + gamma * X0 ** 2)
    phi0 = np.arctanh((K - e0) / a)

    def one_minus_tanh(z: np.ndarray) -> np.ndarray:  # without cancellation near 1
        return 2.0 / (1.0 + np.exp(2.0 * z))

    e_psi_T = K - a * (1 - one_minus_tanh(a * T + phi0))
    psi_hat = lambda t: THETA - (K - a * np.tanh(a * t + phi0))  # noqa: E731
    x = lambda t: a / np.sqrt(gamma) / np.cosh(a * t + phi0)  # noqa: E731
    t = np.linspace(0.0, T, 300_001)
    np.testing.assert_allclose(m["psi_error"], abs(e_psi_T), rtol=1e-6)
    np.testing.assert_allclose(m["sup_psi_hat"], psi_hat(T), rtol=1e-6)  # ψ̂ increases
    np.testing.assert_allclose(m["peak_error"], X0, rtol=1e-12)  # |x| decreases from x0
    np.testing.assert_allclose(m["peak_u"], np.max(x(t) * (K + psi_hat(t))), rtol=1e-5)
    t1 = 0.9 * T  # the final window [0.9 T, T]
    np.testing.assert_allclose(m["window_error"], x(t1), rtol=1e-5)
    # (1/L) ∫ x² over the window = a (tanh(a T + φ0) − tanh(a t1 + φ0)) / (γ L)
    gram = a * (one_minus_tanh(a * t1 + phi0) - one_minus_tanh(a * T + phi0)) / (gamma * (T - t1))
    np.testing.assert_allclose(m["excitation"], gram, rtol=1e-4)
    # the frozen design ψ̂ = θ: x' = −k x, u = −(k + θ) x
    np.testing.assert_allclose(m["frozen_peak_error"], X0, rtol=1e-12)
    np.testing.assert_allclose(m["frozen_peak_u"], (K + THETA) * X0, rtol=1e-12)
    assert results["adaptive"]["verdict"] == "no_counterexample"
    assert m["persistently_exciting"] == (gram >= 1e-6)
    for check in ("lyapunov", "incremental"):
        assert "not applicable to an adaptive loop" in results[f"skipped:{check}"]["reason"]


def test_projection_holds_the_box(run_cli, tmp_path):
    # unprojected, ψ̂ rises to θ − k + a = 1.449; the box [0, 1.2] stops it at 1.2
    law = ("{kind: augmented_error, gamma: gamma, h1: {tf: {num: [1], den: [1, 2]}}, "
           "projection: {p: [0, 1.2]}}")
    _, results = checked(run_cli, scalar_spec(tmp_path, law=law))
    m = results["adaptive"]["metrics"]
    assert 1.2 <= m["sup_psi_hat"] <= 1.2 + 1e-3  # at most one step's update beyond the face
    np.testing.assert_allclose(m["psi_error"], 0.2, atol=1e-3)


def _gradient_truth(normalized: bool, gamma: float, T: float) -> tuple[float, float]:
    """(|ψ − ψ̂(T)|, sup |x|) of the gradient law on the scalar loop, by solve_ivp."""
    A, B, C, _ = (float(np.atleast_2d(v)[0, 0]) for v in tf2ss([1.0], [1.0, K]))  # H

    def rhs(t: float, z: np.ndarray) -> np.ndarray:
        x, xm, zeta_s, b_s, p = z
        zeta, b = C * zeta_s, C * b_s  # ζ = H x, b = H(x ψ̂)
        eps = (x - xm) - zeta * p + b
        update = gamma * zeta * eps / ((1 + zeta ** 2) if normalized else 1.0)
        u = K * (0 - x) - x * p
        return np.array([THETA * x + u, K * (0 - xm), A * zeta_s + B * x,
                         A * b_s + B * x * p, update])

    sol = solve_ivp(rhs, (0, T), [X0, 0, 0, 0, 0], method="DOP853", rtol=1e-11, atol=1e-13)
    return abs(THETA - sol.y[4, -1]), float(np.max(np.abs(sol.y[0])))


@pytest.mark.parametrize("kind", ["gradient", "normalized_gradient"])
def test_gradient_laws_against_solve_ivp(run_cli, tmp_path, kind):
    gamma, T = 20.0, 3.0
    _, results = checked(run_cli, scalar_spec(tmp_path, law=f"{{kind: {kind}, gamma: gamma}}",
                                              gamma=gamma, horizon=T))
    psi_error, peak = _gradient_truth(kind == "normalized_gradient", gamma, T)
    m = results["adaptive"]["metrics"]
    np.testing.assert_allclose(m["psi_error"], psi_error, rtol=1e-6)
    np.testing.assert_allclose(m["peak_error"], peak, rtol=1e-9)


def test_draws_and_transient_limit(run_cli, tmp_path):
    extra = (", adaptive: {draws: 2, initial: {p: [-1, 3]}, parameters: {theta: [0.5, 1.5]}, "
             "peak_ratio: 1.0001}")
    code, results = checked(run_cli, scalar_spec(tmp_path, extra=extra))
    r = results["adaptive"]
    assert r["metrics"]["draws"] == 2
    # a draw with ψ̂(0) above θ + k makes |x| grow first: a transient beyond the frozen one
    assert r["verdict"] in ("falsified", "no_counterexample")
    assert (r["verdict"] == "falsified") == (r["metrics"]["failures"] > 0)
    if r["verdict"] == "falsified":
        assert "transient: peak |y − r|" in r["summary"]


def test_gamma_sweep_has_an_adaptive_result_per_point(run_cli, tmp_path):
    # γ = 0 freezes ψ̂ at 0: x' = (θ − k) x, u = −k x, so |ψ − ψ̂| = θ, peak |u| = k x0
    extra = ", sweep: {parameter: gamma, values: [5, 0]}"
    _, results = checked(run_cli, scalar_spec(tmp_path, extra=extra))
    frozen = results["adaptive:gamma=0"]["metrics"]
    np.testing.assert_allclose(frozen["psi_error"], THETA, rtol=1e-12)
    np.testing.assert_allclose(frozen["peak_u"], K * X0, rtol=1e-12)
    assert results["adaptive:gamma=5"]["metrics"]["psi_error"] < THETA


BAD = [
    ("truth: theta_x", "'theta_x'"),  # a name nothing declares
    ("truth: gamma", "'gamma' is not a parameter of the plant"),
    ("truth: 2", "names no parameter of the plant"),
]


@pytest.mark.parametrize(("truth", "message"), BAD)
def test_bad_truth(run_cli, tmp_path, truth, message):
    code, out, err = run_cli("check", scalar_spec(tmp_path, truth=truth.split(": ")[1]),
                             "--no-store")
    assert code == 2
    assert message in err and "controller.adaptive.psi.p.truth" in err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize(("law", "where", "message"), [
    ("{kind: gradient, gamma: -1}", "law.gamma", "must be >= 0"),
    ("{kind: augmented_error, gamma: gamma, h1: {tf: {num: [1], den: [1, 1, 1]}}}",
     "law.h1", "strictly positive real"),
    ("{kind: gradient, gamma: gamma, projection: {q: [0, 1]}}", "law.projection.q",
     "'q' is not an entry of psi"),
    ("{kind: gradient, gamma: gamma, h1: {gain: 1}}", "law", "belong to the augmented_error"),
])
def test_bad_law(run_cli, tmp_path, law, where, message):
    code, _, err = run_cli("check", scalar_spec(tmp_path, law=law), "--no-store")
    assert code == 2 and message in err and where in err
    assert len(err.strip().splitlines()) == 1


def test_regressor_that_is_not_the_plant(run_cli, tmp_path):
    path = scalar_spec(tmp_path)
    Path(path).write_text(Path(path).read_text().replace("regressor: x,", "regressor: x**2,"))
    code, _, err = run_cli("check", path, "--no-store")
    assert code == 2 and "is not the plant's y^(n) − u" in err
    assert "controller.adaptive.psi" in err


@pytest.mark.parametrize(("extra", "message"), [
    (", adaptive: {draws: 2, initial: {q: [0, 1]}}", "'q' is not an entry of psi"),
    (", adaptive: {draws: 2, parameters: {beta: [0, 1]}}", "no parameter 'beta'"),
    (", adaptive: {initial: {p: [0, 1]}}", "set draws as well"),
])
def test_bad_adaptive_options(run_cli, tmp_path, extra, message):
    code, _, err = run_cli("check", scalar_spec(tmp_path, extra=extra), "--no-store")
    assert code == 2 and message in err
    assert len(err.strip().splitlines()) == 1


# ---------------------------------------------------------------- the report's two runs

CN, CD = [70.2223, 40.0553, 10.0], [1.0, 9.5219, 35.3333, 66.6297]  # C(s), App. A §3.2


def _ss(num: list[float], den: list[float]) -> tuple[np.ndarray, ...]:
    A, B, C, D = tf2ss(num, den)
    return np.atleast_2d(A), B.reshape(-1), C.reshape(-1), np.atleast_2d(D)[0, 0]


def _report_loop(f: Callable, df: Callable, d2f: Callable, theta: float, gamma: float,
                 r: float) -> Callable[[float, np.ndarray], np.ndarray]:
    """x1' = x2 + θ f(x1), x2' = x3, x3' = u = C(r − y) − W ψ̂ with ψ = (θ, θ², θ³); the
    ideal loop 1/s³ under C gives y_m; H = d_C / (s³ d_C + n_C); h1 = 1/(s+1),
    h2 = H/h1; η = (y − y_m) − h1(ζᵀψ̂) + H(W ψ̂), ζ = h2 W; ψ̂' = γ ζ η."""
    delta = np.polyadd(np.polymul([1, 0, 0, 0], CD), CN)
    Cs, h2, h1, H = (_ss(CN, CD), _ss(np.polymul(CD, [1, 1]), delta), _ss([1.0], [1, 1]),
                     _ss(CD, delta))
    n2 = h2[0].shape[0]

    def rhs(t: float, z: np.ndarray) -> np.ndarray:
        x, xc, xim, xcm = z[:3], z[3:6], z[6:9], z[9:12]
        xz, xa, xb, p = z[12:12 + 3 * n2].reshape(3, n2), z[12 + 3 * n2:13 + 3 * n2], \
            z[13 + 3 * n2:19 + 3 * n2], z[-3:]
        x1, x2, x3 = x
        W = np.array([x2**2 * d2f(x1) + x3 * df(x1), 2 * x2 * f(x1) * d2f(x1) + x2 * df(x1)**2,
                      f(x1) * df(x1)**2 + f(x1)**2 * d2f(x1)])
        A, B, C, D = Cs
        v, vm = C @ xc + D * (r - x1), C @ xcm + D * (r - xim[0])
        A2, B2, C2, D2 = h2
        zeta = np.array([C2 @ xz[i] + D2 * W[i] for i in range(3)])
        A1, B1, C1, D1 = h1
        AH, BH, CH, DH = H
        eta = (x1 - xim[0]) - (C1 @ xa + D1 * (zeta @ p)) + (CH @ xb + DH * (W @ p))
        return np.concatenate([
            [x2 + theta * f(x1), x3, v - W @ p], A @ xc + B * (r - x1),
            [xim[1], xim[2], vm], A @ xcm + B * (r - xim[0]),
            *(A2 @ xz[i] + B2 * W[i] for i in range(3)), A1 @ xa + B1 * (zeta @ p),
            AH @ xb + BH * (W @ p), gamma * zeta * eta])

    return rhs


REPORT_RUNS = {  # spec: (f, f', f'', θ, γ, r)
    "appendixA-adaptive-rational": (
        lambda s: -s**2 / (0.05 * s**2 + 1), lambda s: -2 * s / (0.05 * s**2 + 1)**2,
        lambda s: (0.3 * s**2 - 2) / (0.05 * s**2 + 1)**3, 1.0, 10.0, 1.0),
    "appendixA-adaptive-tanh": (
        lambda s: -np.tanh(4 * s), lambda s: -4 * (1 - np.tanh(4 * s)**2),
        lambda s: 32 * np.tanh(4 * s) * (1 - np.tanh(4 * s)**2), -1.0, 1.0, 0.1),
}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(REPORT_RUNS))
def test_report_runs_against_solve_ivp(name):
    from tests.conftest import SPECS, catalog_check

    f, df, d2f, theta, gamma, r = REPORT_RUNS[name]
    T, dt = 10.0, 2.5e-4  # the spec's horizon and step: the engine takes its peaks there
    rhs = _report_loop(f, df, d2f, theta, gamma, r)
    n = 12 + 3 * 6 + 1 + 6 + 3  # plant, C, ideal loop, ζ (h2 of order 6), h1, H, ψ̂
    # DOP853: LSODA at this tolerance takes 1e5 steps on the rational run (30 s CPU), the
    # explicit 8th-order method 7e3 (10 s); the two agree to 2e-11 relative on every metric
    sol = solve_ivp(rhs, (0, T), np.zeros(n), method="DOP853", rtol=1e-10, atol=1e-12,
                    dense_output=True)
    t = np.arange(0.0, T + dt / 2, dt)
    Z = sol.sol(t)
    y, p = Z[0], Z[-3:]
    x1, x2, x3 = Z[:3]
    W = np.array([x2**2 * d2f(x1) + x3 * df(x1), 2 * x2 * f(x1) * d2f(x1) + x2 * df(x1)**2,
                  f(x1) * df(x1)**2 + f(x1)**2 * d2f(x1)])
    A, B, C, D = _ss(CN, CD)
    u = (C @ Z[3:6]).reshape(-1) + D * (r - x1) - np.sum(W * p, axis=0)
    window = t >= 0.9 * T - 1e-12
    # the session's one run of the spec as written (test_catalog_golden compares it too)
    results = {r["target"]: r for r in catalog_check(SPECS / f"{name}.yaml")["results"]}
    m = results["adaptive"]["metrics"]
    truth = np.array([theta, theta**2, theta**3])
    np.testing.assert_allclose(m["peak_error"], np.max(np.abs(y - r)), rtol=1e-5)
    np.testing.assert_allclose(m["window_error"], np.max(np.abs(y - r)[window]), rtol=1e-5)
    # ψ̂ is the update's small difference of large filtered signals: RK4 at the spec's step
    # leaves it 3e-5 off (1e-7 at step 1e-4, where these pass at 1e-5 too), and u = v − W ψ̂
    np.testing.assert_allclose(m["peak_u"], np.max(np.abs(u)), rtol=2e-4)
    np.testing.assert_allclose(m["psi_error"], np.max(np.abs(p[:, -1] - truth)), rtol=2e-4)
    np.testing.assert_allclose(m["sup_psi_hat"], np.max(np.abs(p)), rtol=2e-4)
    # the frozen design is the linear loop y = T r: |y − r| peaks at t = 0 (y(0) = 0)
    np.testing.assert_allclose(m["frozen_peak_error"], abs(r), rtol=1e-12)
