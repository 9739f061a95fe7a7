"""The identifier block (Fourier coefficients of a measured periodic signal, as controller
states) and the Appendix C testbed that uses it, through the CLI.

Truths: the gradient law on one harmonic in closed form (a rotating frame turns
c̃' = −γ φφᵀ c̃ into an LTI system, so c̃(t) is a matrix exponential and the rate is γ/2);
recursive least squares as the regularized least-squares fit (P(t)⁻¹ = P(0)⁻¹ + ∫φφᵀ,
integrated by quadrature); the testbed's continuous loop and its 400 Hz sampled loop
written again here in matrix form (y''' of the model derived by hand, as the report
writes it) and integrated by scipy solve_ivp.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
import scipy.signal
import yaml

from tests.conftest import SPECS

SIGNAL = "0.3*cos(2*pi*2*t) - 0.2*sin(2*pi*2*t)"  # a1 = 0.3, b1 = -0.2 at f0 = 2 Hz


def _identifier_spec(identifier: str, sampling: str = "") -> str:
    return ("nlverify: 1\nname: identifier\n"
            "plant:\n  states: {x: 0}\n  inputs: [u]\n  outputs: {y: x}\n"
            "  dynamics: {x: \"-x + u\"}\n"
            "controller:\n  ode:\n    output: \"0\"\n"
            f"    identifiers:\n      w_hat: {identifier}\n{sampling}")


def _final_state(run_cli, tmp_path: Path, text: str, horizon: float, *extra: str
                 ) -> dict[str, float]:
    path = tmp_path / "spec.yaml"
    path.write_text(text)
    code, out, err = run_cli("simulate", str(path), "--json", "--horizon", str(horizon),
                             "--engine", "reference", *extra)
    assert code == 0, err
    return json.loads(out)["trajectories"][0]["final_state"]


def test_gradient_identifier_matches_its_closed_form(run_cli, tmp_path: Path) -> None:
    gamma, omega, horizon = 4.0, 2 * math.pi * 2.0, 1.3
    final = _final_state(run_cli, tmp_path, _identifier_spec(
        f"{{signal: \"{SIGNAL}\", fundamental_hz: 2, harmonics: 1, gain: {gamma}}}"), horizon)
    # c̃ = R(ωt) z: z' = M z with M = [[-γ, ω], [-ω, 0]], z(0) = c̃(0) = -c*
    truth = np.array([0.3, -0.2])
    M = np.array([[-gamma, omega], [-omega, 0.0]])
    angle = omega * horizon
    R = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    error = R @ scipy.linalg.expm(M * horizon) @ (-truth)
    got = np.array([final["w_hat_a1"], final["w_hat_b1"]])
    np.testing.assert_allclose(got, truth + error, rtol=0, atol=1e-8)
    # the convergence rate is Re λ(M) = −γ/2 (γ < 2ω): the error shrinks as e^{−γt/2}
    assert max(np.linalg.eigvals(M).real) == pytest.approx(-gamma / 2, rel=1e-12)
    assert 0.05 < np.linalg.norm(got - truth) / np.linalg.norm(truth) < 0.2


def test_rls_identifier_is_the_regularized_least_squares_fit(run_cli, tmp_path: Path) -> None:
    p0, horizon, f0 = 5.0, 0.8, 2.0
    signal = "0.5 + " + SIGNAL + " + 0.1*cos(2*pi*4*t)"
    final = _final_state(run_cli, tmp_path, _identifier_spec(
        f"{{signal: \"{signal}\", fundamental_hz: {f0}, harmonics: 2, method: rls, "
        f"gain: {p0}, dc: true}}"), horizon)
    w = 2 * math.pi * f0

    def phi(t: float) -> np.ndarray:
        return np.array([1.0, math.cos(w * t), math.sin(w * t), math.cos(2 * w * t),
                         math.sin(2 * w * t)])

    truth = np.array([0.5, 0.3, -0.2, 0.1, 0.0])
    info = np.eye(5) / p0 + scipy.integrate.quad_vec(lambda t: np.outer(phi(t), phi(t)),
                                                     0, horizon, epsabs=1e-13)[0]
    P = np.linalg.inv(info)
    fit = truth - P @ truth / p0  # c = P ∫φ s = c* − P P(0)⁻¹ c*
    names = ["c0", "a1", "b1", "a2", "b2"]
    got = np.array([final[f"w_hat_{n}"] for n in names])
    np.testing.assert_allclose(got, fit, atol=1e-8)
    np.testing.assert_allclose(final["w_hat_P1_1"], P[0, 0], rtol=1e-7)
    np.testing.assert_allclose(final["w_hat_P2_4"], P[1, 3], atol=1e-9)


def test_harmonics_at_the_nyquist_limit_are_refused(run_cli, tmp_path: Path) -> None:
    path = tmp_path / "spec.yaml"
    path.write_text(_identifier_spec(
        "{signal: y, fundamental_hz: 4, harmonics: 3, gain: 1}",
        "  sampling: {rate_hz: 24, method: rk4}\n"))
    code, out, err = run_cli("check", str(path))
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert f"{path}:" in lines[0] and "harmonics" in lines[0]
    assert "12 Hz, not below the Nyquist frequency 12 Hz" in lines[0]
    assert "Traceback" not in err


# ------------------------------------------------------------- the Appendix C testbed

def _testbed() -> dict:
    return yaml.safe_load((SPECS / "appendixC-testbed.yaml").read_text())


def _matrices(p: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, b_u, b_w, c_y) of x = (thm, wm, thw, ww, q1, v1, q2, v2, q3, v3), from the
    wheel-beam mass matrix [[J, sᵀ], [s, I]] of clamped modes."""
    s = np.array([p["s1"], p["s2"], p["s3"]])
    W = 2 * np.pi * np.array([p["F1"], p["F2"], p["F3"]])
    z = np.array([p["z1"], p["z2"], p["z3"]])
    mass = np.eye(4)
    mass[0, 0], mass[0, 1:], mass[1:, 0] = p["J"], s, s
    n = 10
    force = np.zeros((4, n))  # wheel torque and modal forces as rows of x
    force[0, [0, 1, 2, 3]] = [p["kc"], p["cc"], -p["kc"], -p["cc"]]
    for i in range(3):
        force[1 + i, 4 + 2 * i] = -W[i] ** 2
        force[1 + i, 5 + 2 * i] = -2 * z[i] * W[i]
    accel = np.linalg.solve(mass, force)
    inject = np.linalg.solve(mass, np.array([1.0, 0, 0, 0]))
    A, bu, bw = np.zeros((n, n)), np.zeros(n), np.zeros(n)
    A[0, 1] = A[2, 3] = 1.0
    A[1, [0, 1, 2, 3]] = np.array([-p["kc"], -p["cc"], p["kc"], p["cc"]]) / p["Jm"]
    bu[1] = 1 / p["Jm"]
    for row, k in zip((3, 5, 7, 9), range(4), strict=True):
        A[row] = accel[k]
        bw[row] = inject[k]
    for i in range(3):
        A[4 + 2 * i, 5 + 2 * i] = 1.0
    c = np.zeros(n)
    c[2] = 1.0
    return A, bu, bw, c


