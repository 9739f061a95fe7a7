"""The circle and Popov certificates against independent truths.

* Sector and slope declarations of the function registry against numpy on dense grids.
* Example 15 (x1' = x2 + tanh(x1), x2' = x3, x3' = −Kx in the plant's outputs): proved
  globally; the claimed level set against solve_ivp under bang-bang and constant vertex
  disturbances (tests/soundness/oracles.py), the L2 gain against the H∞ norms of the
  linear loops with tanh replaced by k·x1, k ∈ [0, 1] (a frequency sweep: each is a lower
  bound of the true gain, since k·x1 is in the sector).
* x2' = −x1 − x2 − k sat(x1) + u1: the circle limit of G = 1/(s² + s + 1) from a frequency
  sweep (k < 1/max(−Re G) = 3), the Popov line with q = 1 from the same sweep; circle
  proves k = 2.5 and not k = 10, popov proves k = 10, each claim simulated.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import scipy.signal as signal
import sympy as sp

from nlverify.expr.functions import KNOWN_FUNCTIONS, sector_applications
from tests.soundness import oracles

SPECS = Path(__file__).resolve().parent.parent / "specs"
NUMPY = {"tanh": np.tanh, "atan": np.arctan, "sat": lambda u: np.clip(u, -1.0, 1.0),
         "sin": np.sin, "cos": np.cos, "abs": np.abs}


def _certify(run_cli, path: Path | str, *args: str) -> dict:
    code, out, err = run_cli("certify", str(path), "--json", "--no-store", *args)
    assert code in (0, 1, 3), err
    return json.loads(out)


def _result(data: dict, target: str) -> dict:
    return next(c for c in data["certificates"] if c["target"] == target) | next(
        c for c in data["checks"] if c["target"] == target)


# --- the registry's sectors and slopes -------------------------------------------------------

def test_every_sector_or_slope_is_declared_for_a_reference() -> None:
    declared = {n for n, k in KNOWN_FUNCTIONS.items() if k.sector or k.slope}
    assert declared == set(NUMPY)


@pytest.mark.parametrize("name", sorted(NUMPY))
def test_declared_sector_and_slope_hold_and_are_tight(name: str) -> None:
    known = KNOWN_FUNCTIONS[name]
    u = np.concatenate([-np.logspace(-6, 5, 20001)[::-1], np.logspace(-6, 5, 20001),
                        np.linspace(-30, 30, 600001)])
    u = np.unique(u[u != 0])
    h = NUMPY[name](u)
    if known.sector:
        lo, hi = (float(v) for v in known.sector)
        assert NUMPY[name](np.array([0.0]))[0] == 0.0
        ratio = h / u
        assert ratio.min() >= lo and ratio.max() <= hi
        width = hi - lo
        assert ratio.min() <= lo + 1e-3 * width and ratio.max() >= hi - 1e-3 * width
    if known.slope:
        lo, hi = (float(v) for v in known.slope)
        secant = np.diff(h) / np.diff(u)
        assert secant.min() >= lo - 1e-9 and secant.max() <= hi + 1e-9
        width = hi - lo
        assert secant.min() <= lo + 1e-3 * width and secant.max() >= hi - 1e-3 * width


def test_applications_are_found_with_their_own_argument() -> None:
    x, y = sp.symbols("x y", real=True)
    sat = KNOWN_FUNCTIONS["sat"].build
    found = {(a.function.name, a.argument) for a in
             sector_applications(2 * sp.tanh(x / 3) + sat(x + y) - x + sp.cos(y))}
    # sat(x + y) is Min(Max(x + y, -1), 1), and also sat of Max(x + y, -1): the argument
    # is the smallest one
    assert found == {("tanh", x / 3), ("sat", x + y), ("cos", y)}


# --- Example 15 -------------------------------------------------------------------------------

K15 = np.array([64.0, 48.0, 12.0])
A15 = np.array([[0.0, 1, 0], [0, 0, 1], -K15])
E15 = np.column_stack([[0, 0, 1.0], *(-np.outer([0, 0, 1.0], K15).T)])  # u1, u2_1..3
BOUNDS15 = [0.5, 0.1, 0.1, 0.1]


def _example15_loop() -> oracles.Loop:
    x = sp.symbols("x1:4", real=True)
    w = sp.symbols("u1 u2_1 u2_2 u2_3", real=True)
    u = w[0] - sum(k * (xi + wi) for k, xi, wi in zip((64, 48, 12), x, w[1:], strict=True))
    return oracles.Loop.from_sympy([x[1] + sp.tanh(x[0]), x[2], u], x, w, BOUNDS15)


@pytest.mark.slow
def test_example15_is_proved_globally_through_check(run_cli) -> None:
    code, out, err = run_cli("check", str(SPECS / "example15.yaml"), "--only", "lyapunov",
                             "--json", "--no-store")
    data = json.loads(out)
    verdicts = {c["target"]: c["verdict"] for c in data["checks"]}
    assert verdicts["circle"] == verdicts["popov"] == "proved", out
    assert "globally asymptotically stable" in next(
        c["summary"] for c in data["checks"] if c["target"] == "circle")


def test_example15_circle_bound_and_gain_against_simulation_and_sweep(run_cli) -> None:
    circle = _result(_certify(run_cli, SPECS / "example15.yaml", "--certificate", "circle"),
                     "circle")
    assert circle["verdict"] == "proved", circle["summary"]
    ev = circle["evidence"]
    assert ev["states"] == ["x1", "x2", "x3"]  # the plant's outputs x = M^-1(xp)
    P, level = np.array(ev["P"]), float(ev["level"])
    box = {i: tuple(ev["region"][f"x{i + 1}"]) for i in range(3)}
    # the box is that of the ellipsoid, exactly: half-widths sqrt(c (P^-1)_ii)
    half = np.sqrt(level * np.diag(np.linalg.inv(P)))
    np.testing.assert_allclose([box[i][1] for i in range(3)], half, rtol=1e-9)
    found = oracles.level_set_refutes(_example15_loop(), P, np.zeros(3), level, box=box,
                                      horizon=3.0, hold=0.05)
    assert found is None, found
    # the plant's states' box (xp = M(x)) contains M of the x box's corners
    for k, name in enumerate(("xp1", "xp2", "xp3")):
        lo, hi = ev["region"][name]
        x1, x2, x3 = (np.array([box[i][0], box[i][1]]) for i in range(3))
        t = np.tanh(x1)[:, None, None]
        values = [x1[:, None, None] + 0 * x2[None, :, None], x2[None, :, None] + t,
                  x3[None, None, :] + (1 - t ** 2) * (x2[None, :, None] + t)][k]
        assert lo <= values.min() and values.max() <= hi
    # L2 gain from w to x: at least the H∞ norm of every linear loop in the sector
    gain = circle["metrics"]["l2_gain"]
    lower = max(oracles.hinf_lower(A15 + k * np.outer([1.0, 0, 0], [1.0, 0, 0]), E15)
                for k in np.linspace(0, 1, 11))
    assert lower <= gain <= 1.05 * lower, (lower, gain)  # measured: 7.957 <= 8.220


# --- a saturation beyond the circle criterion's limit --------------------------------------

def _sat_spec(tmp_path: Path, gain: float) -> Path:
    path = tmp_path / f"sat{gain:g}.yaml".replace(".", "_", 1)
    path.write_text(
        f"nlverify: 1\nname: sat_loop\nplant:\n  states: {{x1: 0, x2: 0}}\n  inputs: [u]\n"
        f"  outputs: {{y: x1}}\n  dynamics: {{x1: x2, x2: \"-x1 - x2 + u\"}}\n"
        f"controller: {{map: \"-{gain!r}*sat(y)\"}}\ndisturbances: {{u1: {{bound: 0.5}}}}\n"
        "checks: {lyapunov: {certificates: [circle, popov]}}\n")
    return path


def _G(omega: np.ndarray) -> np.ndarray:
    return signal.freqresp(signal.lti([1.0], [1.0, 1.0, 1.0]), omega)[1]


def _sat_integral(s: np.ndarray) -> np.ndarray:
    """∫₀^s sat."""
    a = np.abs(s)
    return np.where(a <= 1, s ** 2 / 2, a - 0.5)


def test_circle_limit_and_popov_line_by_frequency_sweep() -> None:
    omega = np.concatenate([np.logspace(-3, 3, 200001), [1.0]])
    G = _G(omega)
    limit = 1 / -G.real.min()  # sector [0, k]: 1/k + Re G > 0
    assert limit == pytest.approx(3.0, rel=1e-6)
    # the circle condition Re[(1 + kG)/(1 + 0·G)] > 0 fails at k = 10, holds at 2.5
    assert (1 + 10 * G).real.min() < 0 < (1 + 2.5 * G).real.min()
    # Popov, q = 1: Re G − q ω Im G > −1/k for every k (the left side is 1/|den|² > 0)
    assert (G.real - omega * G.imag).min() > 0


@pytest.mark.parametrize("gain, circle_proves", [(2.5, True), (10.0, False)])
def test_popov_proves_a_saturation_beyond_the_circle_limit(run_cli, tmp_path, gain,
                                                           circle_proves) -> None:
    data = _certify(run_cli, _sat_spec(tmp_path, gain))
    circle, popov = _result(data, "circle"), _result(data, "popov")
    assert (circle["verdict"] == "proved") is circle_proves, circle["summary"]
    assert popov["verdict"] == "proved", popov["summary"]
    if not circle_proves:
        assert "no proof of instability" in circle["summary"]
    x = sp.symbols("x1 x2", real=True)
    w = sp.Symbol("u1", real=True)
    loop = oracles.Loop.from_sympy(
        [x[1], -x[0] - x[1] - gain * sp.Min(sp.Max(x[0], -1), 1) + w], x, [w], [0.5])
    # the L2 gain from u1 to x: at least that of every linear loop k·x1, k in [0, gain]
    # (the largest at k = 0, 1/(s^2 + s + 1): 1.46789); measured within 1e-6 of it
    lower = max(oracles.hinf_lower(np.array([[0, 1.0], [-1 - k, -1]]), np.array([[0], [1.0]]))
                for k in np.linspace(0, gain, 21))
    assert lower <= popov["metrics"]["l2_gain"] <= 1.01 * lower
    ev = popov["evidence"]
    P, level = np.array(ev["P"]), float(ev["level"])
    q = ev["rechecked"]["multipliers"]["q"][0]
    V = lambda X: np.einsum("si,ij,sj->s", X, P, X) + 2 * q * _sat_integral(X[:, 0])  # noqa: E731
    box = ev["region"]
    # starts on {V = c} (scaled along directions) and far out, under bang-bang and
    # constant vertex disturbances: inside stays inside the box, V <= max(V(0), c)
    dirs = np.array([[np.cos(a), np.sin(a)] for a in np.linspace(0, 2 * np.pi, 24,
                                                                  endpoint=False)])
    starts = []
    for d in dirs:
        lo, hi = 0.0, 100.0
        for _ in range(60):
            mid = (lo + hi) / 2
            lo, hi = (mid, hi) if V(mid * d[None, :])[0] < level else (lo, mid)
        starts += [lo * d, 5 * lo * d]
    X0 = np.array(starts)
    for choose in (oracles.bang_bang(loop, P, np.zeros(2)), lambda X: np.full((len(X), 1), 0.5),
                   lambda X: np.full((len(X), 1), -0.5)):
        ts, xs, escaped = oracles._segments(loop, X0, choose, 8.0, 0.05)
        assert not escaped
        v = np.array([V(xt) for xt in xs])  # (T, S)
        assert (v <= np.maximum(v[0], level) * (1 + 1e-6) + 1e-9).all()
        inside = xs[:, ::2, :]
        for i, name in enumerate(("x1", "x2")):
            assert box[name][0] <= inside[..., i].min() and inside[..., i].max() <= box[name][1]
        assert (v[-1] <= level * (1 + 1e-6)).all()  # the far starts have entered too


def test_a_loop_not_of_lure_form_says_why(run_cli, tmp_path) -> None:
    path = tmp_path / "notlure.yaml"
    path.write_text(
        "nlverify: 1\nname: notlure\nplant:\n  states: {x1: 0}\n  inputs: [u]\n"
        "  outputs: {y: x1}\n  dynamics: {x1: \"-x1 + x1*tanh(x1) + u\"}\n"
        "controller: {map: \"0\"}\nchecks: {lyapunov: {certificates: [circle]}}\n")
    data = _certify(run_cli, path)
    assert data["certificates"] == []  # the only certificate asked for does not apply
    (skipped,) = data["skipped"]
    assert "circle: no Lur'e form" in skipped["reason"]
    assert "not of Lur'e form: x1*tanh(x1) - x1" in skipped["reason"]


def test_a_channel_away_from_its_zero_takes_the_slope_as_sector(run_cli, tmp_path) -> None:
    """x' = −2x + sat(x − 1/2): x* = −1/2 (sat at its corner −1); the channel sat(σ) − sat(σ*)
    lies in the slope sector [0, 1], so V' < 0 for every slope in [−2, −1]."""
    path = tmp_path / "shifted.yaml"
    path.write_text(
        "nlverify: 1\nname: shifted\nplant:\n  states: {x1: -0.5}\n  inputs: [u]\n"
        "  outputs: {y: x1}\n  dynamics: {x1: \"-2*x1 + sat(x1 - 0.5) + u\"}\n"
        "controller: {map: \"0\"}\nchecks: {lyapunov: {certificates: [circle]}}\n")
    circle = _result(_certify(run_cli, path), "circle")
    assert circle["verdict"] == "proved", circle["summary"]
    assert circle["evidence"]["center"] == [-0.5]
    (channel,) = circle["evidence"]["rechecked"]["channels"]
    assert channel["shifted"] is True and channel["phi"] == "sat(x1 - 1/2)"
    assert "sat(x1 - 1/2) less its value at x* in sector [0, 1]" in circle["summary"]


