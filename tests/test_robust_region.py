"""The robust_region certificate through the CLI, against independent truth: the roots of
the scalar cubic's worst cases (numpy.roots) and solve_ivp (rtol 1e-10) from the claimed
sets under bang-bang and constant vertex disturbances (tests/soundness/oracles.py)."""

from __future__ import annotations

import math
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from tests.soundness import oracles
from tests.test_certify import _certify, _result


def _spec(tmp_path: Path, name: str, states: str, dynamics: str, bound: float,
          certificates: str = "[robust_region]") -> Path:
    path = tmp_path / f"{name}.yaml"
    path.write_text(f"nlverify: 1\nname: {name}\nplant:\n  states: {{{states}}}\n"
                    f"  inputs: [u]\n  outputs: {{y: x1}}\n  dynamics: {{{dynamics}}}\n"
                    f"controller: {{map: \"0\"}}\ndisturbances: {{d: {{bound: {bound}}}}}\n"
                    f"checks: {{lyapunov: {{certificates: {certificates}}}}}\n")
    return path


def _cubic(tmp_path: Path, bound: float, certificates: str = "[robust_region]") -> Path:
    return _spec(tmp_path, "cubic", "x1: 0", 'x1: "-x1 + x1**3 + u + d"', bound, certificates)


@pytest.mark.parametrize("bound", [0.1, 0.25])
def test_cubic_robust_region_is_within_5_percent_of_the_true_one(run_cli, tmp_path, bound):
    """x' = −x + x³ + d, |d| ≤ b. The worst case at x > 0 is d = b: x' = x³ − x + b, whose
    positive roots r_in < r_out bound the truth: [−r_out, r_out] is the largest robustly
    invariant interval (x' = 0 at r_out under d = b, so no larger one is) and [−r_in, r_in]
    the smallest attracting one (d = b holds x at r_in). The loop is odd in (x, d), so the
    same holds at x < 0."""
    code, data = _certify(run_cli, _cubic(tmp_path, bound))
    result = _result(data, "robust_region")
    assert result["verdict"] == "proved", result["summary"]
    roots = sorted(r.real for r in np.roots([1, 0, -1, bound]) if abs(r.imag) < 1e-12)
    r_in, r_out = roots[1], roots[2]  # the roots are −r, r_in, r_out with r > r_out
    metrics = result["metrics"]
    x_out, x_in = math.sqrt(metrics["level_out"]), math.sqrt(metrics["level_in"])
    # sound: {V <= c_out} strictly inside the largest invariant set, {V <= c_in} contains
    # the attracting one; tight: within 5 % of each (V = x², P normalized to 1)
    assert 0.95 * r_out <= x_out < r_out
    assert r_in < x_in <= 1.05 * r_in
    # the boxes are the sets rounded outward (within a few ulps)
    assert metrics["x1_out_max"] == pytest.approx(x_out, rel=1e-12)
    assert metrics["x1_out_min"] == pytest.approx(-x_out, rel=1e-12)
    assert metrics["x1_in_max"] == pytest.approx(x_in, rel=1e-12)
    assert metrics["y_out_max"] == pytest.approx(x_out, rel=1e-12)
    assert result["evidence"]["level"] == metrics["level_out"]
    assert code == 0


def test_the_exact_recheck_holds_the_multipliers(run_cli, tmp_path):
    """Each vertex program's identity −V' − εV = σ₀ + Σ σ_k g_k, rebuilt from the
    evidence's multipliers (rounded to doubles for JSON), holds to their rounding."""
    _, data = _certify(run_cli, _cubic(tmp_path, 0.1))
    evidence = _result(data, "robust_region")["evidence"]
    x = sp.Symbol("x")
    eps = Fraction(evidence["margins"]["epsilon"])
    c_out, c_in = Fraction(evidence["level"]), Fraction(evidence["bounds"]["level_in"])
    programs = evidence["rechecked"]["program_pieces"]
    multipliers = evidence["rechecked"]["multipliers"]
    assert len(programs) == len(multipliers) == 2  # the vertices d = ±0.1
    for program, sigmas in zip(programs, multipliers, strict=True):
        d = sp.Rational(program["piece"].split("= ")[1]).limit_denominator(100)
        vdot = 2 * x * (-x + x**3 + d)
        target = -vdot - sp.Rational(eps) * x**2
        g = {"sigma0": 1, "V - c_in": x**2 - sp.Rational(c_in),
             "c_out - V": sp.Rational(c_out) - x**2,
             "(V - c_in) (c_out - V)": (x**2 - sp.Rational(c_in)) * (sp.Rational(c_out) - x**2)}
        total = sum(sum(sp.Float(c) * x ** int(m) for m, c in sigma.items()) * g[name]
                    for name, sigma in sigmas.items())
        residual = sp.Poly(sp.expand(target - total), x)
        # the levels in the evidence are the exact ones rounded to doubles (1e-16 relative)
        assert max(abs(float(c)) for c in residual.all_coeffs()) < 1e-9


