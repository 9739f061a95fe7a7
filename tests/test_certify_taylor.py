"""Regions of attraction of non-polynomial loops through their Taylor models, via the CLI.

Truth, computed independently of the tool: the true loops written here in numpy (sin,
tanh), solve_ivp (rtol 1e-10) from points on the claimed set's boundary must converge to
x*, V' of the true loop at random points of the set must be negative, and the set must
lie inside the region the tool names (where its model holds) and miss the loop's other
equilibria (which no region of attraction of x* holds).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

PENDULUM = """
parameters: {g_hat: 4.9}
plant:
  states: {th: 0.3, om: 0}
  inputs: [u]
  outputs: {y: th, v: om}
  parameters: {g: 9.81, l: 1.0}
  dynamics: {th: "om", om: "-(g/l)*sin(th) + u"}
controller:
  map: "(g_hat/l)*sin(y) - 1*y - 1*v"   # feedback linearization with g_hat != g
checks:
  lyapunov: {certificates: [region_of_attraction], region: {th: [-4, 4], om: [-4, 4]}}
"""

# Appendix A's certainty-equivalence linearizing law for x1' = x2 + theta f(x1), x2' = x3,
# x3' = u with the report's f = -tanh(alpha s) (alpha = 2), theta_hat != theta, all states
# measured: u = v - theta_hat G1~(Phi_hat(x)), v = -(8, 12, 6) Phi_hat(x) (poles -2).
APPENDIX_A_TANH = """
parameters: {theta_hat: 1.2}
plant:
  states: {x1: 0.1, x2: 0, x3: 0}
  inputs: [u]
  outputs: {y: x1, y2: x2, y3: x3}
  parameters: {theta: 1.0}
  functions: {f: "-tanh(2*s)"}
  dynamics: {x1: "x2 + theta*f(x1)", x2: "x3", x3: "u"}
controller:
  map: >-
    -8*y - 12*(y2 + theta_hat*f(y))
    - 6*(y3 + theta_hat*diff(f(y), y)*(y2 + theta_hat*f(y)))
    - theta_hat*(diff(f(y), y, 2)*(y2 + theta_hat*f(y))**2
                 + diff(f(y), y)*(y3 + theta_hat*diff(f(y), y)*(y2 + theta_hat*f(y))))
checks:
  lyapunov:
    certificates: [region_of_attraction]
    region: {x1: [-0.5, 0.5], x2: [-0.5, 0.5], x3: [-0.5, 0.5]}
    tolerance: 0.05
"""


def _pendulum(x: np.ndarray) -> np.ndarray:
    th, om = x
    return np.array([om, -9.81 * np.sin(th) + 4.9 * np.sin(th) - th - om])


def _appendix_a(x: np.ndarray) -> np.ndarray:
    x1, x2, x3 = x
    theta, th_hat = 1.0, 1.2

    def f(s: float) -> float:
        return -np.tanh(2 * s)

    def df(s: float) -> float:
        return -2 * (1 - np.tanh(2 * s) ** 2)

    def d2f(s: float) -> float:
        return 8 * np.tanh(2 * s) * (1 - np.tanh(2 * s) ** 2)

    xi2 = x2 + th_hat * f(x1)
    xi3 = x3 + th_hat * df(x1) * xi2
    u = -8 * x1 - 12 * xi2 - 6 * xi3 - th_hat * (d2f(x1) * xi2 ** 2 + df(x1) * xi3)
    return np.array([x2 + theta * f(x1), x3, u])


def _certified(run_cli, tmp_path: Path, name: str, body: str) -> dict:
    path = tmp_path / f"{name}.yaml"
    path.write_text(f"nlverify: 1\nname: {name}\n{body}")
    code, out, err = run_cli("certify", str(path), "--json", "--no-store")
    assert code in (0, 1, 3), err
    data = json.loads(out)
    return next(c for c in data["checks"] if c["target"] == "region_of_attraction") | next(
        c for c in data["certificates"] if c["target"] == "region_of_attraction")


def _scalar(rhs: str, options: str) -> str:
    """The spec body of x' = rhs + u with u = 0, seeking the region of attraction."""
    return ("plant:\n  states: {x: 0.1}\n  inputs: [u]\n  outputs: {y: x}\n"
            f"  dynamics: {{x: \"{rhs} + u\"}}\ncontroller: {{gain: 0}}\n"
            f"checks:\n  lyapunov: {{certificates: [region_of_attraction]{options}}}\n")


def _boundary(P: np.ndarray, level: float, count: int, seed: int) -> np.ndarray:
    """Points on {xᵀPx = level}: the axes, P's eigenvectors and random directions."""
    n = len(P)
    rng = np.random.default_rng(seed)
    dirs = np.vstack([np.eye(n), -np.eye(n), np.linalg.eigh(P)[1].T,
                      rng.standard_normal((count, n))])
    return np.array([d * np.sqrt(level / (d @ P @ d)) for d in dirs])