def test_the_testbed_model_has_the_reports_structure() -> None:
    A, bu, bw, c = _matrices(_testbed()["plant"]["parameters"])
    # relative degree 3 from u, 2 from w
    assert c @ bu == 0 and c @ A @ bu == 0 and c @ A @ A @ bu > 0
    assert c @ bw == 0 and c @ A @ bw > 0
    # the invariant zeros: finite generalized eigenvalues of the Rosenbrock pencil
    rosenbrock = np.block([[A, bu[:, None]], [c[None, :], np.zeros((1, 1))]])
    zeros = scipy.linalg.eigvals(rosenbrock, scipy.linalg.block_diag(np.eye(10), 0.0))
    zeros = zeros[np.isfinite(zeros)]
    assert len(zeros) == 7 and np.all(zeros.real < 0)  # minimum phase
    slow = min(zeros, key=abs)
    assert abs(slow) / (2 * np.pi) == pytest.approx(3.25, rel=1e-6)
    assert -slow.real / abs(slow) == pytest.approx(0.02, rel=1e-6)  # lightly damped
    poles = np.linalg.eigvals(A)
    flexible = sorted(abs(q) / (2 * np.pi) for q in poles if q.imag > 1e-3)
    assert flexible[0] == pytest.approx(4.74, abs=0.01)


