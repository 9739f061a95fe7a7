"""The polytope certificate never proves what is false: parameters that do not enter
affinely (one and two of them), states boxes over non-polynomial Jacobians (sin, abs, a
division), kinks at the equilibrium. Each case is judged by a truth computed apart: exact
eigenvalues (sympy) of the Jacobian at an interior point where the claim fails, or, where
the certificate proves, the certificate's own P checked against the exact Jacobians on a
dense grid of the box."""

from __future__ import annotations

import itertools
import json
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from nlverify.certify.contraction import box_rate

P_, Q_ = sp.symbols("p q", real=True)
X1, X2 = sp.symbols("x1 x2", real=True)


def _spec(tmp_path: Path, name: str, dynamics: str, law: str, box: str) -> Path:
    """x1' = x2, x2' = DYNAMICS with u = LAW (a function of y = x1 and x2), parameters p, q."""
    path = tmp_path / f"{name}.yaml"
    path.write_text(
        f"nlverify: 1\nname: {name}\nparameters: {{p: 0, q: 0}}\n"
        "plant:\n  states: {x1: 0, x2: 0}\n  inputs: [u]\n  outputs: {y: x1, x2: x2}\n"
        f"  dynamics: {{x1: x2, x2: \"{dynamics}\"}}\n"
        f"controller: {{map: \"{law}\"}}\n"
        f"checks: {{lyapunov: {{certificates: [polytope], polytope: {box}}}}}\n")
    return path


def _polytope(run_cli, path: Path) -> dict:
    code, out, err = run_cli("certify", str(path), "--json", "--no-store")
    assert code in (0, 3), err  # proved or inconclusive, never an internal error (exit 4)
    data = json.loads(out)
    check = next(c for c in data["checks"] if c["target"] == "polytope")
    evidence = next(c for c in data["certificates"] if c["target"] == "polytope")
    return check | {"evidence": evidence["evidence"]}


def _hurwitz_exactly(J: sp.Matrix) -> bool:
    """All eigenvalues in the open left half-plane, from the exact characteristic
    polynomial (2 × 2: trace < 0 and determinant > 0)."""
    assert J.shape == (2, 2)
    return bool(J.trace() < 0 and J.det() > 0)


def _companion(a: sp.Expr, b: sp.Expr | int = 1) -> sp.Matrix:
    """The Jacobian of x1' = x2, x2' = −a x1 − b x2 (a, b free of the states)."""
    return sp.Matrix([[0, 1], [-a, -b]])


def _holds_on_grid(P: list[list[float]], rate: float, J: sp.Matrix,
                   box: dict[sp.Symbol, tuple[float, float]], points: int = 21) -> bool:
    """JᵀP + PJ + 2·rate·P ⪯ 0 at every grid point of the box (the certificate's claim,
    checked on the exact Jacobian evaluated in floats)."""
    p = np.array(P)
    f = sp.lambdify(list(box), J, "numpy")
    for values in itertools.product(*(np.linspace(lo, hi, points) for lo, hi in box.values())):
        a = np.array(f(*values), dtype=float)
        lmi = a.T @ p + p @ a + 2 * rate * p
        if np.max(np.linalg.eigvalsh(lmi)) > 1e-9:
            return False
    return True


# --- parameters that do not enter affinely ---------------------------------------------------

def test_one_cubic_parameter_with_stable_vertices_is_not_proved(run_cli, tmp_path) -> None:
    # a(p) = 1/5 + p³ − p: the vertices p = ±1 and the midpoint (the old test's "average")
    # all give a = 1/5, but a < 0 at p = 1/√3, where the loop has a real unstable pole
    a = sp.Rational(1, 5) + P_ ** 3 - P_
    for p in (-1, 0, 1):
        assert _hurwitz_exactly(_companion(a.subs(P_, p)))
    interior = _companion(a.subs(P_, 1 / sp.sqrt(3)))
    assert not _hurwitz_exactly(interior)
    assert max(sp.re(e) for e in interior.eigenvals()) > 0
    result = _polytope(run_cli, _spec(tmp_path, "cubic", "u", "-(0.2 + p**3 - p)*y - x2",
                                      "{parameters: {p: [-1, 1]}}"))
    assert result["verdict"] == "inconclusive"
    assert "not identically 0" in result["summary"]


def test_two_parameters_with_stable_vertices_and_an_unstable_inside(run_cli, tmp_path) -> None:
    # a(p, q) = 1/20 + (p³ − p)(q³ − q) is 1/20 at every vertex, < 0 at (1/√3, −1/√3)
    a = sp.Rational(1, 20) + (P_ ** 3 - P_) * (Q_ ** 3 - Q_)
    for p, q in itertools.product((-1, 1), repeat=2):
        assert _hurwitz_exactly(_companion(a.subs({P_: p, Q_: q})))
    assert not _hurwitz_exactly(_companion(a.subs({P_: 1 / sp.sqrt(3), Q_: -1 / sp.sqrt(3)})))
    result = _polytope(run_cli, _spec(tmp_path, "two", "u",
                                      "-(0.05 + (p**3 - p)*(q**3 - q))*y - x2",
                                      "{parameters: {p: [-1, 1], q: [-1, 1]}}"))
    assert result["verdict"] == "inconclusive"


