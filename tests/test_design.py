"""The nonlinear-damping design (report §2.3.3) against independent mathematics: K and P̄
against scipy, φ_Δ ≥ |Δ| with Δ written by hand from the report's formula, and the
Lyapunov inequality V̇ ≤ −ξᵀQξ + 2ξᵀP̄d₄ on the designed loop as the spec builder builds it.

The designs are computed once per module (the application function behind `nlverify
design damping`; tests/test_design_cli.py goes through the CLI).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
import sympy as sp

from nlverify.design.bound import NoBound, lower_bound, magnitude_bound
from nlverify.design.gain import GainChoice
from nlverify.expr.parse import Namespace, parse_expression
from nlverify.model.build import build_system
from nlverify.spec.load import load_spec_file

REPORT = """nlverify: 1
name: report-example
plant:
  states: {y: 0}
  outputs: {y: y}
  dynamics: {y: "u + (y + d1)**2 + d2"}
controller: {map: "-y**2 - (y - r)"}
disturbances: {d1: {bound: 1.0}, d2: {bound: 1.0}}
reference: {step: 1.0}
"""

SECOND = """nlverify: 1
name: second-order
plant:
  states: {x1: 0, x2: 0}
  outputs: {x1: x1, x2: x2}
  dynamics: {x1: "x2", x2: "x1*x2 + (x1 + d1)**2 + (1 + x1**2)*u"}
controller: {map: "0"}
disturbances: {d1: {bound: 0.5}, u1: {bound: 0.2}}
reference: {step: 1.0}
"""

# β disturbed, a Lipschitz nonlinearity of a disturbed argument and an additive d4
THIRD = """nlverify: 1
name: third-order
plant:
  states: {x1: 0, x2: 0, x3: 0}
  outputs: {x1: x1, x2: x2, x3: x3}
  dynamics: {x1: "x2", x2: "x3 + d3", x3: "tanh(x1 + d1)*x3 + x1*x2 + (2 + (x2 + d2)**2)*u"}
controller: {map: "0"}
disturbances: {d1: {bound: 0.1}, d2: {bound: 0.2}, d3: {bound: 0.05}}
reference: {step: 0.5}
"""

Design = tuple[dict[str, object], Path]


@pytest.fixture(scope="module")
def designs(tmp_path_factory: pytest.TempPathFactory) -> Callable[..., Design]:
    """Design (once per argument set) and return the result's JSON and the written spec."""
    from nlverify.app.design import design_damping_file
    from nlverify.design.gain import GainChoice

    folder = tmp_path_factory.mktemp("design")
    cache: dict[tuple[object, ...], Design] = {}

    def design(text: str, choice: GainChoice | None = None) -> Design:
        key = (text, choice)
        if key not in cache:
            k = len(cache)
            src, out = folder / f"in{k}.yaml", folder / f"out{k}.yaml"
            src.write_text(text)
            written = design_damping_file(str(src), str(out), choice or GainChoice())
            cache[key] = (written.to_json(), out)
        return cache[key]

    return design


def _chain(n: int) -> tuple[np.ndarray, np.ndarray]:
    return np.eye(n, k=1), np.eye(n)[:, [-1]]


def test_report_example_reproduces_the_reports_controller(designs) -> None:
    data, out = designs(REPORT)
    # LQR with Q = R = 1 on ξ' = u: the Riccati equation 1 − X² = 0 gives K = X = 1,
    # and −2P̄ + 1 = 0 gives P̄ = 1/2 (closed forms).
    assert data["K"] == [1.0]
    assert data["P"] == [[0.5]]
    # φ = α1 + α2|y| with α1 = sup|d1² + d2| = 2, α2 = 2 sup|d1| = 2 (the report's bounds)
    y = sp.Symbol("y", real=True)
    phi = parse_expression(str(data["phi"]), Namespace({"y": y}))
    assert sp.simplify(phi - (1 + sp.Rational(1, 10**9)) * (2 + 2 * sp.Abs(y))) == 0
    assert "sign(0.5*y - 0.5*r)" in str(data["controller"])