class _Loop:
    """The testbed's closed loop written in matrix form: plant x, C's states (scipy's
    realization), the model xm, the identifier's c; y_m⁽³⁾ = v_m by the report's formula
    β2 u = v − cA³x − β3 d − β1 ḋ, d = ŵ − θ̂ f̂(ẏ)."""

    def __init__(self, spec: dict, follower: float = 1.0) -> None:
        p = spec["plant"]["parameters"]
        self.A, self.bu, self.bw, self.c = _matrices(p)
        self.theta, self.theta_hat = p["theta"], spec["parameters"]["theta_hat"]
        self.r, self.gain, self.follower = -0.003, 10.0, follower
        tf = spec["controller"]["model_follower"]["C"]["tf"]
        Ac, Bc, Cc, Dc = scipy.signal.tf2ss(tf["num"], tf["den"])
        self.Ac, self.Bc, self.Cc, self.Dc = Ac, Bc[:, 0], Cc[0], float(Dc[0, 0])
        self.omega, self.k = 2 * np.pi * 4.0, np.arange(1, 8)

    def plant(self, t: float, x: np.ndarray, u: float, w: float) -> np.ndarray:
        friction = self.theta * np.clip(40 * (self.c @ self.A @ x), -1, 1)
        return self.A @ x + self.bu * u + self.bw * (w - friction)

    def _generator(self, t: float, zc: np.ndarray) -> tuple[float, np.ndarray]:
        A, c, bw, bu = self.A, self.c, self.bw, self.bu
        xc, xm, coef = zc[:2], zc[2:12], zc[12:]
        wt = self.k * self.omega * t
        phi = np.ravel(np.column_stack([np.cos(wt), np.sin(wt)]))
        dphi = np.ravel(np.column_stack([-self.k * self.omega * np.sin(wt),
                                         self.k * self.omega * np.cos(wt)]))
        vel = c @ A @ xm
        d = phi @ coef - self.theta_hat * np.tanh(40 * vel)
        beta1 = c @ A @ bw
        ddot = dphi @ coef - self.theta_hat * 40 / np.cosh(40 * vel) ** 2 * (
            c @ A @ A @ xm + beta1 * d)
        v = self.Cc @ xc + self.Dc * (self.r - c @ xm)
        u_m = (v - c @ A @ A @ A @ xm - (c @ A @ A @ bw) * d - beta1 * ddot) / (c @ A @ A @ bu)
        return u_m, phi

    def controller(self, t: float, zc: np.ndarray, w: float) -> np.ndarray:
        """The controller's states' derivative, the measured w given."""
        xm, coef = zc[2:12], zc[12:]
        u_m, phi = self._generator(t, zc)
        dxc = self.Ac @ zc[:2] + self.Bc * (self.r - self.c @ xm)
        dxm = self.A @ xm + self.bu * u_m + self.bw * (
            phi @ coef - self.theta_hat * np.tanh(40 * (self.c @ self.A @ xm)))
        return np.concatenate([dxc, dxm, 10.0 * phi * (w - phi @ coef)])

    def output(self, t: float, zc: np.ndarray, y: float) -> float:
        u_m, _ = self._generator(t, zc)
        s = self.follower
        return float(s * u_m + self.gain * (s * (self.c @ zc[2:12]) + (1 - s) * self.r - y))


def _periodic_run(run_cli, spec: str, horizon: float) -> tuple[dict, callable]:
    code, out, err = run_cli(
        "simulate", str(SPECS / spec), "--json", "--horizon", str(horizon), "--engine",
        "reference", "--disturbance", "periodic:fmin=4,fmax=4,harmonics=10", "-n", "1")
    assert code == 0, err
    trajectory = json.loads(out)["trajectories"][0]
    params = {k: np.asarray(v, dtype=float) for k, v in
              trajectory["disturbance"]["params"].items()}
    column = json.loads(out)["disturbance_channels"].index("w")

    def w_of_t(t: float) -> float:
        total = params.get("offset", np.zeros((1, column + 1))).reshape(-1)[column]
        amp = params["amplitude"].reshape(-1, params["amplitude"].shape[-1])[:, column]
        freq = params["frequency"].reshape(amp.shape[0], -1)[:, column]
        phase = params["phase"].reshape(amp.shape[0], -1)[:, column]
        return float(total + np.sum(amp * np.sin(2 * np.pi * freq * t + phase)))

    return trajectory, w_of_t