def test_spec_functions_and_two_channels(run_cli, tmp_path) -> None:
    """f = 2 tanh(s/3) and the dead zone g = s − sat(s), the spec's own functions: the
    parser inlines them, so the channels are tanh(x1/3) (B = −2) and sat(x2) (B = 1); the
    circle claim is simulated with the true f and g under bang-bang and vertex
    disturbances."""
    path = tmp_path / "two.yaml"
    path.write_text(
        "nlverify: 1\nname: two\nplant:\n  states: {x1: 0, x2: 0}\n  inputs: [u]\n"
        "  outputs: {y: x1}\n  functions: {f: \"2*tanh(s/3)\", g: \"s - sat(s)\"}\n"
        "  dynamics: {x1: x2, x2: \"-2*x1 - 3*x2 - f(x1) - g(x2) + u\"}\n"
        "controller: {map: \"0\"}\ndisturbances: {u1: {bound: 1.0}}\n"
        "checks: {lyapunov: {certificates: [circle]}}\n")
    circle = _result(_certify(run_cli, path), "circle")
    assert circle["verdict"] == "proved", circle["summary"]
    ev = circle["evidence"]
    channels = {c["phi"]: c for c in ev["rechecked"]["channels"]}
    assert set(channels) == {"tanh(x1/3)", "sat(x2)"}
    assert channels["tanh(x1/3)"]["c"] == [1 / 3, 0.0] and channels["sat(x2)"]["c"] == [0, 1]
    x = sp.symbols("x1 x2", real=True)
    w = sp.Symbol("u1", real=True)
    g = x[1] - sp.Min(sp.Max(x[1], -1), 1)
    loop = oracles.Loop.from_sympy(
        [x[1], -2 * x[0] - 3 * x[1] - 2 * sp.tanh(x[0] / 3) - g + w], x, [w], [1.0])
    box = {i: tuple(ev["region"][f"x{i + 1}"]) for i in range(2)}
    found = oracles.level_set_refutes(loop, np.array(ev["P"]), np.zeros(2),
                                      float(ev["level"]), box=box)
    assert found is None, found


