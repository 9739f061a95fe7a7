"""Each catalog spec's closed loop against the equations of the report, written by hand.

For every spec the vectorized right-hand side ``System.loop.f`` and the output signals are
compared at random points with numpy transcriptions of the report's equations (section
numbers in each test). Tolerance: relative 1e-10 with an absolute floor of 1e-9 times the
size of the terms; both sides are the same polynomial evaluated in two different orders.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pytest
import scipy.signal
import sympy as sp

from nlverify.model.build import build_system
from nlverify.model.system import ClosedLoop, System
from nlverify.spec.load import load_spec_file
from tests.conftest import SPECS

RTOL = 1e-10
N = 400

# C(s) of Appendix A (docs/catalog.md), the H2 tracking compensator for 1/s^3.
C_NUM = [70.2223, 40.0553, 10.0]
C_DEN = [1.0, 9.5219, 35.3333, 66.6297]
# An independent realization of C(s) (scipy's controllable canonical form).
AC, BC, CC, _ = scipy.signal.tf2ss(C_NUM, C_DEN)
BC = BC[:, 0]
CC = CC[0]
L_GAIN = np.array([18.0, 107.0, 210.0])  # observer poles -5, -6, -7


def system(name: str, overrides: Mapping[str, float] | None = None) -> System:
    return build_system(load_spec_file(SPECS / f"{name}.yaml"), overrides)


def close(actual: np.ndarray, expected: np.ndarray) -> None:
    scale = 1.0 + np.abs(expected)
    np.testing.assert_allclose(actual / scale, expected / scale, rtol=0, atol=RTOL * 10)


def columns(loop: ClosedLoop, x: np.ndarray) -> dict[str, np.ndarray]:
    return {name: x[:, i] for i, name in enumerate(loop.state_names)}


def rng(seed: int) -> np.random.Generator:
    return np.random.default_rng(seed)


# ---------------------------------------------------------------- Appendix B

def test_example11_closed_loop_is_the_reports_equation() -> None:
    # Example 11: y' = y^2 + u, u = u1 - u2 - y - (y + u2)^2 (C = C_P M + F, C_P = 1).
    loop = system("example11").loop
    assert loop.state_names == ("xp1",) and loop.w_names == ("u1", "u2")
    g = rng(11)
    y = g.uniform(-5, 5, (N, 1))
    w = g.uniform(-1, 1, (N, 2))
    u1, u2 = w[:, 0], w[:, 1]
    expected = -(y[:, 0] + u2) + y[:, 0] ** 2 - (y[:, 0] + u2) ** 2 + u1
    close(loop.f(0.0, y, w)[:, 0], expected)
    close(loop.signal("y", 0.0, y, w)[:, 0], y[:, 0])
    close(loop.signal("u", 0.0, y, w)[:, 0], u1 - (y[:, 0] + u2) - (y[:, 0] + u2) ** 2)
    close(loop.signal("yhat", 0.0, y, w)[:, 0], y[:, 0] + u2)


def test_example14_closed_loop_is_the_appendix_equation() -> None:
    # Proof of the claim in Example 14: z' = u1 + z^2 - (z + u2) - (z + u2)^2 - (z + u2)^3.
    loop = system("example14").loop
    g = rng(14)
    z = g.uniform(-5, 5, (N, 1))
    w = g.uniform(-1, 1, (N, 2))
    u1, u2 = w[:, 0], w[:, 1]
    zz = z[:, 0]
    expected = u1 + zz**2 - (zz + u2) - (zz + u2) ** 2 - (zz + u2) ** 3
    close(loop.f(0.0, z, w)[:, 0], expected)


def _tanh_derivatives(s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    f = np.tanh(s)
    return f, 1 - f**2, -2 * f * (1 - f**2)


def test_example15_loop_in_xi_coordinates_and_inverse_of_m() -> None:
    # Example 15 as L(M, P, F): P the chain of three integrators with C = I, so the loop's
    # states are xi = M(x); xi' = (xi2, xi3, u + f''(xi1) xi2^2 + f'(xi1) xi3) with
    # f = tanh, x = M^-1(xi) = (xi1, xi2 - f(xi1), xi3 - f'(xi1) xi2) and u = -K(x + u2) + u1.
    sysm = system("example15")
    loop = sysm.loop
    assert loop.state_names == ("xp1", "xp2", "xp3")
    g = rng(15)
    xi = g.uniform(-4, 4, (N, 3))
    w = g.uniform(-0.5, 0.5, (N, 4))
    u1, u2 = w[:, 0], w[:, 1:]
    f, f1, f2 = _tanh_derivatives(xi[:, 0])
    x = np.column_stack([xi[:, 0], xi[:, 1] - f, xi[:, 2] - f1 * xi[:, 1]])
    u = -(x + u2) @ np.array([64.0, 48.0, 12.0]) + u1
    expected = np.column_stack([xi[:, 1], xi[:, 2], u + f2 * xi[:, 1] ** 2 + f1 * xi[:, 2]])
    close(loop.f(0.0, xi, w), expected)
    close(loop.signal("y", 0.0, xi, w), x)
    close(loop.signal("u", 0.0, xi, w)[:, 0], u)


def test_example15_F_is_the_xi3_term_derived_with_sympy() -> None:
    # By hand: xi3 = x3 + f'(x1)(x2 + f(x1)); differentiate along x' and subtract u.
    sysm = system("example15")
    s = sysm.structure
    assert s is not None
    x1, x2, x3 = s.F.inputs
    u = sp.Symbol("u", real=True)
    f = sp.tanh
    xdot = (x2 + f(x1), x3, u)
    phi = (x1, x2 + f(x1), x3 + sp.diff(f(x1), x1) * (x2 + f(x1)))
    xi3dot = sum(sp.diff(phi[2], xi) * d for xi, d in zip((x1, x2, x3), xdot, strict=True))
    F = sp.expand(xi3dot - u)
    assert sp.simplify(sp.expand(s.F.outputs[0]) - F) == 0
    # The report's expansion, with theta = 1 (Example 15 and G1 of Appendix A, eq. (5)).
    f0, f1, f2 = f(x1), sp.diff(f(x1), x1), sp.diff(f(x1), x1, 2)
    report = (x2**2 * f2 + x3 * f1 + 2 * x2 * f0 * f2 + x2 * f1**2 + f0 * f1**2 + f0**2 * f2)
    assert sp.simplify(F - report) == 0
    for m, p in zip(s.M.outputs, phi, strict=True):
        assert sp.simplify(m - p) == 0
    # and F is not incrementally stable: f'' does not vanish, so F grows like x2^2.
    assert sp.diff(F, x2, 2) != 0


def test_example15_linear_feedback_is_hurwitz_for_every_slope_in_the_sector() -> None:
    # tanh(x1) replaced by c x1, c in [0, 1]: s^3 + (12 - c)s^2 + (48 - 12c)s + 64 - 48c.
    for c in np.linspace(0.0, 1.0, 101):
        A = np.array([[c, 1, 0], [0, 0, 1], [-64, -48, -12]], dtype=float)
        assert np.max(np.linalg.eigvals(A).real) < 0
        np.testing.assert_allclose(np.poly(A), [1, 12 - c, 48 - 12 * c, 64 - 48 * c],
                                   atol=1e-9)
    # The loop's Jacobian at the origin (slope c = 1 in xi coordinates) has those roots.
    loop = system("example15").loop
    J = np.array(sp.Matrix(loop.rhs).jacobian(loop.states).subs(
        {s: 0 for s in (*loop.states, *loop.w)}), dtype=float)
    assert_same_roots(np.linalg.eigvals(J), np.roots([1, 11, 36, 16]))


# ---------------------------------------------------------------- Section 2

def test_sec233_nonlinear_damping_loop() -> None:
    # y' = u + (y + d1)^2 + d2, u = -yh^2 - (yh - r) - delta sgn(yh - r)(a1 + a2 |yh|),
    # yh = y + u2 (the sensor channel, absent by default), r = 1, a1 = a2 = 2.
    for delta in (1.0, 0.0):
        loop = system("sec233-nonlinear-damping", {"delta": delta}).loop
        assert loop.w_names == ("u1", "u2", "d1", "d2")
        np.testing.assert_array_equal(loop.w_bound, [0, 0, 1, 1])
        g = rng(233)
        y = g.uniform(-5, 5, (N, 1))
        w = g.uniform(-1, 1, (N, 4))
        u1, u2, d1, d2 = w.T
        yh = y[:, 0] + u2
        u = -(yh**2) - (yh - 1) - delta * np.sign(yh - 1) * (2 + 2 * np.abs(yh)) + u1
        close(loop.signal("u", 0.0, y, w)[:, 0], u)
        close(loop.f(0.0, y, w)[:, 0], u + (y[:, 0] + d1) ** 2 + d2)
        close(loop.signal("r", 0.0, y, w)[:, 0], np.ones(N))
        close(loop.signal("e", 0.0, y, w)[:, 0], 1 - y[:, 0])


def test_example2_loop_is_equation_2_2_with_the_generated_error() -> None:
    # (2.2) y' = -alpha(y + d) + y^3 - beta(y + d)^3 (+ u1), (2.1) d' = -d.
    for beta in (1.0, 2.0):
        sysm = system("example2-observer-cubic", {"beta": beta})
        loop = sysm.loop
        assert loop.state_names == ("y", "u2") and loop.w_names == ("u1",)
        assert loop.generated_states == (1,)
        np.testing.assert_array_equal(loop.generated_initial_bound, [10.0])
        g = rng(2)
        x = g.uniform(-3, 3, (N, 2))
        w = g.uniform(-1, 1, (N, 1))
        y, d = x.T
        expected = np.column_stack([-(y + d) + y**3 - beta * (y + d) ** 3 + w[:, 0], -d])
        close(loop.f(0.0, x, w), expected)
        close(loop.signal("yhat", 0.0, x, w)[:, 0], y + d)


def _example1_xi(x1: np.ndarray, x2: np.ndarray, eta: np.ndarray, r: float
                 ) -> np.ndarray:
    # xi = (z, z', z'') with z = eta + x1 (Section 2.6.1), f = (.)^3.
    return np.column_stack([eta + x1, r + x1 + x1**3, (1 + 3 * x1**2) * (x2 + x1**3)])


def test_example1_plant_and_both_laws() -> None:
    g = rng(1)
    x = g.uniform(-2, 2, (N, 3))
    w = g.uniform(-0.1, 0.1, (N, 4))
    x1, x2, eta = x.T
    u1 = w[:, 0]
    yh, x1h, x2h = x2 - x1 + w[:, 1], x1 + w[:, 2], x2 + w[:, 3]
    for augmented in (0.0, 1.0):
        loop = system("example1-nmp", {"augmented": augmented}).loop
        assert loop.state_names == ("x1", "x2", "eta")
        u = loop.signal("u", 0.0, x, w)[:, 0]
        if augmented == 0:
            close(u, -4 * yh + x2h + x1h**3 + (1 - yh) + u1)
        expected = np.column_stack([x2 + x1**3, 4 * (x2 - x1) + u, 1 - yh])
        close(loop.f(0.0, x, w), expected)
        close(loop.signal("y", 0.0, x, w), np.column_stack([x2 - x1, x1, x2]))
    # Without disturbances: the output-tracking law gives (y - r)' = -alpha (y - r) ...
    zero = np.zeros((N, 4))
    loop = system("example1-nmp").loop
    ydot = loop.f(0.0, x, zero) @ np.array([-1.0, 1.0, 0.0])
    close(ydot, -(x2 - x1 - 1))
    # ... and the augmented law makes xi' = A_psi xi with the sign-corrected
    # -psi3 xi1 - psi2 xi2 - psi1 xi3 (psi from (s + 2)^3 = s^3 + 6 s^2 + 12 s + 8).
    loop = system("example1-nmp", {"augmented": 1}).loop
    xdot = loop.f(0.0, x, zero)
    h = 1e-6
    xi_dot = (_example1_xi(*(x + h * xdot).T, 1.0) - _example1_xi(*(x - h * xdot).T, 1.0)) / (2 * h)
    xi = _example1_xi(x1, x2, eta, 1.0)
    A = np.array([[0, 1, 0], [0, 0, 1], [-8, -12, -6]], dtype=float)
    np.testing.assert_allclose(xi_dot, xi @ A.T, rtol=1e-6, atol=1e-5 * (1 + np.abs(xi).max()))


# ---------------------------------------------------------------- Appendix A

def _phi(x: np.ndarray, theta: float) -> np.ndarray:
    # Phi(x) of Section 2.2 with f = -x1^2, f' = -2 x1.
    x1, x2, x3 = x.T
    f, f1 = -(x1**2), -2 * x1
    return np.column_stack([x1, x2 + theta * f, x3 + theta * x2 * f1 + theta**2 * f * f1])


def _phi_jacobian(x: np.ndarray, theta: float) -> np.ndarray:
    x1, x2, _ = x.T
    J = np.zeros((len(x), 3, 3))
    J[:, 0, 0] = J[:, 1, 1] = J[:, 2, 2] = 1.0
    J[:, 1, 0] = -2 * theta * x1
    J[:, 2, 0] = -2 * theta * x2 + 6 * theta**2 * x1**2
    J[:, 2, 1] = -2 * theta * x1
    return J


def _G1_psi(x: np.ndarray, theta_hat: float) -> np.ndarray:
    # G1(x) psi_hat of Section 2.2, psi = (theta, theta^2, theta^3), f = -x1^2.
    x1, x2, x3 = x.T
    f, f1, f2 = -(x1**2), -2 * x1, -2.0 * np.ones_like(x1)
    G = np.column_stack([x2**2 * f2 + x3 * f1, 2 * x2 * f * f2 + x2 * f1**2,
                         f * f1**2 + f**2 * f2])
    return G @ np.array([theta_hat, theta_hat**2, theta_hat**3])


def _G1_tilde(xi: np.ndarray) -> np.ndarray:
    # G1~(xi) = f''(xi1) xi2^2 + f'(xi1) xi3 (eq. (5)).
    return -2 * xi[:, 1] ** 2 - 2 * xi[:, 0] * xi[:, 2]


def _chain(x: np.ndarray, last: np.ndarray) -> np.ndarray:
    return np.column_stack([x[:, 1], x[:, 2], last])


def _plant(x: np.ndarray, u: np.ndarray, theta: float = 1.0) -> np.ndarray:
    # (4): x1' = x2 + theta f(x1), x2' = x3, x3' = u.
    return np.column_stack([x[:, 1] - theta * x[:, 0] ** 2, x[:, 2], u])


def _compensator(xc: np.ndarray, error: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """xc' and the output v of C(s) driven by ``error``."""
    return xc @ AC.T + np.outer(error, BC), xc @ CC


