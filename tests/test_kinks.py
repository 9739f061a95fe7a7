"""Kinks are not smooth (issue 19, class 1): at an equilibrium on a kink of max, min, sat
or abs the linearization looks at every piece active there, and sign() at x* is a jump.

Truths come from mathematics: the pieces' Jacobians and eigenvalues exactly (sympy on
rationals), and scipy ``solve_ivp`` at rtol 1e-10 (atol 1e-14) for divergence and
convergence. Tolerances: LMI rates lie within [exact·(1 − 1e-3), exact] (the bisection's
relative tolerance); a trajectory "leaves" x* when its distance grows from 1e-6 to at
least 0.5, and "converges" when it shrinks by a factor 1e-6 or more; a decay at a
certified rate a is |ξ(T)| ≤ |ξ(0)| e^(−aT) (1 + 1e-3), the slack covering solve_ivp's
global error over seven decades of decay.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

from nlverify.certify.kinds.linearization import linearization
from nlverify.certify.loop import certification_loop
from nlverify.certify.pieces import (
    LocalPiece,
    active_pieces,
    exact_sign,
    invariant_instability,
    jacobian_at,
    near_sign,
    unstable_eigenvalues,
)
from nlverify.errors import ModelError
from nlverify.expr.selection import selection_jacobian
from nlverify.falsify.equilibria import newton_equilibria
from nlverify.model.build import build_system
from nlverify.model.linearize import linearize
from nlverify.model.newton import inverse_of, newton_solver, numeric_inverse
from nlverify.model.stability import stability
from nlverify.model.system import System
from nlverify.spec.load import load_spec_file
from nlverify.verdicts import Verdict

X = sp.Symbol("x", real=True)
SAT = sp.Min(sp.Max(X, -1), 1)  # what the expression language builds for sat(x)


def _spec(tmp_path: Path, name: str, body: str) -> Path:
    path = tmp_path / f"{name}.yaml"
    path.write_text(f"nlverify: 1\nname: {name}\n{body}")
    return path


def _scalar(tmp_path: Path, name: str, law: str, x0: float = 0.0,
            certificates: str = "[linearization]") -> Path:
    """x' = u, u = law(y), y = x."""
    return _spec(tmp_path, name,
                 f"plant:\n  states: {{x: {x0}}}\n  inputs: [u]\n  outputs: {{y: x}}\n"
                 f"  dynamics: {{x: u}}\ncontroller: {{map: \"{law}\"}}\n"
                 f"checks: {{lyapunov: {{certificates: {certificates}}}}}\n")


def _lure(tmp_path: Path, gain: float) -> Path:
    """x1'' + 3 x1' + 2 x1 = −gain·max(x1, 0): the pieces are the gains 0 and ``gain``."""
    return _spec(tmp_path, "lure_kink",
                 "plant:\n  states: {x1: 0, x2: 0}\n  inputs: [u]\n  outputs: {y: x1, v: x2}\n"
                 "  dynamics: {x1: x2, x2: \"-2*x1 - 3*x2 + u\"}\n"
                 f"controller: {{map: \"-{gain!r}*max(y, 0)\"}}\n"
                 "checks: {lyapunov: {certificates: [linearization]}}\n")


def _certify(run_cli, path: Path) -> dict:
    code, out, err = run_cli("certify", str(path), "--json", "--no-store")
    assert code in (0, 1, 3), err
    return json.loads(out)


def _linearization(data: dict) -> dict:
    return next(c for c in data["checks"] if c["target"] == "linearization")


def _system(path: Path) -> System:
    return build_system(load_spec_file(path))


def _distance(f, x_star: np.ndarray, start: np.ndarray, horizon: float) -> np.ndarray:
    sol = solve_ivp(lambda t, x: f(x), (0.0, horizon), start, rtol=1e-10, atol=1e-14)
    assert sol.success
    return np.abs(sol.y - x_star[:, None]).max(axis=0)


# --- the pieces active at a point ---------------------------------------------------------

