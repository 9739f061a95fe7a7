"""The contraction rate is not lost to over-approximation (issue 20, item 5): against
closed forms, scipy eigenvalues and an independent SDP on sampled Jacobians.

Tolerances: the rate bisection stops at a relative 1e-3 (contraction.TOLERANCE), so a
rate whose true value ρ* is attained by a constant metric is certified in
[ρ*·(1 − 1e-3), ρ*]; every certified rate is a lower bound of the truth.
"""

from __future__ import annotations

import itertools
import json
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla
import sympy as sp

TOL = 1e-3


CERTIFY = ("certify", "--certificate", "contraction")


def _contraction(run_cli, tmp_path: Path, name: str, plant: str, controller: str,
                 region: str = "", via: tuple[str, ...] = CERTIFY) -> dict:
    """The contraction result of ``nlverify certify`` (or ``via``: ``check --only
    lyapunov``, the spec asking for contraction alone)."""
    path = tmp_path / f"{name}.yaml"
    where = f", region: {{{region}}}" if region else ""
    path.write_text(f"nlverify: 1\nname: {name}\n{plant}\ncontroller: {{map: \"{controller}\"}}\n"
                    f"checks: {{lyapunov: {{certificates: [contraction]{where}}}}}\n")
    code, out, err = run_cli(via[0], str(path), "--json", "--no-store", *via[1:])
    assert code in (0, 1, 3), err
    return next(c for c in json.loads(out)["checks"] if c["target"] == "contraction")


def _plant(dynamics: dict[str, str], outputs: str) -> str:
    states = ", ".join(f"{s}: 0" for s in dynamics)
    body = ", ".join(f'{s}: "{e}"' for s, e in dynamics.items())
    return (f"plant: {{states: {{{states}}}, inputs: [u], outputs: {{{outputs}}}, "
            f"dynamics: {{{body}}}}}")


# --- a loop that is linear after cancellation ---------------------------------------------

# x1' = x2, x2' = f(x1) + u with f(x1) = (x1 + 1)² − 1 + sin(2 x1); the controller cancels
# f written another way (x1² + 2 x1 and 2 sin(x1) cos(x1)), so the closed loop is
# x' = A x, A = [[0, 1], [−6, −5]], whatever the box: its Jacobian's entries are constant
# only once the cancellation is seen symbolically.
CANCELLED = _plant({"x1": "x2", "x2": "(x1 + 1)**2 - 1 + sin(2*x1) + u"}, "y1: x1, y2: x2")
CANCELLING = "-y1**2 - 2*y1 - 2*sin(y1)*cos(y1) - 6*y1 - 5*y2"


@pytest.mark.parametrize("region, via", [
    ("", CERTIFY), ("x1: [-0.1, 0.1], x2: [-0.1, 0.1]", ("check", "--only", "lyapunov"))],
    ids=["default box, certify", "small box, check --only lyapunov"])
def test_a_cancelled_nonlinearity_gives_the_linear_loops_rate(run_cli, tmp_path, region, via):
    result = _contraction(run_cli, tmp_path, "cancelled", CANCELLED, CANCELLING, region, via)
    # the best quadratic-metric rate of a constant A is −max Re λ(A) (A diagonalizable)
    truth = -max(sla.eigvals(np.array([[0.0, 1.0], [-6.0, -5.0]])).real)
    assert truth == pytest.approx(2.0, rel=1e-12)
    assert result["verdict"] == "proved", result["summary"]
    rate = result["metrics"]["rate"]
    assert truth * (1 - TOL) <= rate <= truth
    assert "1 entry shown constant" in result["summary"]  # dx2'/dx1 = −6, cancelled
    assert result["metrics"]["rate_upper_bound"] == pytest.approx(truth, rel=1e-9)
    assert result["metrics"]["boxes"] == 1  # nothing to split: the Jacobian is constant


# --- genuinely nonlinear loops with closed-form rates --------------------------------------

def test_cubic_damping_contracts_at_rate_one(run_cli, tmp_path):
    # x' = −x − x³: f' = −1 − 3x² ∈ [−13, −1] on [−2, 2]; in one dimension every metric
    # gives the rate min(−f') = 1, attained at x = 0
    result = _contraction(run_cli, tmp_path, "cubic", _plant({"x": "-x - x**3 + u"}, "y: x"),
                          "0", "x: [-2, 2]")
    assert result["verdict"] == "proved"
    assert 1 - TOL <= result["metrics"]["rate"] <= 1


