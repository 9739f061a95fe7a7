"""Audit of model building: the closed loop built from a spec is the one the engineer wrote.

Each spec in ``tests/audit_specs/model/`` (none of them in the catalog) is compared with its
closed-loop equations derived by hand and transcribed below as plain numpy, at a few hundred
random (t, x, w) points: the right-hand side ``loop.f`` and the signals y, u, ŷ, r, e.
Conventions checked (docs/mathematics.md §5, specs/README.md): u = u1 + C(r − ŷ) with
ŷ = y + u2 (for r = 0 the report's u = u1 − C(u2 + y)), the sensor disturbance u2 enters
the loop only through the measurement; L plants realized as x_p' = A x_p + B(u + F(y)),
y = M⁻¹(C x_p).
Realizations of LTI operators are compared by invariants (closed-loop poles against
numpy.roots of den_P den_C + num_P num_C, transfer functions through scipy.signal).
Tolerance: relative 1e-10 (absolute floor 1e-10 times 1 + |value|): both sides evaluate the
same function in different orders.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np
import pytest
import scipy.optimize
import scipy.signal
from scipy.integrate import solve_ivp

from nlverify.model.build import build_system
from nlverify.model.system import ClosedLoop, System
from nlverify.spec.load import load_spec_file
from tests.conftest import stored_results

SPECS = Path(__file__).resolve().parent / "audit_specs" / "model"
N = 300
RTOL = 1e-10

Array = np.ndarray


def build(name: str, overrides: Mapping[str, float] | None = None) -> System:
    return build_system(load_spec_file(SPECS / f"{name}.yaml"), overrides)


def close(actual: Array, expected: Array, rtol: float = RTOL) -> None:
    actual, expected = np.asarray(actual, float), np.asarray(expected, float)
    assert actual.shape == expected.shape
    scale = 1.0 + np.abs(expected)
    np.testing.assert_allclose(actual / scale, expected / scale, rtol=0, atol=rtol)


def points(loop: ClosedLoop, seed: int, spread: float = 2.0
           ) -> tuple[Array, Array, Array]:
    """Random times, states and disturbances (inside twice the bounds, sign included)."""
    g = np.random.default_rng(seed)
    t = g.uniform(0.0, 10.0, N)
    x = g.uniform(-spread, spread, (N, len(loop.states)))
    w = g.uniform(-1.0, 1.0, (N, len(loop.w))) * 2 * np.maximum(loop.w_bound, 0.1)
    return t, x, w


def compare(loop: ClosedLoop, t: Array, x: Array, w: Array, rhs: Array,
            signals: Mapping[str, Array]) -> None:
    """loop.f and each named signal against the hand-derived values (columns stacked)."""
    close(loop.f(t, x, w), rhs)
    for name, expected in signals.items():
        close(loop.signal(name, t, x, w), np.atleast_2d(np.asarray(expected).T).T
              if np.ndim(expected) == 1 else expected)


def col(*arrays: Array) -> Array:
    return np.column_stack(arrays)


# ------------------------------------------------------------------ LTI plant, LTI controller

# P = (s + 3)/(s^2 + s - 2), C = (4 s^2 + 6 s + 2)/(s^2 + 2 s + 5) (tf2-tf2, zpk-zpk, ss-ss).
NUM_P, DEN_P = [1.0, 3.0], [1.0, 1.0, -2.0]
NUM_C, DEN_C = [4.0, 6.0, 2.0], [1.0, 2.0, 5.0]
R_STEP = 1.5


def tf2_loop_by_hand(t: Array, x: Array, w: Array) -> tuple[Array, dict[str, Array]]:
    """Controllable canonical forms written out: x_p' = [[-1, 2], [1, 0]] x_p + (1, 0) u,
    y = x_p1 + 3 x_p2; x_c' = [[-2, -5], [1, 0]] x_c + (1, 0) e, C e = 4 e + (6 - 8) x_c1 +
    (2 - 20) x_c2 (the strictly proper part of C); e = r − (y + u2), u = C e + u1."""
    xp1, xp2, xc1, xc2 = x.T
    u1, u2 = w.T
    y = xp1 + 3 * xp2
    e = R_STEP - (y + u2)
    u = 4 * e - 2 * xc1 - 18 * xc2 + u1
    rhs = col(-xp1 + 2 * xp2 + u, xp1, -2 * xc1 - 5 * xc2 + e, xc1)
    return rhs, {"y": y, "u": u, "yhat": y + u2, "r": np.full(N, R_STEP), "e": R_STEP - y}


@pytest.mark.parametrize("name", ["tf2-tf2", "zpk-zpk"])
def test_tf_and_zpk_loops_are_the_hand_derived_equations(name: str) -> None:
    loop = build(name).loop
    assert loop.state_names == ("xp1", "xp2", "xc1", "xc2")
    assert loop.w_names == ("u1", "u2")
    t, x, w = points(loop, 21)
    rhs, signals = tf2_loop_by_hand(t, x, w)
    compare(loop, t, x, w, rhs, signals)


def affine_parts(loop: ClosedLoop, output: str) -> dict[str, Array]:
    """A, B_w, the constant term, C and D_w of a linear loop, read off f at unit vectors."""
    n, m = len(loop.states), len(loop.w)
    x0, w0 = np.zeros(n), np.zeros(m)
    f0 = loop.f(0.0, x0, w0)
    y0 = loop.signal(output, 0.0, x0, w0)
    A = np.column_stack([loop.f(0.0, e, w0) - f0 for e in np.eye(n)])
    B = np.column_stack([loop.f(0.0, x0, e) - f0 for e in np.eye(m)])
    C = np.vstack([loop.signal(output, 0.0, e, w0) - y0 for e in np.eye(n)]).T
    D = np.vstack([loop.signal(output, 0.0, x0, e) - y0 for e in np.eye(m)]).T
    return {"A": A, "B": B, "f0": f0, "C": C, "D": D, "y0": y0}


def tf_of(A: Array, b: Array, c: Array, d: float) -> tuple[Array, Array]:
    num, den = scipy.signal.ss2tf(A, b.reshape(-1, 1), c.reshape(1, -1), np.array([[d]]))
    return num[0], den


def same_tf(actual: tuple[Array, Array], num: list[float] | Array, den: list[float] | Array
            ) -> None:
    """Equal rational functions: cross-multiplied polynomials agree (no cancellation needed)."""
    lhs = np.polymul(actual[0], den)
    rhs = np.polymul(num, actual[1])
    size = max(lhs.size, rhs.size)
    lhs, rhs = np.pad(lhs, (size - lhs.size, 0)), np.pad(rhs, (size - rhs.size, 0))
    scale = max(np.abs(lhs).max(), np.abs(rhs).max())
    np.testing.assert_allclose(lhs / scale, rhs / scale, rtol=0, atol=1e-10)


@pytest.mark.parametrize("name", ["tf2-tf2", "zpk-zpk", "ss-ss"])
def test_lti_loop_poles_and_transfer_functions(name: str) -> None:
    # Every realization of the same P and C gives the same closed loop up to state
    # coordinates: poles = roots of den_P den_C + num_P num_C, r -> y = num_P num_C / that,
    # u1 -> y = num_P den_C / that, u2 -> u = -num_C den_P / that.
    loop = build(name).loop
    char = np.polyadd(np.polymul(DEN_P, DEN_C), np.polymul(NUM_P, NUM_C))
    parts = affine_parts(loop, "y")
    poles = np.sort_complex(np.linalg.eigvals(parts["A"]))
    np.testing.assert_allclose(poles, np.sort_complex(np.roots(char)), atol=1e-9)
    # The step reference enters through the constant term: B_r = f(0, 0, 0) / r.
    b_r = parts["f0"] / R_STEP
    same_tf(tf_of(parts["A"], b_r, parts["C"][0], 0.0), np.polymul(NUM_P, NUM_C), char)
    same_tf(tf_of(parts["A"], parts["B"][:, 0], parts["C"][0], parts["D"][0, 0]),
            np.polymul(NUM_P, DEN_C), char)
    u_parts = affine_parts(loop, "u")
    same_tf(tf_of(parts["A"], parts["B"][:, 1], u_parts["C"][0], u_parts["D"][0, 1]),
            -np.polymul(NUM_C, DEN_P), char)
    # The sensor disturbance never enters the plant directly: y has no feedthrough of u2,
    # and ŷ − y is u2 exactly.
    assert parts["D"][0, 1] == 0.0
    t, x, w = points(loop, 5)
    close(loop.signal("yhat", t, x, w) - loop.signal("y", t, x, w), w[:, 1:2])


# ------------------------------------------------------------ L plants with a nonlinear M

def m_plant_by_hand(t: Array, y1: Array, y2: Array, w: Array) -> tuple[Array, Array, Array]:
    """P: x_p' = [[0, 1], [-2, -1]] x_p + (0, 1)(u + sin(y1) y2); u = 3(r − ŷ1) − 2 ŷ2 + u1."""
    u1, u21, u22 = w.T
    r = 0.5 * np.sin(3 * t) + 0.2 * t
    u = 3 * (r - (y1 + u21)) + 2 * (-(y2 + u22)) + u1
    return u, r, np.sin(y1) * y2