@pytest.mark.parametrize("expr, point, slopes", [
    (sp.Max(X, -3 * X), 0, {1, -3}),       # max: both arguments tie at 0
    (sp.Min(-X, -2 * X), 0, {-1, -2}),     # min
    (SAT, 1, {1, 0}),                      # sat at its upper corner
    (SAT, -1, {1, 0}),                     # and its lower one
    (sp.Abs(X), 0, {1, -1}),               # abs
    (SAT, 0, {1}),                         # no kink active: the one smooth piece
    (sp.Max(sp.Abs(X), 2 * X), 0, {1, 2, -1}),  # nested: |x| and then max at 0
])
def test_active_pieces_are_the_pieces_meeting_at_the_point(expr, point, slopes):
    local = active_pieces([expr], exact_sign({X: sp.Integer(point)}))
    assert local.known
    found = {jacobian_at(p, [X], {X: point})[0] for p in local.pieces}
    assert found == slopes
    # every piece agrees with the function on its own side (a point inside each piece)
    for piece in local.pieces:
        inside = [s for s in (point - 1e-3, point + 1e-3)
                  if all(float(c.subs(X, s)) > 0 for c in piece.conditions)]
        for s in inside:
            assert float(piece.rhs[0].subs(X, s)) == pytest.approx(float(expr.subs(X, s)))


def test_sign_at_the_point_is_a_jump_and_beyond_the_cap_the_pieces_are_unknown():
    jump = active_pieces([sp.sign(X)], exact_sign({X: sp.Integer(0)}))
    assert not jump.known and jump.jump and "jump of sign(x)" in jump.reason
    # sign away from its zero is a constant piece
    assert active_pieces([sp.sign(X - 1)], exact_sign({X: sp.Integer(0)})).pieces[0].rhs == (-1,)
    y, z = sp.symbols("y z", real=True)
    many = active_pieces([sp.Abs(X) + sp.Abs(y) + sp.Abs(z)],
                         exact_sign({X: 0, y: 0, z: 0}), limit=4)
    assert not many.known and "more than 4" in many.reason


def test_a_numerical_point_near_a_kink_counts_it_as_active_and_balls_decide_the_rest():
    near = active_pieces([sp.Abs(X)], near_sign({X: sp.Rational(1, 10**9)}, 1e-6))
    assert len(near.pieces) == 2
    # tanh(1/3) vs 1/3: arb balls separate them (tanh(1/3) < 1/3), no tie
    third = sp.Rational(1, 3)
    local = active_pieces([sp.Max(sp.tanh(X + third), X + third)], exact_sign({X: 0}))
    assert [p.rhs[0] for p in local.pieces] == [X + third]


def test_selection_jacobian_is_one_pieces_never_sympys_average():
    f = sp.Max(X, -3 * X)
    assert sp.diff(f, X).subs(X, 0) == -1  # sympy: the average of 1 and −3
    assert selection_jacobian([f], [X]).subs(X, 0)[0] in (1, -3)
    assert selection_jacobian([SAT], [X]).subs(X, 1)[0] in (0, 1)
    assert selection_jacobian([sp.Abs(X)], [X]).subs(X, 0)[0] in (1, -1)


def test_instability_needs_the_eigenvector_inside_its_own_piece():
    y = sp.Symbol("y", real=True)
    A = sp.Matrix([[1, 2], [3, -1]])  # eigenvalues ±√7: λ = √7 with v = (1 + √7, 3)/3
    assert unstable_eigenvalues(A) == 1
    inside = invariant_instability(LocalPiece((X, y), (X,), "x >= 0"), A, [X, y])
    assert inside is not None and inside.value == pytest.approx(np.sqrt(7), rel=1e-12)
    v = np.array([1 + np.sqrt(7), 3]) / (1 + np.sqrt(7))
    np.testing.assert_allclose(inside.direction, v, rtol=1e-9)
    # v has x > 0 and y > 0: the cone x >= 0, −y >= 0 contains neither v nor −v
    assert invariant_instability(LocalPiece((X, y), (X, -y), ""), A, [X, y]) is None
    # a complex pair dominant (1 ± 5j): no real strong unstable direction
    spiral = sp.Matrix([[1, 5], [-5, 1]])
    assert invariant_instability(LocalPiece((X, y), (X,), ""), spiral, [X, y]) is None
    # a double eigenvalue is not simple
    assert invariant_instability(LocalPiece((X, y), (X,), ""), sp.eye(2), [X, y]) is None


# --- the linearization target at a kink ---------------------------------------------------