def test_by_default_only_where_the_ultimate_bound_is_not_proved(run_cli, tmp_path):
    """The cubic has no global ultimate bound, so robust_region is sought by default; the
    linear x' = −x + d has one, and robust_region is then not sought."""
    _, data = _certify(run_cli, _cubic(tmp_path, 0.1, "null"))
    targets = {c["target"]: c["verdict"] for c in data["checks"]}
    assert targets["ultimate_bound"] == "inconclusive" and targets["robust_region"] == "proved"
    linear = _spec(tmp_path, "linear", "x1: 0", 'x1: "-x1 + u + d"', 0.5, "null")
    _, data = _certify(run_cli, linear)
    targets = {c["target"]: c["verdict"] for c in data["checks"]}
    assert targets["ultimate_bound"] == "proved" and "robust_region" not in targets


def test_too_large_a_disturbance_is_inconclusive(run_cli, tmp_path):
    """For b > 2/(3√3) ≈ 0.385, x³ − x + b has no positive root: d = b drives every x > 0
    up and no robust region exists; the certificate must not claim one."""
    code, data = _certify(run_cli, _cubic(tmp_path, 0.5))
    result = _result(data, "robust_region")
    assert result["verdict"] == "inconclusive" and "no robust region" in result["summary"]
    assert code == 3


@pytest.mark.parametrize("kink", [0.0, 0.25])
def test_two_state_loop_sets_hold_under_worst_case_disturbances(run_cli, tmp_path, kink):
    """x1' = x2, x2' = −x1 − x2 − k|x1| + x1³ + d, |d| ≤ 0.1: locally stable (saddles near
    x1 = ±1); with k > 0 x* is a kink, where V comes from one P for both pieces. From
    {V = c_out} and {V = c_in}, under bang-bang and constant ±0.1 disturbances,
    V(t) <= max(c_in, V(0) e^(−εt)) (solve_ivp, rtol 1e-10), and every solution is in
    {V <= c_in} by t = 30: the true loop decays at about e^(−t/2) to its attracting set."""
    path = _spec(tmp_path, "duffing", "x1: 0, x2: 0",
                 f'x1: "x2", x2: "-x1 - x2 - {kink}*abs(x1) + x1**3 + u + d"', 0.1)
    code, data = _certify(run_cli, path)
    result = _result(data, "robust_region")
    assert result["verdict"] == "proved", result["summary"]
    evidence = result["evidence"]
    P, center = np.array(evidence["P"]), np.array(evidence["center"])
    c_out, c_in = evidence["level"], evidence["bounds"]["level_in"]
    assert 0 < c_in < c_out
    x1, x2, d = sp.symbols("x1 x2 d", real=True)
    loop = oracles.Loop.from_sympy([x2, -x1 - x2 - sp.Rational(kink) * sp.Abs(x1) + x1**3 + d],
                                   [x1, x2], [d], [0.1])
    assert oracles.robust_region_refutes(loop, P, center, c_out, c_in,
                                         evidence["margins"]["epsilon"], horizon=30.0,
                                         enter_by=30.0) is None
    # the boxes of the states contain the sets: |x_i| <= sqrt(c (P^-1)_ii)
    inverse = np.linalg.inv(P)
    for i, name in enumerate(["x1", "x2"]):
        for which, c in (("out", c_out), ("in", c_in)):
            half = math.sqrt(c * inverse[i, i])
            assert result["metrics"][f"{name}_{which}_max"] == pytest.approx(half, rel=1e-9)
    # the invariant set is a good part of the true one: the saddle (1, 0) bounds it
    assert math.sqrt(c_out * inverse[0, 0]) > 0.5
    assert code == 0


def test_a_region_box_caps_the_invariant_set(tmp_path):
    """robust_levels with a region box (a model valid only there): {V <= c_out} must lie in
    it, so for x' = −x + x³ + d (|d| <= 0.1) in x in [−0.4, 0.6], c_out = 0.4² (the nearer
    face; the true set reaches 0.9456) up to the bisection's tolerance, and an x* outside
    the box gives no certificate."""
    from nlverify.certify.loop import certification_loop
    from nlverify.certify.robust import robust_levels
    from nlverify.pipeline import prepare

    cert_loop = certification_loop(prepare(str(_cubic(tmp_path, 0.1))).system)
    P = [[Fraction(1)]]
    cert = robust_levels(cert_loop, P, epsilon=1e-3, max_level=1e4, tolerance=1e-3,
                         region={"x1": (Fraction(-2, 5), Fraction(3, 5))})
    assert cert.outer.level is not None and cert.inner is not None
    assert Fraction(4, 25) * (1 - Fraction(2, 1000)) <= cert.outer.level <= Fraction(4, 25)
    assert math.sqrt(cert.inner) > 0.101  # still holds the attracting interval
    away = robust_levels(cert_loop, P, epsilon=1e-3, max_level=1e4, tolerance=1e-3,
                         region={"x1": (Fraction(1, 5), Fraction(3, 5))})
    assert away.outer.level is None and "not inside the region" in away.outer.reason


def test_the_oracle_refutes_planted_false_regions():
    """An attracting level below the truth, an invariant level beyond it."""
    x, d = sp.symbols("x1 d1", real=True)
    loop = oracles.Loop.from_sympy([-x + x**3 + d], [x], [d], [0.1])
    P, centre = np.eye(1), np.zeros(1)
    assert oracles.robust_region_refutes(loop, P, centre, 0.85, 0.0105, 1e-3,
                                         enter_by=6.0) is None
    assert oracles.robust_region_refutes(loop, P, centre, 0.85, 0.009, 1e-3) is not None
    assert oracles.robust_region_refutes(loop, P, centre, 0.92, 0.0105, 1e-3) is not None