PHYSICAL = ["thm", "wm", "thw", "ww", "q1", "v1", "q2", "v2", "q3", "v3"]
COEFFICIENTS = [f"w_hat_{ab}{k}" for k in range(1, 8) for ab in "ab"]


def _compare(final: dict[str, float], x: np.ndarray, zc: np.ndarray, sup: np.ndarray,
             rtol: float) -> None:
    names = [*PHYSICAL, *[f"xm{i}" for i in range(1, 11)], *COEFFICIENTS]
    got = np.array([final[n] for n in names])
    want = np.concatenate([x, zc[2:]])
    np.testing.assert_array_less(np.abs(got - want), rtol * sup + 1e-15)


def test_the_continuous_testbed_matches_solve_ivp(run_cli) -> None:
    horizon = 0.2
    trajectory, w_of_t = _periodic_run(run_cli, "appendixC-testbed.yaml", horizon)
    loop = _Loop(_testbed())

    def rhs(t: float, z: np.ndarray) -> np.ndarray:
        x, zc, w = z[:10], z[10:], w_of_t(t)
        u = loop.output(t, zc, loop.c @ x)
        return np.concatenate([loop.plant(t, x, u, w), loop.controller(t, zc, w)])

    sol = scipy.integrate.solve_ivp(rhs, (0, horizon), np.zeros(36), method="DOP853",
                                    rtol=1e-10, atol=1e-14)
    sup = np.max(np.abs(sol.y), axis=1)
    _compare(trajectory["final_state"], sol.y[:10, -1], sol.y[10:, -1],
             np.concatenate([sup[:10], sup[12:]]), 1e-6)


def test_the_400_hz_testbed_matches_a_hand_sampled_loop(run_cli) -> None:
    horizon, h = 0.15, 1 / 400
    trajectory, w_of_t = _periodic_run(run_cli, "appendixC-testbed-400hz.yaml", horizon)
    loop = _Loop(_testbed())
    x, zc = np.zeros(10), np.zeros(26)
    xs, zs = [x], [zc]
    for k in range(round(horizon / h)):
        t = k * h
        y, w = loop.c @ x, w_of_t(t)  # ŷ = (y, w) sampled at t_k
        u = loop.output(t, zc, y)     # put out at once, held over the period
        x = scipy.integrate.solve_ivp(lambda s, q, u=u: loop.plant(s, q, u, w_of_t(s)),
                                      (t, t + h), x, method="DOP853", rtol=1e-11,
                                      atol=1e-15).y[:, -1]
        # one RK4 step of the controller ODE over the period, the measurement held
        k1 = loop.controller(t, zc, w)
        k2 = loop.controller(t + h / 2, zc + h / 2 * k1, w)
        k3 = loop.controller(t + h / 2, zc + h / 2 * k2, w)
        k4 = loop.controller(t + h, zc + h * k3, w)
        zc = zc + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        xs.append(x)
        zs.append(zc)
    sup = np.concatenate([np.max(np.abs(xs), axis=0), np.max(np.abs(zs), axis=0)[2:]])
    _compare(trajectory["final_state"], x, zc, sup, 1e-6)


@pytest.mark.parametrize(("estimate", "message"), [
    ("{nope: 1}", "'nope' is not a parameter, disturbance or function of the plant"),
    ("{f: g}", "'f' is a function of the plant: give the name of the function the model "
               "uses instead (the plant's functions: none)"),
])
def test_a_model_follower_estimate_that_names_nothing_is_refused(run_cli, tmp_path: Path,
                                                                  estimate: str,
                                                                  message: str) -> None:
    path = tmp_path / "spec.yaml"
    path.write_text(
        "nlverify: 1\nname: follower\n"
        "plant:\n  states: {x1: 0, x2: 0}\n  inputs: [u]\n  outputs: {y: x1}\n"
        "  functions: {f: \"-s**2\"}\n  dynamics: {x1: \"x2 + f(x1)\", x2: \"u\"}\n"
        "controller:\n  model_follower:\n"
        f"    estimate: {estimate}\n    C: {{tf: {{num: [4, 1], den: [1, 4]}}}}\n")
    code, _, err = run_cli("check", str(path))
    assert code == 2
    assert err.strip().count("\n") == 0 and message in err and f"{path}:" in err