@pytest.mark.parametrize("poles", [(-1.0, -2.0), (-1 + 2j, -1 - 2j), (-3.0, -3.0)])
def test_pole_placement_gives_the_requested_poles(designs, poles) -> None:
    data, _ = designs(SECOND, GainChoice(poles=tuple(complex(p) for p in poles)))
    A, B = _chain(2)
    K = np.array(data["K"]).reshape(1, -1)
    eig = np.sort_complex(np.linalg.eigvals(A - B @ K))
    want = np.sort_complex(np.array(poles))
    if len(set(poles)) == len(poles):
        np.testing.assert_allclose(eig, want, rtol=1e-9, atol=1e-9)
    else:  # a double pole: compare the characteristic polynomials
        np.testing.assert_allclose(np.poly(A - B @ K), np.poly(want).real, rtol=1e-9)
    P_ref = scipy.linalg.solve_continuous_lyapunov((A - B @ K).T, -np.eye(2))
    np.testing.assert_allclose(data["P"], P_ref, rtol=1e-9)


def test_lqr_gain_agrees_with_the_riccati_equation(designs) -> None:
    data, _ = designs(THIRD, GainChoice(lqr_q=(2.0, 1.0, 1.0), lqr_r=0.5))
    A, B = _chain(3)
    X = scipy.linalg.solve_continuous_are(A, B, np.diag([2.0, 1, 1]), np.array([[0.5]]))
    np.testing.assert_allclose(data["K"], (B.T @ X / 0.5).ravel(), rtol=1e-9)


def _hand_delta(name: str, x: np.ndarray, d: np.ndarray, K: np.ndarray, r: float
                ) -> np.ndarray:
    """Δ = (α_d + Kξ)/β_d − (α + Kξ)/β, written from each plant by hand."""
    if name == "report":
        (y,), (d1, d2) = x, d
        return (y + d1) ** 2 + d2 - y ** 2
    if name == "second":
        (x1, _x2), (d1, u1) = x, d
        return ((x1 + d1) ** 2 - x1 ** 2) / (1 + x1 ** 2) + u1
    x1, x2, x3 = x
    d1, d2, _d3 = d
    kxi = K[0] * (x1 - r) + K[1] * x2 + K[2] * x3
    nominal = (np.tanh(x1) * x3 + x1 * x2 + kxi) / (2 + x2 ** 2)
    return (np.tanh(x1 + d1) * x3 + x1 * x2 + kxi) / (2 + (x2 + d2) ** 2) - nominal


CASES = [("report", REPORT, 1.0, ["d1", "d2"]), ("second", SECOND, 1.0, ["d1", "u1"]),
         ("third", THIRD, 0.5, ["d1", "d2", "d3"])]


@pytest.mark.parametrize(("name", "text", "r", "channels"), CASES, ids=[c[0] for c in CASES])
def test_phi_bounds_the_hand_written_mismatch(designs, name, text, r, channels) -> None:
    data, out = designs(text)
    system = build_system(load_spec_file(out))
    states = [s.name for s in system.plant.states]
    symbols = {n: sp.Symbol(n, real=True) for n in states}
    phi_fn = sp.lambdify(list(symbols.values()) + [sp.Symbol("r", real=True)],
                         parse_expression(str(data["phi"]), Namespace(
                             {**symbols, "r": sp.Symbol("r", real=True)})), "numpy")
    bounds = {c.name: c.bound[0] for c in system.channels if not c.absent}
    gamma = np.array([bounds[c] for c in channels])
    rng = np.random.default_rng(12)
    n = len(states)
    x = rng.standard_normal((n, 3000)) * np.logspace(-2, 2, 3000)
    x[0] += r
    vertices = rng.choice([-1.0, 1.0], size=(len(gamma), 3000))
    inside = rng.uniform(-1, 1, size=(len(gamma), 3000))
    K = np.array(data["K"])
    for d in (vertices * gamma[:, None], inside * gamma[:, None]):
        delta = _hand_delta(name, x, d, K, r)
        phi = np.broadcast_to(phi_fn(*x, r), delta.shape)
        assert np.all(np.abs(delta) <= phi * (1 + 1e-12) + 1e-12)
    # and the bound is not vacuous: at a vertex it is within a factor 2 of |Δ| somewhere
    delta = _hand_delta(name, x, vertices * gamma[:, None], K, r)
    assert np.max(np.abs(delta) / phi_fn(*x, r)) > 0.5