def _pick(loop: ClosedLoop, x: np.ndarray, prefix: str) -> np.ndarray:
    idx = [i for i, n in enumerate(loop.state_names) if n.rstrip("0123456789") == prefix]
    assert len(idx) == 3, (prefix, loop.state_names)
    return x[:, idx]


def _expected_appendix_a(name: str, loop: ClosedLoop, x: np.ndarray, w: np.ndarray,
                         theta_hat: float) -> tuple[np.ndarray, np.ndarray]:
    """The report's (20)-(23) transcribed: (rhs in the loop's state order, u)."""
    r = 1.0
    xp = _pick(loop, x, "x")
    xc = _pick(loop, x, "xc")
    u1 = w[:, 0]
    parts: dict[str, np.ndarray] = {}
    if name == "appendixA-state-x":  # (20) on the measured state x + u2
        xm = xp + w[:, 1:4]
        xc_dot, v = _compensator(xc, r - xm[:, 0])
        u = v - _G1_psi(xm, theta_hat)
    elif name == "appendixA-observer-x":  # (21)
        y = xp[:, 0] + w[:, 1]
        xh = _pick(loop, x, "xhat")
        xc_dot, v = _compensator(xc, r - y)
        u = v - _G1_psi(xh, theta_hat)
        parts["xhat"] = (_chain(xh, u) - np.outer(xh[:, 0], L_GAIN) + np.outer(y, L_GAIN)
                         + np.column_stack([-theta_hat * xh[:, 0] ** 2, 0 * y, 0 * y]))
    elif name == "appendixA-observer-xi":  # (22)
        y = xp[:, 0] + w[:, 1]
        xih = _pick(loop, x, "xihat")
        xc_dot, v = _compensator(xc, r - y)
        u = v - theta_hat * _G1_tilde(xih)
        parts["xihat"] = (_chain(xih, u + theta_hat * _G1_tilde(xih))
                          - np.outer(xih[:, 0], L_GAIN) + np.outer(y, L_GAIN))
    else:  # (23), the model follower with C_P = C
        y = xp[:, 0] + w[:, 1]
        xim = _pick(loop, x, "xim")
        xcp = _pick(loop, x, "xcp")
        xc_dot, v_m = _compensator(xc, r - xim[:, 0])
        u_m = v_m - theta_hat * _G1_tilde(xim)
        parts["xim"] = _chain(xim, v_m)
        parts["xcp"], feedback = _compensator(xcp, xim[:, 0] - y)
        u = u_m + feedback
    u = u + u1
    parts["x"] = _plant(xp, u)
    parts["xc"] = xc_dot
    expected = np.empty_like(x)
    for prefix, block in parts.items():
        idx = [i for i, n in enumerate(loop.state_names) if n.rstrip("0123456789") == prefix]
        expected[:, idx] = block
    return expected, u