@pytest.mark.parametrize("law, x0, side", [
    ("max(y, -5*y)", 0.0, 1.0),           # x' = x for x > 0
    ("5*sat(y) - 4*y - 1", 1.0, -1.0),    # x' = x − 1 for x < 1 (sat's corner at 1)
    ("-abs(y)", 0.0, -1.0),               # x' = x for x < 0
    ("min(y, -3*y)", 0.0, -1.0),          # x' = x for x < 0
])
def test_a_kink_with_an_unstable_piece_that_keeps_its_orbit_is_falsified(
        run_cli, tmp_path, law, x0, side):
    path = _scalar(tmp_path, "unstable_kink", law, x0)
    cl = certification_loop(_system(path))
    (f_expr,) = cl.rhs
    # the old "Jacobian" (sympy's average of the pieces) shows no instability (for max,
    # min and sat it is Hurwitz, which proved these loops stable)
    assert sp.diff(f_expr, cl.states[0]).subs(cl.states[0], 0) <= 0
    result = _linearization(_certify(run_cli, path))
    assert result["verdict"] == "falsified", result["summary"]
    assert result["metrics"]["eigenvalue"] == 1.0  # exact: the piece x' = ±(x − x0)
    assert "points strictly into that piece" in result["summary"]
    # the truth: from 1e-6 on that side, the loop leaves x* (x(t) − x0 = side·1e-6·e^t)
    f = sp.lambdify(cl.states[0], f_expr.subs(cl.states[0], cl.states[0] - x0))
    d = _distance(lambda x: [f(x[0])], np.array([x0]), np.array([x0 + side * 1e-6]), 16.0)
    assert d[-1] >= 0.5


@pytest.mark.parametrize("law, x0, rate, scope", [
    ("min(-y, -2*y)", 0.0, 1.0, "globally"),          # pieces −1 (x < 0), −2 (x > 0)
    ("1 - sat(y) - 2*(y - 1)", 1.0, 2.0, "locally"),  # sat's corner: pieces −3, −2
    ("-max(y, 4*y)", 0.0, 1.0, "globally"),           # max: pieces −4, −1
    # 8y − 1 is not active at 0 but is the max beyond y = 1/4: the claim stays local
    ("-max(y, 4*y, 8*y - 1)", 0.0, 1.0, "locally"),
])
def test_a_kink_with_a_common_quadratic_v_is_proved(run_cli, tmp_path, law, x0, rate, scope):
    path = _scalar(tmp_path, "stable_kink", law, x0)
    result = _linearization(_certify(run_cli, path))
    assert result["verdict"] == "proved", result["summary"]
    assert "common quadratic Lyapunov function of the 2 pieces" in result["summary"]
    assert scope in result["summary"]
    # V = ξ² decays at the slower piece's rate, exactly 2·rate; the LMI reaches it
    assert rate * (1 - 1e-3) <= result["metrics"]["rate"] <= rate
    cl = certification_loop(_system(path))
    f = sp.lambdify(cl.states[0], cl.rhs[0].subs(cl.states[0], cl.states[0] - x0))
    for side in (-0.5, 0.5):  # inside the sat's linear range for the local claim
        d = _distance(lambda x: [f(x[0])], np.array([x0]), np.array([x0 + side]), 8.0)
        assert d[-1] <= abs(side) * np.exp(-rate * 8.0) * (1 + 1e-3)


def test_a_stable_loop_whose_sympy_jacobian_is_unstable_is_proved(run_cli, tmp_path):
    # x1' = −1.25 x1 + max(x1, 1.1 x1, 1.2 x1), x2' = x1 − x2: the pieces are x1' = −0.05 x1
    # (x1 > 0) and −0.25 x1 (x1 < 0), both stable; sympy's derivative of a max of three
    # tied arguments weights each by 1/2, so its "Jacobian" has −1.25 + 3.3/2 = +0.4 and
    # the loop was called unstable
    path = _spec(tmp_path, "three_tied",
                 "plant:\n  states: {x1: 0, x2: 0}\n  inputs: [u]\n  outputs: {y: x1, v: x2}\n"
                 "  dynamics: {x1: \"-1.25*x1 + u\", x2: \"x1 - x2\"}\n"
                 "controller: {map: \"max(y, 1.1*y, 1.2*y)\"}\n"
                 "checks: {lyapunov: {certificates: [linearization]}}\n")
    cl = certification_loop(_system(path))
    x1 = cl.states[0]
    assert sp.diff(cl.rhs[0], x1).subs(x1, 0) == sp.Rational(2, 5)
    result = _linearization(_certify(run_cli, path))
    assert result["verdict"] == "proved", result["summary"]
    assert "globally" in result["summary"]
    # the slowest piece decays at exactly 0.05 (x1' = −0.05 x1), the LMI's rate below it
    assert 0.05 * (1 - 1e-3) <= result["metrics"]["rate"] <= 0.05

    def f(x):
        return [-1.25 * x[0] + max(x[0], 1.1 * x[0], 1.2 * x[0]), x[0] - x[1]]
    for start in ([1.0, 0.0], [-1.0, 1.0], [0.5, -2.0]):
        # x1(100) = x1(0) e^(−5) at the slowest; x2 follows within a factor 1/0.95
        d = _distance(f, np.zeros(2), np.array(start), 100.0)
        assert d[-1] <= 1e-2 * max(abs(v) for v in start)