@pytest.mark.parametrize(("name", "text", "r", "channels"), CASES, ids=[c[0] for c in CASES])
def test_lyapunov_function_decreases_on_the_designed_loop(designs, name, text, r,
                                                          channels) -> None:
    """V = ξᵀP̄ξ: V̇ ≤ −ξᵀQξ + 2ξᵀP̄d₄ at random states and admissible disturbances, on the
    loop the spec builder assembles from the written spec (δ = 1)."""
    data, out = designs(text)
    system = build_system(load_spec_file(out))
    loop = system.loop
    n = len(system.plant.states)
    A, B = _chain(n)
    K = np.array(data["K"]).reshape(1, -1)
    P = scipy.linalg.solve_continuous_lyapunov((A - B @ K).T, -np.eye(n))
    rng = np.random.default_rng(3)
    N = 4000
    xi = rng.standard_normal((N, n)) * np.logspace(-2, 1.5, N)[:, None]
    x = xi.copy()
    x[:, 0] += r
    bound = np.asarray(loop.w_bound, dtype=float)
    w = rng.choice([-1.0, 1.0], size=(N, len(bound))) * bound
    w[: N // 2] *= rng.uniform(-1, 1, size=(N // 2, len(bound)))
    xdot = loop.f(0.0, x, w)
    vdot = 2 * np.einsum("ni,ij,nj->n", xi, P, xdot)
    d4 = np.zeros((N, n))
    if name == "third":
        d4[:, 1] = w[:, loop.w_names.index("d3")]
    q = np.einsum("ni,ni->n", xi, xi)
    allowed = -q + 2 * np.einsum("ni,ij,nj->n", xi, P, d4)
    # the design's Q differs from I by the 12-digit rounding of K and P̄ (about 1e-11)
    assert np.all(vdot <= allowed + 1e-9 * (1 + q))
    # and the damping term is what makes it hold: without it (δ = 0) V̇ exceeds the bound
    undamped = build_system(load_spec_file(out), {"delta": 0.0}).loop.f(0.0, x, w)
    assert np.any(2 * np.einsum("ni,ij,nj->n", xi, P, undamped) > allowed + 1e-3 * (1 + q))


def test_magnitude_bound_rules_hold_on_samples() -> None:
    x, d, e = sp.symbols("x d e", real=True)
    box = {d: sp.Rational(1, 2), e: sp.Integer(2)}
    cases = [(x + d) ** 3 - x ** 3, sp.sin(x * d) * e, sp.tanh(x + d) - sp.tanh(x),
             (x * e + d) / (3 + (x + d) ** 2), sp.Abs(x - d) - sp.Abs(x), sp.Min(x, d) * e]
    rng = np.random.default_rng(0)
    xs = rng.standard_normal(2000) * 10
    ds = rng.uniform(-0.5, 0.5, 2000)
    es = rng.choice([-2.0, 2.0], 2000)
    for expr in cases:
        bound = sp.lambdify(x, magnitude_bound(expr, box), "numpy")(xs)
        value = sp.lambdify((x, d, e), expr, "numpy")(xs, ds, es)
        assert np.all(np.abs(value) <= bound + 1e-12), expr


def test_bound_refuses_what_no_rule_covers() -> None:
    x, d = sp.symbols("x d", real=True)
    with pytest.raises(NoBound):
        magnitude_bound(sp.exp(d) * x, {d: sp.Integer(1)})
    with pytest.raises(NoBound):  # x + d can vanish: no positive lower bound
        lower_bound(1 + x + d, {d: sp.Integer(1)})
    assert lower_bound(1 + (x + d) ** 2, {d: sp.Integer(1)}) == 1