def test_a_pendulum_with_other_equilibria_is_not_proved_global(run_cli, tmp_path) -> None:
    """x1'' = −sin(x1) − x1' has the equilibrium x1 = π too, so x* = 0 is not globally
    attractive: neither certificate may prove it (sin's sector [−0.2173, 1] reaches the
    unstable slope). With −x1 added, every slope gives s² + s + 1 + k, k ≥ −0.2173,
    Hurwitz, and x* = 0 is the only equilibrium (x1 + sin(x1) = 0 only at 0): proved."""
    def spec(extra: str) -> Path:
        path = tmp_path / f"pendulum{len(extra)}.yaml"
        path.write_text(
            "nlverify: 1\nname: pendulum\nplant:\n  states: {x1: 0.1, x2: 0}\n  inputs: [u]\n"
            f"  outputs: {{y: x1}}\n  dynamics: {{x1: x2, x2: \"-sin(x1){extra} - x2 + u\"}}\n"
            "controller: {map: \"0\"}\ndisturbances: {u1: {bound: 0.2}}\n"
            "checks: {lyapunov: {certificates: [circle, popov]}}\n")
        return path
    assert np.sin(np.pi) == pytest.approx(0.0, abs=1e-15)  # the other equilibrium
    data = _certify(run_cli, spec(""))
    assert {_result(data, t)["verdict"] for t in ("circle", "popov")} == {"inconclusive"}
    data = _certify(run_cli, spec(" - x1"))
    assert {_result(data, t)["verdict"] for t in ("circle", "popov")} == {"proved"}


def test_without_disturbances_global_asymptotic_stability_alone(run_cli, tmp_path) -> None:
    path = tmp_path / "nominal.yaml"
    path.write_text(_sat_spec(tmp_path, 10.0).read_text().replace(
        "disturbances: {u1: {bound: 0.5}}\n", ""))
    data = _certify(run_cli, path)
    circle, popov = _result(data, "circle"), _result(data, "popov")
    assert circle["verdict"] == "inconclusive"  # beyond the circle limit 3
    assert popov["verdict"] == "proved", popov["summary"]
    assert "V' <= -|x - x*|^2/2" in popov["summary"] and "l2_gain" not in popov["metrics"]
    assert popov["evidence"]["level"] is None