def test_two_hurwitz_pieces_with_a_common_v_are_proved_globally(run_cli, tmp_path):
    # the gain 12 lies inside the circle criterion's sector (k_c = 17.485): a common V
    result = _linearization(_certify(run_cli, _lure(tmp_path, 12.0)))
    assert result["verdict"] == "proved", result["summary"]
    assert "globally" in result["summary"] and "2 pieces" in result["summary"]

    def f(x):
        return [x[1], -2 * x[0] - 3 * x[1] - 12.0 * max(x[0], 0.0)]
    for start in ([1.0, 0.0], [-1.0, 2.0], [0.0, -3.0]):
        d = _distance(f, np.zeros(2), np.array(start), 40.0)
        assert d[-1] <= 1e-6 * max(abs(v) for v in start)


def test_hurwitz_pieces_without_a_common_v_are_neither_proved_nor_falsified(run_cli, tmp_path):
    # gain 18 > k_c: both pieces are Hurwitz (exactly), no common quadratic V exists,
    # and the loop is stable (second-order Lur'e, simulated below): inconclusive
    path = _lure(tmp_path, 18.0)
    cl = certification_loop(_system(path))
    local = active_pieces(cl.rhs, exact_sign({s: 0 for s in cl.states}))
    assert all(stability(jacobian_at(p, cl.states, {s: 0 for s in cl.states})).stable
               for p in local.pieces) and len(local.pieces) == 2
    result = _linearization(_certify(run_cli, path))
    assert result["verdict"] == "inconclusive", result["summary"]
    assert "Hurwitz pieces do not imply stability of the switched loop" in result["summary"]

    def f(x):
        return [x[1], -2 * x[0] - 3 * x[1] - 18.0 * max(x[0], 0.0)]
    for start in ([1.0, 0.0], [-1.0, 2.0], [0.0, -3.0]):
        d = _distance(f, np.zeros(2), np.array(start), 40.0)
        assert d[-1] <= 1e-6 * max(abs(v) for v in start)


def test_hurwitz_pieces_whose_average_is_unstable_are_not_falsified(run_cli, tmp_path):
    # x''' = max(−99 x − 10 x' − 10 x'', −0.0099 x − 0.1 x' − 0.1 x''): both pieces are
    # Hurwitz (a2 a1 > a0: 100 > 99 and 0.01 > 0.0099), their average is not
    # (5.05² < 49.50495). The old Jacobian was that average and called the loop
    # unstable; no Jacobian argument decides it.
    law = "max(-99*y1 - 10*y2 - 10*y3, -0.0099*y1 - 0.1*y2 - 0.1*y3)"
    path = _spec(tmp_path, "third_order",
                 "plant:\n  states: {x1: 0, x2: 0, x3: 0}\n  inputs: [u]\n"
                 "  outputs: {y1: x1, y2: x2, y3: x3}\n  dynamics: {x1: x2, x2: x3, x3: u}\n"
                 f"controller: {{map: \"{law}\"}}\n"
                 "checks: {lyapunov: {certificates: [linearization]}}\n")
    cl = certification_loop(_system(path))
    origin = {s: 0 for s in cl.states}
    pieces = [jacobian_at(p, cl.states, origin)
              for p in active_pieces(cl.rhs, exact_sign(origin)).pieces]
    assert len(pieces) == 2 and all(stability(a).stable for a in pieces)
    assert unstable_eigenvalues((pieces[0] + pieces[1]) / 2) == 2
    result = _linearization(_certify(run_cli, path))
    assert result["verdict"] == "inconclusive", result["summary"]
    assert "Hurwitz pieces do not imply stability" in result["summary"]


def test_sign_at_the_equilibrium_is_inconclusive_with_the_reason(run_cli, tmp_path):
    path = _scalar(tmp_path, "sign_at_x", "-y - sign(y)")
    result = linearization(certification_loop(_system(path)))
    assert result.verdict == Verdict.INCONCLUSIVE
    assert "jump of sign(x)" in result.summary and "no Jacobian" in result.summary
    # through the CLI the certificate does not apply, and says why
    code, out, err = run_cli("certify", str(path), "--json", "--no-store")
    skipped = json.loads(out)["skipped"]
    assert code in (0, 3), err
    assert any("jump of sign(x)" in s["reason"] for s in skipped)