APPENDIX_A = ("appendixA-state-x", "appendixA-observer-x", "appendixA-observer-xi",
              "appendixA-model-follower")


@pytest.mark.parametrize("name", APPENDIX_A)
@pytest.mark.parametrize("theta_hat", [1.0, 1.5])
def test_appendix_a_loops_are_equations_20_to_23(name: str, theta_hat: float) -> None:
    sysm = system(name, {"theta_hat": theta_hat})
    loop = sysm.loop
    g = rng(20 + int(10 * theta_hat))
    x = g.uniform(-2, 2, (N, len(loop.states)))
    w = g.uniform(-0.1, 0.1, (N, len(loop.w)))
    expected, u = _expected_appendix_a(name, loop, x, w, theta_hat)
    close(loop.f(0.0, x, w), expected)
    close(loop.signal("u", 0.0, x, w)[:, 0], u)
    close(loop.signal("y", 0.0, x, w)[:, 0], x[:, 0])


def test_appendix_c_is_the_model_follower_sampled_at_400_hz_with_rk4() -> None:
    cont = system("appendixA-model-follower")
    disc = system("appendixC-discrete-model-follower")
    assert disc.sampling is not None and cont.sampling is None
    assert (disc.sampling.rate_hz, disc.sampling.method) == (400.0, "rk4")
    assert disc.loop.state_names == cont.loop.state_names
    g = rng(400)
    x = g.uniform(-2, 2, (N, len(cont.loop.states)))
    w = g.uniform(-0.1, 0.1, (N, len(cont.loop.w)))
    close(disc.loop.f(0.0, x, w), cont.loop.f(0.0, x, w))
    assert disc.parameters["theta_hat"] == cont.parameters["theta_hat"]