@pytest.mark.parametrize("name", ["m-triangular-inverse", "m-triangular-symbolic"])
def test_triangular_m_with_and_without_its_inverse(name: str) -> None:
    system = build(name)
    loop = system.loop
    assert loop.state_names == ("xp1", "xp2") and loop.w_names == ("u1", "u2_1", "u2_2")
    np.testing.assert_array_equal(loop.x0, [0.1, -0.2])
    t, x, w = points(loop, 31)
    xp1, xp2 = x.T
    y1, y2 = xp1, xp2 - xp1**3          # M^-1(z) = (z1, z2 - z1^3), z = C x_p = x_p
    u, r, F = m_plant_by_hand(t, y1, y2, w)
    rhs = col(xp2, -2 * xp1 - xp2 + u + F)
    compare(loop, t, x, w, rhs, {"y": col(y1, y2), "u": u, "r": r, "e": r - y1,
                                 "yhat": col(y1 + w[:, 1], y2 + w[:, 2])})


def test_newton_inverse_agrees_with_the_closed_form_on_the_triangular_map() -> None:
    # The Newton fallback, asked for the same M = (y1, y2 + y1^3), must reproduce the
    # closed-form inverse (z1, z2 - z1^3) (here a wide box, where y2 reaches 1e6).
    import sympy as sp

    from nlverify.model.newton import newton_solver

    y1, y2 = sp.symbols("y1 y2", real=True)
    solve = newton_solver((y1, y2 + y1**3), (y1, y2))
    z = np.random.default_rng(4).uniform(-100, 100, (2, 500))
    y = solve(z[0], z[1])
    close(y[0], z[0], 1e-12)
    close(y[1], z[1] - z[0] ** 3, 1e-10)