def test_a_cascade_contracts_at_its_slower_diagonal_rate(run_cli, tmp_path):
    # x1' = −x1 − x1³ + sin(x2), x2' = −2 x2 − x2³ on [−1, 1]²: J is upper triangular with
    # diagonal −1 − 3x1² and −2 − 3x2², so at x = 0 its eigenvalues are −1, −2 and no
    # constant metric beats rate 1; P = diag(1, p) gives every rate below 1 as p grows
    # (the Schur complement 4p(1 + 3x1² − ρ)(2 + 3x2² − ρ) ≥ cos²(x2) holds for
    # p ≥ 1/(4(1 − ρ))). So the supremum is exactly 1.
    result = _contraction(run_cli, tmp_path, "cascade",
                          _plant({"x1": "-x1 - x1**3 + sin(x2) + u", "x2": "-2*x2 - x2**3"},
                                 "y: x1"), "0", "x1: [-1, 1], x2: [-1, 1]")
    assert result["verdict"] == "proved"
    assert 1 - 2 * TOL <= result["metrics"]["rate"] <= 1


# --- a loop linear only in other coordinates: against an SDP on sampled Jacobians -------------

# The plant x1' = x2 + x1², x2' = u under the feedback-linearizing controller of
# z = (x1, x2 + x1²): z' = [[0, 1], [−6, −5]] z. In x the Jacobian varies with x, so a
# constant metric in x cannot reach rate 2.
UNMATCHED = _plant({"x1": "x2 + x1**2", "x2": "u"}, "y1: x1, y2: x2")
LINEARIZING = "-2*y1*(y2 + y1**2) - 6*y1 - 5*(y2 + y1**2)"


def _jacobian(x1: float, x2: float) -> np.ndarray:
    return np.array([[2 * x1, 1.0], [-2 * x2 - 6 * x1 ** 2 - 6 - 10 * x1, -2 * x1 - 5]])


def _sampled_best_rate(matrices: list[np.ndarray]) -> float:
    """The best common rate of the sampled Jacobians (bisection on the LMI, cvxpy): the
    true Jacobians include these, so no metric does better over the box."""
    import cvxpy as cp

    alpha = cp.Parameter(nonneg=True)
    P = cp.Variable((2, 2), symmetric=True)
    problem = cp.Problem(cp.Minimize(0), [P >> np.eye(2)] + [
        m.T @ P + P @ m + 2 * alpha * P << -np.eye(2) for m in matrices])
    lo, hi = 0.0, 3.0
    while hi - lo > 1e-4:
        alpha.value = (lo + hi) / 2
        problem.solve(solver=cp.CLARABEL)
        lo, hi = (alpha.value, hi) if problem.status == "optimal" else (lo, alpha.value)
    return hi


def test_feedback_linearization_in_other_coordinates_against_sampled_jacobians(
        run_cli, tmp_path):
    result = _contraction(run_cli, tmp_path, "linearized", UNMATCHED, LINEARIZING,
                          "x1: [-0.1, 0.1], x2: [-0.1, 0.1]")
    grid = np.linspace(-0.1, 0.1, 11)
    bound = _sampled_best_rate([_jacobian(a, b) for a in grid for b in grid])
    assert 1.8 < bound < 1.85  # below 2: the metric is constant in x
    assert result["verdict"] == "proved"
    assert 0.97 * bound <= result["metrics"]["rate"] <= bound


def test_feedback_linearization_in_other_coordinates_has_no_constant_metric_on_the_default_box(
        run_cli, tmp_path):
    result = _contraction(run_cli, tmp_path, "linearized", UNMATCHED, LINEARIZING)
    assert result["verdict"] == "inconclusive"
    assert "eigenvalue with real part" in result["summary"]
    # independently: a Jacobian in the box [−10, 10]² is unstable, so no common V exists
    grid = np.linspace(-10, 10, 41)
    assert max(np.linalg.eigvals(_jacobian(a, b)).real.max() for a in grid for b in grid) > 0


# --- the polytope of a sub-box holds every Jacobian there ----------------------------------