def test_a_sign_away_from_the_equilibrium_is_a_constant_piece(run_cli, tmp_path):
    # x' = −x + 0.5·sign(x − 2) − (−0.5): equilibrium x* = 0 where sign(x − 2) = −1
    path = _scalar(tmp_path, "sign_away", "-y + 0.5*sign(y - 2) + 0.5")
    result = _linearization(_certify(run_cli, path))
    assert result["verdict"] == "proved", result["summary"]
    assert "no kink is active at x*" in result["summary"]
    assert 1 - 1e-3 <= result["metrics"]["rate"] <= 1


# --- the other analyses that differentiate ------------------------------------------------

def test_an_equilibrium_on_a_kink_is_judged_by_every_piece(tmp_path):
    system = _system(_scalar(tmp_path, "kink_eq", "max(y, -5*y)"))
    loop = system.loop
    eq = newton_equilibria(loop, 0.0, np.array([[0.0]]), np.zeros((1, len(loop.w))))
    assert eq.converged[0]
    # the pieces are 1 and −5 (sympy's average, −2, would call it stable)
    assert eq.abscissa[0] == pytest.approx(1.0) and not eq.stable[0]
    stable = _system(_scalar(tmp_path, "kink_eq2", "min(-y, -2*y)")).loop
    eq = newton_equilibria(stable, 0.0, np.array([[0.0]]), np.zeros((1, len(stable.w))))
    assert eq.abscissa[0] == pytest.approx(-1.0) and eq.stable[0]


def test_newton_on_a_kinked_m_converges_across_the_kink_and_a_jump_is_named():
    y, z = sp.Symbol("y", real=True), sp.Symbol("z", real=True)
    M = (y + 2 * sp.Max(y, 0),)  # slopes 1 (y < 0) and 3 (y > 0); M⁻¹ is piecewise linear
    solve = newton_solver(M, (y,))
    zs = np.linspace(-3.0, 3.0, 61)
    ys = solve(zs)[0]
    exact = np.where(zs > 0, zs / 3, zs)
    np.testing.assert_allclose(ys, exact, rtol=1e-12, atol=1e-12)
    (smooth,) = numeric_inverse(M, (y,), (z,))
    hit = inverse_of(smooth)
    assert hit is not None and hit[0].caveat == ""
    (jumping,) = numeric_inverse((y + sp.sign(y),), (y,), (z,))
    hit = inverse_of(jumping)
    assert hit is not None and "Newton's method does not apply" in hit[0].caveat


def test_a_jumping_m_is_refuted_by_its_samples_and_newton_is_said_not_to_apply(
        run_cli, tmp_path):
    # M(y) = y + tanh(y) + sign(y)/2 skips (−1/2, 1/2): no preimage there, and Newton's
    # method (run anyway, each value kept only at a small residual) has no theory at a jump
    path = _spec(tmp_path, "jump_M",
                 "plant:\n  class: L\n  output: [y]\n"
                 "  M: {map: [\"y + tanh(y) + 0.5*sign(y)\"]}\n"
                 "  P: {tf: {num: [1], den: [1, 0]}}\n  F: [\"0\"]\n"
                 "controller:\n  undo: {C_P: {gain: 2}}\n"
                 "disturbances:\n  u1: {bound: 0.5}\n  u2: {bound: 0.5}\n"
                 "checks: [structure]\n")
    code, out, err = run_cli("check", str(path), "--json", "--no-store")
    assert code == 1, err
    M = next(c for c in json.loads(out)["checks"] if c["target"] == "M")
    assert M["verdict"] == "falsified" and "no real preimage" in M["summary"]
    assert "Newton's method does not apply" in M["summary"]


def test_feedback_linearization_refuses_to_differentiate_through_a_kink():
    x1, x2, u = sp.symbols("x1 x2 u", real=True)
    with pytest.raises(ModelError, match="no derivative at its kink"):
        linearize((x1, x2), u, (sp.Min(sp.Max(x2, -1), 1), u), x1)
    # smooth dynamics still linearize
    assert linearize((x1, x2), u, (x2, u), x1).b == 1


def test_a_kinked_loop_is_not_lti_for_the_poles(run_cli, tmp_path):
    path = _spec(tmp_path, "kink_poles",
                 "plant:\n  states: {x: 0}\n  inputs: [u]\n  outputs: {y: x}\n"
                 "  dynamics: {x: u}\ncontroller: {map: \"-max(y, 2*y)\"}\n"
                 "checks: [structure]\n")
    code, out, err = run_cli("check", str(path), "--json", "--no-store")
    assert code in (0, 3), err
    loop = next(c for c in json.loads(out)["checks"] if c["target"] == "loop")
    assert "not linear time-invariant" in loop["summary"]