def test_a_small_unstable_spot_no_subbox_centre_sees_is_not_proved(run_cli, tmp_path) -> None:
    # a(p, q) = (p − 3/10)² + q² − 1/10⁸ < 0 only within 10⁻⁴ of (0.3, 0): the centres of
    # the bisected sub-boxes miss it, the enclosure of the sub-box around it does not
    a = (P_ - sp.Rational(3, 10)) ** 2 + Q_ ** 2 - sp.Rational(1, 10 ** 8)
    assert not _hurwitz_exactly(_companion(a.subs({P_: sp.Rational(3, 10), Q_: 0})))
    result = _polytope(run_cli, _spec(
        tmp_path, "spot", "u", "-((p - 0.3)**2 + q**2 - 0.00000001)*y - x2",
        "{parameters: {p: [-1, 1], q: [-1, 1]}}"))
    assert result["verdict"] == "inconclusive"
    assert "budget" in result["summary"]


@pytest.mark.parametrize("name, law, box, J", [
    ("square", "-(1 + p**2)*y - x2", "{parameters: {p: [-1, 1]}}",
     _companion(1 + P_ ** 2)),
    ("sine", "-(2 + sin(p)*q**2)*y - (1 + q**2/2)*x2",
     "{parameters: {p: [-1, 1], q: [-1, 1]}}",
     _companion(2 + sp.sin(P_) * Q_ ** 2, 1 + Q_ ** 2 / 2)),
])
def test_non_affine_parameters_proved_by_the_enclosure_are_true(run_cli, tmp_path, name, law,
                                                               box, J) -> None:
    result = _polytope(run_cli, _spec(tmp_path, name, "u", law, box))
    assert result["verdict"] == "proved", result["summary"]
    assert "enclosed by arb ball arithmetic" in result["summary"]
    evidence = result["evidence"]
    ranges = {s: (-1.0, 1.0) for s in J.free_symbols}
    assert _holds_on_grid(evidence["P"], evidence["rate"], J, ranges)


def test_an_affine_parameter_still_uses_the_vertices(run_cli, tmp_path) -> None:
    result = _polytope(run_cli, _spec(tmp_path, "affine", "u", "-(1 + p*q)*y - (2 + p)*x2",
                                      "{parameters: {p: [-0.5, 0.5], q: [-1, 1]}}"))
    assert result["verdict"] == "proved"
    assert result["metrics"]["vertices"] == 4
    assert "multi-affine" in result["summary"]


def test_an_equilibrium_that_moves_with_the_parameter_needs_a_states_box(run_cli,
                                                                         tmp_path) -> None:
    # x1* = p: the Jacobian "at x*" for p = 1/2 is not the loop's at its equilibrium for
    # the other p, unless the states have ranges that hold the moving x* (here J is
    # constant, so the states box proves it)
    result = _polytope(run_cli, _spec(tmp_path, "moving", "u + p", "-y - x2",
                                      "{parameters: {p: [0, 1]}}"))
    assert result["verdict"] == "inconclusive"
    assert "moves with the parameters" in result["summary"]
    result = _polytope(run_cli, _spec(tmp_path, "moving-box", "u + p", "-y - x2",
                                      "{parameters: {p: [0, 1]}, "
                                      "states: {x1: [-1, 2], x2: [-1, 1]}}"))
    assert result["verdict"] == "proved"


# --- states boxes over non-polynomial Jacobians ---------------------------------------------

@pytest.mark.parametrize("name, dynamics, law, J", [
    ("pendulum", "-sin(x1) + u", "-x2", _companion(sp.cos(X1))),
    ("abs", "-2*x1 - 0.5*abs(x1) + u", "-x2", None),  # pieces a = 1.5 and 2.5
    ("division", "-x1/(1 + x1**2) + u", "-x2",
     _companion(sp.diff(X1 / (1 + X1 ** 2), X1))),
])
def test_states_box_over_a_non_polynomial_jacobian_is_proved_truthfully(
        run_cli, tmp_path, name, dynamics, law, J) -> None:
    result = _polytope(run_cli, _spec(tmp_path, name, dynamics, law,
                                      "{states: {x1: [-0.5, 0.5]}}"))
    assert result["verdict"] == "proved", result["summary"]
    evidence = result["evidence"]
    if J is None:  # |x1|: the certificate must hold for both pieces' Jacobians
        for a in (sp.Rational(3, 2), sp.Rational(5, 2)):
            assert _holds_on_grid(evidence["P"], evidence["rate"], _companion(a), {})
    else:
        assert _holds_on_grid(evidence["P"], evidence["rate"], J, {X1: (-0.5, 0.5)})