# ------------------------------------------- Appendix A at theta_hat = theta = 1: linear

def assert_same_roots(actual: np.ndarray, expected: np.ndarray, tol: float = 1e-6) -> None:
    remaining = list(np.asarray(actual, dtype=complex))
    assert len(remaining) == len(expected)
    for root in expected:
        k = int(np.argmin([abs(a - root) for a in remaining]))
        assert abs(remaining[k] - root) < tol * (1 + abs(root)), (root, remaining)
        remaining.pop(k)


LINEAR_LOOP_POLES = np.roots(np.polyadd(np.polymul([1, 0, 0, 0], C_DEN), C_NUM))


@pytest.mark.parametrize("name,extra", [
    ("appendixA-state-x", []),
    ("appendixA-observer-x", [-5, -6, -7]),
    ("appendixA-observer-xi", [-5, -6, -7]),
    ("appendixA-model-follower", list(LINEAR_LOOP_POLES)),
])
def test_appendix_a_at_theta_hat_one_linearizes_to_the_linear_loop(name: str, extra: list
                                                                     ) -> None:
    # The r -> y loop is 1/s^3 with C(s): poles are the roots of s^3 d_c + n_c; observers
    # add A - L c^T (poles -5, -6, -7), the model follower its own copy of the loop.
    loop = system(name, {"theta_hat": 1.0}).loop
    J = np.array(sp.Matrix(loop.rhs).jacobian(loop.states).subs(
        {s: 0 for s in (*loop.states, *loop.w)}), dtype=float)
    assert_same_roots(np.linalg.eigvals(J), np.concatenate([LINEAR_LOOP_POLES, extra]))