def _refute(f, result: dict, horizon: float) -> None:
    """The independent checks of the module docstring (x* = 0 in both loops)."""
    ev = result["evidence"]
    P, level = np.array(ev["P"]), float(ev["level"])
    n = len(P)
    # inside the Taylor region: the set's bounding box sqrt(c (P^-1)_ii)
    region = ev["rechecked"]["taylor_region"]
    half = np.sqrt(level * np.diag(np.linalg.inv(P)))
    for i, name in enumerate(ev["states"]):
        assert region[name][0] <= -half[i] and half[i] <= region[name][1]
    # V' < 0 on the set (random points, radii from 0.05 to 1 of the boundary)
    rng = np.random.default_rng(1)
    for _ in range(400):
        d = rng.standard_normal(n)
        x = d * np.sqrt(level / (d @ P @ d)) * rng.uniform(0.05, 1.0)
        assert 2 * x @ P @ f(x) < 0, x
    # from the boundary: V never above c (1e-9 relative), and the solution reaches x*
    for x0 in _boundary(P, level, 8, seed=2):
        sol = solve_ivp(lambda t, x: f(x), (0, horizon), x0, rtol=1e-10, atol=1e-12,
                        dense_output=True)
        assert sol.success
        v = np.einsum("ik,ij,jk->k", sol.y, P, sol.y)
        assert v.max() <= level * (1 + 1e-9), x0
        assert np.linalg.norm(sol.y[:, -1]) < 1e-4 * max(1.0, np.linalg.norm(x0)), x0


def test_pendulum_under_mismatched_feedback_linearization(run_cli, tmp_path):
    # th'' = -(g - g_hat) sin th - th - th': the sin term stays; other equilibria at
    # th + 4.91 sin th = 0 (th = ±4.2 and ±4.8) bound the true region of attraction
    result = _certified(run_cli, tmp_path, "pendulum-fl", PENDULUM)
    assert result["verdict"] == "proved", result["summary"]
    assert "Taylor model of degree 3" in result["summary"]
    _refute(_pendulum, result, horizon=60.0)
    P, level = np.array(result["evidence"]["P"]), float(result["evidence"]["level"])
    saddle = brentq(lambda t: t + 4.91 * np.sin(t), 3.5, 4.49)
    assert np.array([saddle, 0]) @ P @ np.array([saddle, 0]) > level
    # not a trivial set: th(0) up to 1.4 with om(0) = 0 (measured 1.43 with the default
    # tolerance; the largest ellipse of this V is limited by the remainder on R/2)
    region = result["evidence"]["region"]
    assert region["th"][1] > 1.0 and region["th"][0] < -1.0


@pytest.mark.slow
def test_appendix_a_tanh_design_gets_a_region_of_attraction(run_cli, tmp_path):
    result = _certified(run_cli, tmp_path, "appendixA-tanh", APPENDIX_A_TANH)
    assert result["verdict"] == "proved", result["summary"]
    assert result["evidence"]["rechecked"]["remainders"]  # tanh enters through remainders
    _refute(_appendix_a, result, horizon=30.0)


def test_a_function_undefined_on_part_of_the_region_shrinks_it(run_cli, tmp_path):
    # x' = -x + (sqrt(1 + x) - 1)/2: sqrt is undefined below x = -1 and its derivatives
    # unbounded at -1, so [-2, 2] and [-1, 1] have no model; [-0.5, 0.5] has one
    body = _scalar("-x + (sqrt(1 + x) - 1)/2", ", region: {x: [-2, 2]}")
    result = _certified(run_cli, tmp_path, "sqrt-loop", body)
    assert result["verdict"] == "proved", result["summary"]
    assert result["evidence"]["rechecked"]["taylor_region"]["x"][0] > -1

    def f(x: np.ndarray) -> np.ndarray:
        return -x + (np.sqrt(1 + x) - 1) / 2
    _refute(f, result, horizon=40.0)


def test_a_kink_beside_a_non_polynomial_function_is_not_modelled(run_cli, tmp_path):
    path = tmp_path / "kinked.yaml"
    path.write_text("nlverify: 1\nname: kinked\n" + _scalar("-x - sin(x)*abs(x)", ""))
    code, out, err = run_cli("certify", str(path), "--json", "--no-store")
    data = json.loads(out)
    assert not data["certificates"]
    (skipped,) = data["skipped"]
    assert "a smooth one for its Taylor model" in skipped["reason"]


def test_schema_lists_the_taylor_degree(run_cli):
    code, out, _ = run_cli("schema")
    assert code == 0
    schema = json.loads(out)
    found = [d["properties"]["taylor_degree"] for d in schema.get("$defs", {}).values()
             if "taylor_degree" in d.get("properties", {})]
    assert found and found[0]["default"] == 3 and found[0]["maximum"] == 6


def test_a_scalar_loop_gets_nearly_its_whole_region_of_attraction(run_cli, tmp_path):
    # x' = -x + 3x(1 - cos x) = x(2 - 3 cos x): the region of attraction of 0 is exactly
    # |x| < acos(2/3) = 0.8411 (the next equilibria); measured: 0.8164 (97 %)
    body = _scalar("-x + 3*x*(1 - cos(x))", ", region: {x: [-2, 2]}")
    result = _certified(run_cli, tmp_path, "cos-loop", body)
    assert result["verdict"] == "proved", result["summary"]
    lo, hi = result["evidence"]["region"]["x"]
    edge = np.arccos(2 / 3)
    assert -edge < lo < -0.95 * edge and 0.95 * edge < hi < edge