def test_m_without_closed_form_inverse_uses_newton_that_matches_brentq() -> None:
    # M = (y1 + 0.5 sin y1, y2 + y1^3): y1 + 0.5 sin y1 is strictly increasing (slope >=
    # 1/2), so brentq on a bracket gives the unique root independently of the tool.
    loop = build("m-newton").loop
    t, x, w = points(loop, 41, spread=20.0)
    xp1, xp2 = x.T
    y1 = np.array([scipy.optimize.brentq(lambda s, z=z: s + 0.5 * np.sin(s) - z,
                                         z - 1, z + 1, xtol=1e-15, rtol=1e-15)
                   for z in xp1])
    y2 = xp2 - y1**3
    u, r, F = m_plant_by_hand(t, y1, y2, w)
    rhs = col(xp2, -2 * xp1 - xp2 + u + F)
    compare(loop, t, x, w, rhs, {"y": col(y1, y2), "u": u, "e": r - y1})


def test_newton_inverse_of_an_exponentially_growing_m_is_asinh() -> None:
    # Finding: Newton from y = z needs about |z| steps to reach asinh(z) ~ log(2|z|) (60
    # allowed) and overflows beyond |z| ~ 710, so M = sinh came out NaN for |z| > ~60: the
    # loop "diverged" wherever |x_p| > 60 and the structure check called sinh "not onto".
    loop = build("m-sinh").loop
    g = np.random.default_rng(8)
    x = np.concatenate([g.uniform(-100, 100, N // 2), g.uniform(-1e4, 1e4, N - N // 2)])
    w = g.uniform(-0.2, 0.2, (N, 2))
    y = np.arcsinh(x)
    u = -2 * (y + w[:, 1]) + w[:, 0]
    compare(loop, np.zeros(N), x[:, None], w, (-x + u - np.tanh(y))[:, None],
            {"y": y, "u": u, "e": -y})


def test_structure_check_proves_the_sinh_inverse(
        run_cli: Callable[..., tuple[int, str, str]]) -> None:
    code, out, err = run_cli("check", str(SPECS / "m-sinh.yaml"), "--json")
    assert code == 0, err
    results = {c["target"]: c for c in json.loads(out)["checks"]}
    assert results["M"]["verdict"] == "proved"
    assert results["M"]["metrics"]["non_finite"] == 0


# ------------------------------------------------------------------------- undo, dynamic C_P

def cardano(z: Array) -> Array:
    """The real root of y + y^3 = z."""
    return np.cbrt(z / 2 + np.sqrt(z**2 / 4 + 1 / 27)) + np.cbrt(z / 2 - np.sqrt(z**2 / 4 + 1 / 27))


def test_undo_with_a_dynamic_c_p_is_c_p_m_plus_f() -> None:
    # P = 2/(s^2 + 0.5 s): x_p' = [[-0.5, 0], [1, 0]] x_p + (1, 0) v, z = 2 x_p2 = M(y),
    # v = u + F(y). C_P = (5 s + 3)/(s + 4): x_cp' = -4 x_cp + e_M, C_P e_M = 5 e_M - 17 x_cp
    # with e_M = M(r) − M(ŷ); u = C_P e_M − F(ŷ) + u1 (C = C_P M + F acting on r − ŷ).
    loop = build("undo-dynamic").loop
    assert loop.state_names == ("xp1", "xp2", "xcp1")
    t, x, w = points(loop, 51)
    xp1, xp2, xcp = x.T
    u1, u2 = w.T
    M = lambda s: s + s**3  # noqa: E731
    F = lambda s: np.cos(s) + s**2  # noqa: E731
    y = cardano(2 * xp2)
    yhat = y + u2
    e_M = M(0.8) - M(yhat)
    u = 5 * e_M - 17 * xcp - F(yhat) + u1
    rhs = col(-0.5 * xp1 + u + F(y), xp1, -4 * xcp + e_M)
    compare(loop, t, x, w, rhs, {"y": y, "u": u, "yhat": yhat, "e": 0.8 - y})
    # With u2 = 0 the loop from v is linear (Fact 12): v = u + F(y) = C_P(M r − M y) + u1.
    w0 = np.column_stack([u1, np.zeros(N)])
    v = loop.f(t, x, w0)[:, 0] + 0.5 * xp1
    close(v, 5 * (M(0.8) - 2 * xp2) - 17 * xcp + u1)


# ------------------------------------------- feedback linearization on x1' = x2 + θ sin x1

THETA, THETA_HAT = 0.7, 1.3


def c_block(xc: Array, e: Array) -> tuple[Array, Array]:
    """C = (6 s + 4)/(s + 5): x_c' = -5 x_c + e, C e = 6 e + (4 - 30) x_c."""
    return -5 * xc + e, 6 * e - 26 * xc


def plant(x1: Array, x2: Array, u: Array, d1: Array) -> tuple[Array, Array]:
    return x2 + THETA * np.sin(x1), u + d1


def test_state_feedback_law_derived_by_hand() -> None:
    # ξ = (x1, x2 + θ̂ sin x1), ξ2' = θ̂ cos(x1)(x2 + θ̂ sin x1) + u in the controller's model:
    # u = v − θ̂ cos(x̂1)(x̂2 + θ̂ sin x̂1) + u1, x̂ = x + u2 (all states measured), v = C(r − x̂1);
    # u1 is generated (u1' = −u1): a state after the controller's, not a free signal.
    loop = build("sf-sin").loop
    assert loop.state_names == ("x1", "x2", "xc1", "u1")
    assert loop.w_names == ("u2_1", "u2_2", "d1") and loop.generated_states == (3,)
    np.testing.assert_array_equal(loop.generated_initial_bound, [0.5])
    t, x, w = points(loop, 61)
    x1, x2, xc, u1 = x.T
    u21, u22, d1 = w.T
    r = 1 + 0.5 * np.cos(t)
    h1, h2 = x1 + u21, x2 + u22
    dxc, v = c_block(xc, r - h1)
    u = v - THETA_HAT * np.cos(h1) * (h2 + THETA_HAT * np.sin(h1)) + u1
    rhs = col(*plant(x1, x2, u, d1), dxc, -u1)
    compare(loop, t, x, w, rhs, {"y": x1, "u": u, "yhat": col(h1, h2), "r": r, "e": r - x1})


def test_state_feedback_with_a_state_dependent_input_gain() -> None:
    # θ = -0.6, θ̂ = 0.4, x2' = (1 + x1^2/2) u: u = (4(r − x̂1) − a(x̂))/(1 + x̂1^2/2) + u1.
    loop = build("sf-b").loop
    t, x, w = points(loop, 71)
    x1, x2 = x.T
    u1, u21, u22 = w.T
    h1, h2 = x1 + u21, x2 + u22
    a = 0.4 * np.cos(h1) * (h2 + 0.4 * np.sin(h1))
    u = (4 * (-0.5 - h1) - a) / (1 + 0.5 * h1**2) + u1
    rhs = col(x2 - 0.6 * np.sin(x1), (1 + 0.5 * x1**2) * u)
    compare(loop, t, x, w, rhs, {"u": u, "e": -0.5 - x1})


def test_observer_in_x_derived_by_hand() -> None:
    # x̂' = f(x̂, u_c; θ̂) + L(ŷ − x̂1), L = (7, 12), u_c = v − θ̂ cos(x̂1)(x̂2 + θ̂ sin x̂1),
    # v = C(r − ŷ), ŷ = x1 + u2; the plant gets u_c + u1, the observer u_c (the controller
    # knows what it commands, not the actuator disturbance) and no d1 (unknown to it).
    loop = build("obs-x-sin").loop
    assert loop.state_names == ("x1", "x2", "xc1", "xhat1", "xhat2")
    t, x, w = points(loop, 81)
    x1, x2, xc, q1, q2 = x.T
    u1, u2, d1 = w.T
    yhat = x1 + u2
    dxc, v = c_block(xc, 1.0 - yhat)
    u_c = v - THETA_HAT * np.cos(q1) * (q2 + THETA_HAT * np.sin(q1))
    innovation = yhat - q1
    rhs = col(*plant(x1, x2, u_c + u1, d1), dxc,
              q2 + THETA_HAT * np.sin(q1) + 7 * innovation, u_c + 12 * innovation)
    compare(loop, t, x, w, rhs, {"y": x1, "u": u_c + u1, "yhat": yhat})


def test_observer_in_xi_derived_by_hand() -> None:
    # ξ̂' = (ξ̂2, v) + L(ŷ − ξ̂1), u = v − θ̂ cos(ξ̂1) ξ̂2 (a in ξ coordinates:
    # x2 = ξ2 − θ̂ sin ξ1, so θ̂ cos(x1)(x2 + θ̂ sin x1) = θ̂ cos(ξ1) ξ2).
    loop = build("obs-xi-sin").loop
    assert loop.state_names == ("x1", "x2", "xc1", "xihat1", "xihat2")
    t, x, w = points(loop, 91)
    x1, x2, xc, q1, q2 = x.T
    u1, u2, d1 = w.T
    yhat = x1 + u2
    dxc, v = c_block(xc, 1.0 - yhat)
    u_c = v - THETA_HAT * np.cos(q1) * q2
    rhs = col(*plant(x1, x2, u_c + u1, d1), dxc, q2 + 7 * (yhat - q1), v + 12 * (yhat - q1))
    compare(loop, t, x, w, rhs, {"y": x1, "u": u_c + u1, "yhat": yhat})


def test_model_follower_derived_by_hand() -> None:
    # ξ_m' = (ξ_m2, v_m), v_m = C(r − ξ_m1), u_m = v_m − θ̂ cos(ξ_m1) ξ_m2,
    # u = u_m + C_P(ξ_m1 − ŷ) + u1, C_P = (2 s + 1)/(s + 3): x_cp' = −3 x_cp + e_p,
    # C_P e_p = 2 e_p − 5 x_cp; r = sin(t/2) + 1.
    loop = build("mf-sin").loop
    assert loop.state_names == ("x1", "x2", "xc1", "xim1", "xim2", "xcp1")
    t, x, w = points(loop, 101)
    x1, x2, xc, m1, m2, xcp = x.T
    u1, u2, d1 = w.T
    r = np.sin(0.5 * t) + 1
    yhat = x1 + u2
    dxc, v_m = c_block(xc, r - m1)
    e_p = m1 - yhat
    u = v_m - THETA_HAT * np.cos(m1) * m2 + 2 * e_p - 5 * xcp + u1
    rhs = col(*plant(x1, x2, u, d1), dxc, m2, v_m, -3 * xcp + e_p)
    compare(loop, t, x, w, rhs, {"y": x1, "u": u, "yhat": yhat, "r": r, "e": r - x1})


def test_set_overrides_the_estimate_and_the_true_parameter() -> None:
    # --set theta_hat changes only the controller's copy, --set theta only the plant.
    t, x, w = points(build("obs-xi-sin").loop, 7)
    base = build("obs-xi-sin").loop.f(t, x, w)
    loop = build("obs-xi-sin", {"theta_hat": 0.9, "theta": -0.25}).loop
    x1, x2, xc, q1, q2 = x.T
    u1, u2, d1 = w.T
    yhat = x1 + u2
    dxc, v = c_block(xc, 1.0 - yhat)
    u_c = v - 0.9 * np.cos(q1) * q2
    rhs = col(x2 - 0.25 * np.sin(x1), u_c + u1 + d1, dxc, q2 + 7 * (yhat - q1),
              v + 12 * (yhat - q1))
    close(loop.f(t, x, w), rhs)
    assert not np.allclose(base, rhs)


# ------------------------------------------- user names that look like the tool's own names

def test_plant_states_named_like_internal_states_stay_distinct() -> None:
    # Finding: plant states xc1, xhat1 were the same sympy symbols as the controller's
    # realization state xc1 and observer state xhat1: the loop had 'xc1' twice and was
    # wrong. Plant p' = (p2, u − p1 − p2/2), y = p1; a = −p1 − p2/2, b = 1, so
    # u_c = v + q1 + q2/2 with v = C(1 − ŷ), C = (2 s + 1)/(s + 3): c' = −3 c + e, C e = 2 e − 5 c.
    loop = build("names-clash").loop
    assert loop.state_names == ("xc1", "xhat1", "xc_1", "xhat_1", "xhat_2")
    t, x, w = points(loop, 111)
    p1, p2, c, q1, q2 = x.T
    u1, u2 = w.T
    yhat = p1 + u2
    e = 1.0 - yhat
    u_c = 2 * e - 5 * c + q1 + 0.5 * q2
    rhs = col(p2, u_c + u1 - p1 - 0.5 * p2, -3 * c + e, q2 + 3 * (yhat - q1),
              u_c - q1 - 0.5 * q2 + 2 * (yhat - q1))
    compare(loop, t, x, w, rhs, {"y": p1, "u": u_c + u1, "yhat": yhat})


def test_a_controller_state_named_y_meas_is_not_the_measurement() -> None:
    # Finding: the measured ŷ was the symbol y_meas, so a controller state of that name
    # was replaced by y + u2. y' = −y + u, q' = r − ŷ, u = 2 (r − ŷ) + q + u1.
    loop = build("names-clash-ode").loop
    t, x, w = points(loop, 121)
    y, q = x.T
    u1, u2 = w.T
    u = 2 * (1 - (y + u2)) + q + u1
    compare(loop, t, x, w, col(-y + u, 1 - (y + u2)), {"u": u, "yhat": y + u2})


def test_parameters_named_z_and_xp1_next_to_a_numerical_inverse() -> None:
    # Finding: a parameter xp1 was refused ("already declared", pointing at plant.P), and a
    # parameter z was the argument of the numerical M⁻¹. y + 0.5 tanh(y) = x_p has its
    # root within 0.5 of x_p (brentq); x_p' = −x_p + u + 2 y, u = −3 (y + u2) + u1.
    loop = build("names-param").loop
    t, x, w = points(loop, 131, spread=30.0)
    y = np.array([scipy.optimize.brentq(lambda s, z=z: s + 0.5 * np.tanh(s) - z, z - 1, z + 1,
                                        xtol=1e-15, rtol=1e-15) for z in x[:, 0]])
    u = -3 * (y + w[:, 1]) + w[:, 0]
    compare(loop, t, x, w, (-x[:, 0] + u + 2 * y)[:, None], {"y": y, "u": u})


def test_numerical_inverse_takes_the_parameters_of_m_and_differentiates() -> None:
    # Finding: M = y + a tanh(y) with a parameter a and no closed form crashed ("name 'a'
    # is not defined": the Newton solve was compiled in y alone), and the loop Jacobian of
    # any numerically inverted M could not be compiled (Derivative(Minv_1) unprintable),
    # so montecarlo stopped with an internal error. ∂f/∂x_p = −1 − y′ with
    # f = −x_p + u + 2y, u = −3(y + u2) + u1 and y′ = 1/(1 + a sech²y) (implicit function).
    from nlverify.falsify.equilibria import jacobian

    for a in (0.5, 0.9):
        loop = build("m-param-montecarlo", {"a": a}).loop
        t, x, w = points(loop, 141, spread=6.0)
        y = np.array([scipy.optimize.brentq(lambda s, z=z, a=a: s + a * np.tanh(s) - z, z - 1,
                                            z + 1, xtol=1e-15, rtol=1e-15) for z in x[:, 0]])
        u = -3 * (y + w[:, 1]) + w[:, 0]
        compare(loop, t, x, w, (-x[:, 0] + u + 2 * y)[:, None], {"y": y, "u": u})
        slope = 1 / (1 + a / np.cosh(y) ** 2)
        close(jacobian(loop, 0.0, x, w)[:, 0, 0], -1 - slope)


@pytest.mark.slow
def test_montecarlo_runs_on_a_numerically_inverted_m(
        run_cli: Callable[..., tuple[int, str, str]]) -> None:
    # The loop is x_p' = −x_p − y − 3 u2 + u1 with y increasing in x_p: stable.
    code, out, err = run_cli("check", str(SPECS / "m-param-montecarlo.yaml"), "--json")
    assert code == 0, err
    (result,) = json.loads(out)["checks"]
    assert result["verdict"] == "no_counterexample"


# ----------------------------------------------------------------------------- through the CLI

ALL_SPECS = sorted(p.stem for p in SPECS.glob("*.yaml"))


def test_every_audit_spec_validates(run_cli: Callable[..., tuple[int, str, str]]) -> None:
    code, out, err = run_cli("validate", *(str(SPECS / f"{n}.yaml") for n in ALL_SPECS),
                             "--json")
    assert code == 0, err
    assert len(json.loads(out)["valid"]) == len(ALL_SPECS) >= 8


def test_structure_check_of_the_undo_design_reports_the_poles_of_s_p_c_p(
        run_cli: Callable[..., tuple[int, str, str]], db_path: Path) -> None:
    # S(P, C_P): (s^2 + 0.5 s)(s + 4) + 2 (5 s + 3) = s^3 + 4.5 s^2 + 12 s + 6, Hurwitz;
    # and M(M^-1(z)) = z for the Cardano inverse.
    code, out, err = run_cli("check", str(SPECS / "undo-dynamic.yaml"), "--json")
    assert code == 0, err
    results = {c["target"]: c for c in json.loads(out)["checks"]}
    assert results["S(P, C_P)"]["verdict"] == "proved"
    assert results["M"]["verdict"] == "proved"
    run = json.loads(out)["run_id"]
    poles = next(r for r in stored_results(db_path, run, "structure")
                 if r["target"] == "S(P, C_P)")["evidence"]["poles"]
    got = np.sort_complex(np.array([complex(a, b) for a, b in poles]))
    np.testing.assert_allclose(got, np.sort_complex(np.roots([1, 4.5, 12, 6])), atol=1e-9)


def test_structure_check_accepts_the_newton_inverse(
        run_cli: Callable[..., tuple[int, str, str]]) -> None:
    code, out, err = run_cli("check", str(SPECS / "m-newton.yaml"), "--json")
    assert code == 0, err
    results = {c["target"]: c for c in json.loads(out)["checks"]}
    assert results["M"]["verdict"] == "proved"
    assert results["M"]["metrics"]["max_relative_residual"] <= 1e-9


def test_simulate_with_set_matches_solve_ivp_of_the_hand_derived_loop(
        run_cli: Callable[..., tuple[int, str, str]]) -> None:
    # The observer-in-x loop with --set theta_hat=0.9, no disturbance, from the spec's x0,
    # integrated by solve_ivp (DOP853, rtol 1e-11) from the equations written above.
    th = 0.9

    def rhs(_t: float, s: Array) -> Array:
        x1, x2, xc, q1, q2 = s
        dxc, v = c_block(np.array(xc), np.array(1.0 - x1))
        u_c = v - th * np.cos(q1) * (q2 + th * np.sin(q1))
        innov = x1 - q1
        return np.array([x2 + THETA * np.sin(x1), u_c, dxc, q2 + th * np.sin(q1) + 7 * innov,
                         u_c + 12 * innov])

    sol = solve_ivp(rhs, (0, 3), [0.2, -0.1, 0, 0, 0], method="DOP853", rtol=1e-11,
                    atol=1e-12)
    code, out, err = run_cli("simulate", str(SPECS / "obs-x-sin.yaml"), "--set",
                             "theta_hat=0.9", "--engine", "reference", "--horizon", "3",
                             "--json")
    assert code == 0, err
    data = json.loads(out)
    assert data["parameters"]["theta_hat"] == th
    (traj,) = data["trajectories"]
    assert abs(traj["final_error"] - (1.0 - sol.y[0, -1])) < 1e-6


# --------------------------------------------------------------- refused: exit 2, one line

ODE = ('nlverify: 1\nname: refused\nplant:\n  states: {x1: 0, x2: 0}\n  outputs: {y: OUT}\n'
       '  dynamics: {x1: "x2 + sin(x1)", x2: "u"}\ncontroller: CONTROLLER\n')
LPL = ('nlverify: 1\nname: refused\nplant: {class: L, P: PLANT, F: ["y**2"]}\n'
       'controller: CONTROLLER\n')
REFUSED = {
    # Algebraic loops: a plant output that depends on u (P with feedthrough, or an ODE
    # output naming the input) cannot be written, so no loop y = h(u(y)) can be built.
    "biproper P": (LPL.replace("PLANT", "{tf: {num: [1, 1], den: [1, 1]}}")
                   .replace("CONTROLLER", "{gain: 1}"), "plant.P", "strictly proper"),
    "ss P with D": (LPL.replace("PLANT", "{ss: {A: [[-1]], B: [[1]], C: [[1]], D: [[1]]}}")
                    .replace("CONTROLLER", "{gain: 1}"), "plant.P", "strictly proper"),
    "output uses u": (ODE.replace("OUT", '"x1 + u"').replace("CONTROLLER", "{gain: 1}"),
                      "plant.outputs.y", "undefined symbol 'u'"),
    "controller uses u": (ODE.replace("OUT", "x1").replace("CONTROLLER", '{map: "-y - u"}'),
                          "controller.map", "undefined symbol 'u'"),
    # Improper controllers, in every place an LTI operator stands.
    "improper tf": (LPL.replace("PLANT", "{tf: {num: [1], den: [1, 0]}}")
                    .replace("CONTROLLER", "{tf: {num: [1, 2, 3], den: [1, 1]}}"),
                    "controller.tf", "improper transfer function"),
    "improper zpk": (LPL.replace("PLANT", "{tf: {num: [1], den: [1, 0]}}")
                     .replace("CONTROLLER", "{zpk: {zeros: [-1, -2], poles: [-3], gain: 1}}"),
                     "controller.zpk", "improper transfer function"),
    "improper C_P": (LPL.replace("PLANT", "{tf: {num: [1], den: [1, 0]}}")
                     .replace("CONTROLLER", "{undo: {C_P: {tf: {num: [1, 0], den: [1]}}}}"),
                     "controller.undo.C_P.tf", "improper transfer function"),
    "improper state_feedback C": (
        ODE.replace("OUT", "x1").replace(
            "CONTROLLER", "{state_feedback: {C: {tf: {num: [1, 0, 0], den: [1, 1]}}}}"),
        "controller.state_feedback.C.tf", "improper transfer function"),
    "improper model_follower C_P": (
        ODE.replace("OUT", "x1").replace(
            "CONTROLLER",
            "{model_follower: {C: {gain: 1}, C_P: {tf: {num: [1, 0, 0], den: [1, 1]}}}}"),
        "controller.model_follower.C_P.tf", "improper transfer function"),
    "relative degree 1": (ODE.replace("OUT", "x2").replace(
        "CONTROLLER", "{observer: {coordinates: xi, L: [1, 2], C: {gain: 1}}}"),
        "controller.observer", "relative degree 1 < 2"),
    # Names the tool gives signals of its own: refused, not silently shared.
    "state named u2_1": (ODE.replace("x2", "u2_1").replace("OUT", "x1")
                         .replace("CONTROLLER", "{gain: 1}"), "plant.states.u2_1",
                         "reserved (the signal of the disturbance channel u2)"),
    "parameter z beside M.inverse": (
        'nlverify: 1\nname: refused\nparameters: {z: 1.0}\nplant: {class: L, M: {map: '
        '["y + y**3"], inverse: ["z"]}, P: {tf: {num: [1], den: [1, 0]}}, F: ["0"]}\n'
        'controller: {gain: 1}\n', "plant.M.inverse", "'z' is also declared at parameters.z"),
    "undo on an ODE plant": (ODE.replace("OUT", "x1").replace(
        "CONTROLLER", "{undo: {C_P: {gain: 1}}}"), "controller.undo", "needs a plant of class L"),
}


@pytest.mark.parametrize("case", sorted(REFUSED))
def test_ill_posed_designs_are_refused_with_one_line(
        case: str, run_cli: Callable[..., tuple[int, str, str]], tmp_path: Path,
        db_path: Path) -> None:
    text, field, words = REFUSED[case]
    path = tmp_path / "refused.yaml"
    path.write_text(text)
    code, out, err = run_cli("check", str(path))
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert f"{path}:" in lines[0] and f" {field}: " in lines[0] and words in lines[0]
    assert not db_path.exists() or "refused" not in db_path.read_bytes().decode("latin-1")