def test_a_states_box_across_a_pole_is_inconclusive_with_the_reason(run_cli, tmp_path) -> None:
    result = _polytope(run_cli, _spec(tmp_path, "pole", "-x1 + 0.1/x1 + u", "-x2",
                                      "{states: {x1: [-1, 1], x2: [-1, 1]}}"))
    assert result["verdict"] == "inconclusive"
    assert "contains 0" in result["summary"]


def test_a_kink_at_the_equilibrium_is_not_averaged(run_cli, tmp_path) -> None:
    # x2' = −x2 + 1.5 max(x2, 0): sympy's Jacobian at x2 = 0 is −1 + 1.5/2 = −1/4 (stable),
    # but the piece x2 > 0 has x2' = x2/2: unstable (and invariant)
    path = tmp_path / "kink.yaml"
    path.write_text(
        "nlverify: 1\nname: kink\nplant:\n  states: {x1: 0, x2: 0}\n  inputs: [u]\n"
        "  outputs: {y: x1, x2: x2}\n"
        "  dynamics: {x1: \"-x1 + u\", x2: \"-x2 + 1.5*max(x2, 0)\"}\n"
        "controller: {map: \"0\"}\n"
        "checks: {lyapunov: {certificates: [polytope], polytope: {states: {x1: [-1, 1]}}}}\n")
    assert sp.diff(-X2 + sp.Rational(3, 2) * sp.Max(X2, 0), X2).subs(X2, 0) == \
        -sp.Rational(1, 4)
    assert not _hurwitz_exactly(sp.Matrix([[-1, 0], [0, sp.Rational(1, 2)]]))
    result = _polytope(run_cli, path)
    assert result["verdict"] == "inconclusive"


def test_a_jump_in_the_box_is_inconclusive(run_cli, tmp_path) -> None:
    result = _polytope(run_cli, _spec(tmp_path, "jump", "-x1 - 0.1*sign(x1) + u", "-x2",
                                      "{states: {x1: [-1, 1]}}"))
    assert result["verdict"] == "inconclusive"
    assert "jumps" in result["summary"]


# --- the enclosure's LMI against exact roots, on random cubic gains ---------------------------

@settings(max_examples=25, deadline=None)
@given(st.lists(st.integers(-6, 6), min_size=4, max_size=4))
def test_box_rate_never_proves_an_unstable_parameter_value(coefficients) -> None:
    # J(p) = [[0, 1], [−a(p), −1]] is Hurwitz exactly when a(p) > 0: a proof over
    # p ∈ [−1, 1] must mean min a > 0 there (exact real roots of a and a')
    a = sum(sp.Rational(c, 4) * P_ ** k for k, c in enumerate(coefficients))
    found = box_rate(_companion(a), {P_: (Fraction(-1), Fraction(1))}, ["x1", "x2"],
                     max_boxes=16)
    if not found.proved:
        return
    poly = sp.Poly(a, P_)
    candidates = [sp.Integer(-1), sp.Integer(1)]
    if poly.degree() > 1:
        candidates += [r for r in sp.real_roots(poly.diff(P_)) if -1 <= r <= 1]
    assert min(a.subs(P_, r) for r in candidates) > 0, a


# --- the contraction certificate on the same enclosures --------------------------------------

def _contraction(run_cli, tmp_path: Path, name: str, dynamics: str) -> dict:
    path = tmp_path / f"{name}.yaml"
    path.write_text(
        f"nlverify: 1\nname: {name}\nplant: {{states: {{x: 0}}, inputs: [u], outputs: {{y: x}},"
        f" dynamics: {{x: \"{dynamics}\"}}}}\ncontroller: {{map: \"0\"}}\n"
        "checks: {lyapunov: {certificates: [contraction], region: {x: [-1, 1]}}}\n")
    code, out, err = run_cli("certify", str(path), "--json", "--no-store")
    assert code in (0, 3), err
    return next(c for c in json.loads(out)["checks"] if c["target"] == "contraction")


def test_contraction_across_a_kink_takes_both_pieces(run_cli, tmp_path) -> None:
    # x' = −x + |x|/2: slopes −3/2 (x < 0) and −1/2 (x > 0), so the rate is 1/2 exactly
    result = _contraction(run_cli, tmp_path, "kinked", "-x + 0.5*abs(x) + u")
    assert result["verdict"] == "proved"
    assert 0.5 * (1 - 1e-6) <= result["metrics"]["rate"] <= 0.5
    # x' = −x + 1.5 max(x, 0): sympy's slope at 0 is −1/4, but for x > 0 it is +1/2 and
    # two trajectories there separate like e^{t/2}
    assert _contraction(run_cli, tmp_path, "averaged", "-x + 1.5*max(x, 0) + u")[
        "verdict"] == "inconclusive"


def test_contraction_across_a_jump_is_inconclusive(run_cli, tmp_path) -> None:
    result = _contraction(run_cli, tmp_path, "jump", "-x - sign(x) + u")
    assert result["verdict"] == "inconclusive"
    assert "jumps" in result["summary"]