@pytest.mark.parametrize("name", APPENDIX_A)
def test_appendix_a_at_theta_hat_one_is_linear_in_xi_away_from_the_origin(name: str) -> None:
    # On the invariant set of zero estimation error (x_hat = x, xi_hat = Phi(x),
    # xi_m = Phi(x) with C_P's state at rest), xi = Phi(x) obeys the linear loop
    # xi' = A xi + B C xc, xc' = Ac xc + Bc (r - xi1) at every point, not only near 0.
    loop = system(name, {"theta_hat": 1.0}).loop
    g = rng(3)
    x = g.uniform(-3, 3, (N, len(loop.states)))
    names = loop.state_names
    xp = x[:, :3]
    xi = _phi(xp, 1.0)
    set_to = {"xhat": xp, "xihat": xi, "xim": xi, "xcp": np.zeros_like(xp)}
    for prefix, value in set_to.items():
        idx = [i for i, n in enumerate(names) if n.rstrip("0123456789") == prefix]
        if idx:
            x[:, idx] = value
    w = np.zeros((N, len(loop.w)))
    xdot = loop.f(0.0, x, w)
    xi_dot = np.einsum("nij,nj->ni", _phi_jacobian(xp, 1.0), xdot[:, :3])
    xc = _pick(loop, x, "xc")
    xc_dot, v = _compensator(xc, 1.0 - xi[:, 0])
    close(xi_dot, _chain(xi, v))
    close(_pick(loop, xdot, "xc"), xc_dot)
    for prefix in ("xihat", "xim"):
        if any(n.startswith(prefix) for n in names):
            close(_pick(loop, xdot, prefix), xi_dot)
    if any(n.startswith("xhat") for n in names):
        close(_pick(loop, xdot, "xhat"), xdot[:, :3])
    if any(n.startswith("xcp") for n in names):
        close(_pick(loop, xdot, "xcp"), np.zeros_like(xp))