@pytest.mark.parametrize("f", [
    ("x2 + x1**2", "-2*x1*(x2 + x1**2) - 6*x1 - 5*(x2 + x1**2)"),
    ("-x1 + 3*x2 - (x1**2 + x2**2)*x1", "-3*x1 - x2 - (x1**2 + x2**2)*x2"),
    ("-x1 + tanh(x2)*x1", "sin(x1) - x2**3"),
], ids=["linearized", "rotating", "tanh-sin"])
def test_every_sampled_jacobian_lies_in_its_sub_boxs_polytope(f):
    """J(v) = C + Σ u_l N_l must have a solution u in the generators' ranges (an LP, scipy)
    at random points of each of the sub-boxes [lo, lo + h]², the affine (Taylor) models
    included."""
    from scipy.optimize import linprog

    from nlverify.certify.jacobian_box import affine_jacobian
    from nlverify.expr.enclosure import Interval

    x = sp.symbols("x1 x2", real=True)
    local = {"x1": x[0], "x2": x[1]}
    rhs = sp.Matrix([sp.sympify(e, locals=local) for e in f])
    J = rhs.jacobian(sp.Matrix(x))
    numeric = sp.lambdify([x], J.tolist(), "numpy")
    jac = affine_jacobian(J, list(x))
    rng = np.random.default_rng(1)
    for lo1, lo2, h in [(-1, -1, 2), (0.25, -0.5, 0.25), (-0.125, 0.5, 0.125)]:
        box = (Interval.of(Fraction(lo1), Fraction(lo1) + Fraction(h)),
               Interval.of(Fraction(lo2), Fraction(lo2) + Fraction(h)))
        theta = tuple((Fraction(a), Fraction(b)) for a, b in
                      (p.enclose(box).floats() for p in jac.parameters))
        form = jac.form(box, theta, 10)
        gens = form.generators
        C = np.array([[float(v) for v in row] for row in form.constant])
        N = np.array([[float(n.get((i, j), 0)) for (i, j) in itertools.product(range(2), repeat=2)]
                      for _, n in gens]).T
        bounds = [(float(r[0]), float(r[1])) for r, _ in gens]
        for v in np.array([lo1, lo2]) + h * rng.random((40, 2)):
            target = np.asarray(numeric(v), dtype=float).ravel() - C.ravel()
            fit = linprog(np.zeros(len(gens)), A_eq=N, b_eq=target, bounds=bounds,
                          method="highs")
            assert fit.status == 0, (f, v, "J(v) is outside the sub-box's polytope")


# --- the simplification: identities only, and only where the entry is defined ---------------

def test_entries_equal_to_a_number_are_that_number_exactly():
    from nlverify.certify.jacobian_box import exact_value

    x, y = sp.symbols("x y", real=True)
    # each an identity of real functions (double angle, cosh² − sinh² = 1, sec² − tan² = 1,
    # the exponential of a sum, a binomial, a common factor)
    assert exact_value(sp.sin(2 * x) - 2 * sp.sin(x) * sp.cos(x)) == 0
    assert exact_value(sp.cosh(x) ** 2 - sp.sinh(x) ** 2) == 1
    assert exact_value(1 / sp.cos(x) ** 2 - sp.tan(x) ** 2) == 1
    assert exact_value(sp.exp(x + y) - sp.exp(x) * sp.exp(y)) == 0
    assert exact_value((x + 1) ** 2 - x ** 2 - 2 * x - sp.Rational(1, 3)) == Fraction(2, 3)
    assert exact_value(sp.tanh(x) * (1 + y ** 2) - sp.tanh(x) - sp.tanh(x) * y ** 2) == 0
    # not constant: never made one
    assert exact_value(sp.sin(x) ** 2 - sp.cos(x) ** 2) is None
    assert exact_value(x - sp.sin(x)) is None


@pytest.mark.parametrize("box, proved", [("[-0.5, 0.5]", True), ("[-2, 2]", False)])
def test_a_cancelled_pole_counts_only_off_the_pole(run_cli, tmp_path, box, proved):
    # f = −2x + (x² − 1)/(x − 1) − 1 is −x where it is defined (x ≠ 1): f' simplifies to
    # −1, the rate 1; a box through x = 1 holds a point where the loop is undefined
    result = _contraction(run_cli, tmp_path, "pole",
                          _plant({"x": "-2*x + (x**2 - 1)/(x - 1) - 1 + u"}, "y: x"), "0",
                          f"x: {box}")
    if proved:
        assert result["verdict"] == "proved"
        assert 1 - TOL <= result["metrics"]["rate"] <= 1
    else:
        assert result["verdict"] == "inconclusive"
        assert "division by a range that contains 0" in result["summary"]
