"""The incremental check decides growth by proofs, not by where its table stops (issue 19,
class 3).

ω(δ, R) is sampled only up to the table's largest radius (1e4 by default), so the table
alone decides nothing: a map that grows like R² up to 1e4 and then turns linear is
globally Lipschitz. Truths come from mathematics, computed here independently of the
package:

- rational maps without real poles: sup |F'| from sympy's exact real roots of the
  numerator of F'' and the limits of F' at ±∞, evaluated to 50 digits (mpmath), and
  confirmed by a dense grid; the claimed constant must be >= the truth and within a
  relative 1e-12 of it (it is exact up to outward rounding);
- unbounded growth: the increment on the proof's path, recomputed with mpmath at 50
  digits, grows over the reported probes;
- kinks: slopes of the pieces (exact), against the registry's declared constants.
"""

from __future__ import annotations

import dataclasses
import math

import mpmath
import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from nlverify.analysis.growth_table import SamplingPlan
from nlverify.analysis.map_verdict import analyse_map
from nlverify.analysis.symbolic_bounds import (
    NoRule,
    Witness,
    _declared_lipschitz,
    analyse_symbolic,
    increment_bound,
    prove_unbounded,
)
from nlverify.expr.functions import KNOWN_FUNCTIONS
from nlverify.verdicts import Verdict
from tests.test_audit_incremental import analyse, l_spec, ode_spec, phi
from tests.test_incremental_examples import EXAMPLE15

Y = sp.Symbol("y", real=True)
Y1, Y2 = sp.symbols("y1 y2", real=True)
SAT = sp.Min(sp.Max(Y, -1), 1)
FAST = SamplingPlan(samples=600, refine=2)  # the default radii 1 … 1e4, fewer samples

# 1e-6 y³/(1 + 1e-10 y²) is 1e-6 y³ far below |y| = 1e5 (the table sees R², up to 1e4) and
# 1e4 y far above: F' = (1/a)·c·(3x + x²)/(1 + x)² with x = a y², a = 1e-10, c = 1e-6, whose
# sup over x >= 0 is at x = 3: 1.125 c/a = 11250 (y = √3e10, an irrational critical point).
CUBIC_TURNING_LINEAR = "1e-6*y**3/(1 + 1e-10*y**2)"


def _rational(text: str) -> sp.Expr:
    """The test's own reading of a rational map written with decimals (exact rationals,
    as the spec loader reads numbers)."""
    return sp.nsimplify(sp.parse_expr(text, local_dict={"y": Y}), rational=True)


def true_sup_slope(F: sp.Expr) -> mpmath.mpf:
    """sup over ℝ of |F'| for a rational F without real poles: exact real critical points
    of F' (roots of the numerator of F'') and the limits at ±∞, to 50 digits."""
    d1 = sp.diff(F, Y)
    numerator = sp.Poly(sp.numer(sp.together(sp.diff(d1, Y))), Y)
    candidates = [abs(sp.limit(d1, Y, end)) for end in (sp.oo, -sp.oo)]
    candidates += [abs(d1.subs(Y, r)) for r in sp.real_roots(numerator)]
    return max(mpmath.mpf(str(sp.N(c, 50))) for c in candidates)


def dense_sup_slope(F: sp.Expr, scale: float) -> float:
    """max |F'| on a dense grid over ±1e3·scale (a second opinion, from below)."""
    grid = np.concatenate([-np.geomspace(1e-6, 1e3 * scale, 200_001)[::-1], [0.0],
                           np.geomspace(1e-6, 1e3 * scale, 200_001)])
    slope = sp.lambdify(Y, sp.diff(F, Y), "numpy")
    return float(np.max(np.abs(slope(grid))))


# --- proved: large global Lipschitz constants -----------------------------------------


@pytest.mark.parametrize(("text", "scale"), [
    (CUBIC_TURNING_LINEAR, 1e5),
    ("2e4*y/(1 + 1e-12*y**2) + 3*y", 1e6),  # sup |F'| = 2e4 + 3 at 0
    ("5e4*y/(1 + y**2)", 1.0),  # bounded: spread 5e4
    ("(3*y**3 + 2e4*y)/(y**2 + 1)", 1.0),  # F' → 3 at ±∞, ~2e4 near 0
])
def test_a_rational_map_with_a_large_constant_is_proved_with_its_sup_slope(
        text: str, scale: float) -> None:
    F = _rational(text)
    truth = true_sup_slope(F)
    assert dense_sup_slope(F, scale) <= truth * (1 + 1e-12)
    assert dense_sup_slope(F, scale) >= truth * (1 - 1e-6)  # the grid is fine enough
    analysis = analyse_map("F", [Y], [F], FAST)
    assert analysis.verdict == Verdict.PROVED, analysis.finding.summary
    lipschitz = analysis.finding.metrics["lipschitz"]
    assert lipschitz >= truth  # sound: rounded outward
    assert lipschitz <= truth * (1 + 1e-12)  # and tight


def test_the_cubic_that_turns_linear_is_proved_through_the_cli(run_cli, tmp_path) -> None:
    # The table up to R = 1e4 sees ω growing like R² (it was 'falsified, grows like R^2');
    # beyond 1e5 the map is 1e4·y and sup |F'| = 11250.
    code, r = analyse(run_cli, l_spec(tmp_path, "ct", [CUBIC_TURNING_LINEAR]))
    F = r["F"]
    assert F["verdict"] == "proved", F["summary"]
    assert F["metrics"]["p"] > 1.5  # what the table alone would have read as growth
    assert F["metrics"]["lipschitz"] == pytest.approx(11250.0, rel=1e-12)
    assert F["metrics"]["lipschitz"] >= 11250.0
    assert r["theory"]["verdict"] == "proved" and code == 0


@settings(max_examples=25, deadline=None)
@given(st.lists(st.integers(-50, 50), min_size=4, max_size=4),
       st.integers(1, 20), st.integers(0, 3))
def test_random_rational_maps_get_a_constant_no_smaller_than_the_truth(
        numerator: list[int], q0: int, shift: int) -> None:
    # F = (a0 + a1 y + a2 y² + a3 y³)/(q0 + (y − shift)²): excess <= 1, no real pole
    F = sp.Poly(numerator[::-1], Y).as_expr() / (q0 + (Y - shift) ** 2)
    if sp.Poly(sp.numer(sp.together(sp.diff(F, Y))), Y).is_zero:
        return  # F constant after cancellation
    b = increment_bound(F, [Y])
    truth = true_sup_slope(F)
    assert b.lipschitz >= truth
    assert b.lipschitz <= truth * (1 + 1e-12) + 1e-300
    if numerator[3] == 0:  # bounded: the spread is sup F − inf F, never less
        values = sp.lambdify(Y, F, "numpy")(np.linspace(-1e4, 1e4, 400_001))
        assert b.spread >= float(np.ptp(values))


def test_a_rational_map_whose_numerator_degree_exceeds_by_two_grows_exactly() -> None:
    # (y⁴ + 1)/(y² + 1) = y² − 1 + 2/(y² + 1): ω grows like R¹, exactly
    a = analyse_symbolic([Y], [(Y**4 + 1) / (Y**2 + 1)])
    assert a.growth_order == 1 and a.certificate is None
    assert "exceeds its denominator's by 2" in a.growth_form
    with pytest.raises(NoRule, match="vanishes on the real line"):
        increment_bound(Y / (Y**2 - 2), [Y])


# --- falsified: only with a proof -----------------------------------------------------


@pytest.mark.parametrize(("F", "words"), [
    ("y**2", "exact: a polynomial of degree 2"),
    ("y**3", "exact: a polynomial of degree 3"),
    ("y*abs(y)", "is unbounded in R, along y = "),
    ("exp(y)", "is unbounded in R, along y = "),
    ("y*sin(y)", "2π·n with v ="),  # a lattice of the period: the sine stays put
    ("y*log(1 + y**2)", "is unbounded in R, along y = "),  # ω grows like log R only
])
def test_unbounded_growth_is_falsified_with_the_symbolic_reason(run_cli, tmp_path, F: str,
                                                                words: str) -> None:
    code, r = analyse(run_cli, l_spec(tmp_path, "g", [F]), "--map", "F")
    result = r["F"]
    assert code == 1 and result["verdict"] == "falsified"
    assert words in result["summary"], result["summary"]
    proof = result["evidence"]["symbolic"].get("unbounded")
    if "exact" not in words:
        assert proof["limit"] in ("oo", "-oo")
        shown = [mpmath.mpf(p["increment"]) for p in proof["probes"]]
        assert shown == sorted(shown) and shown[-1] > shown[0]
        assert "growth_order" not in result["metrics"]  # not a polynomial: no exact order


@pytest.mark.parametrize(("F", "witness"), [
    (Y * sp.Abs(Y), Witness((1e3,), (1.0,), 1e3)),
    (sp.exp(Y), Witness((300.0,), (0.5,), 300.0)),
    (Y * sp.sin(Y), Witness((-999.3,), (1.0,), 1e3)),
    (sp.Max(Y, 0) ** 2 + SAT, Witness((1e3,), (1.0,), 1e3)),
])
def test_the_proofs_increments_grow_when_recomputed_with_mpmath(F: sp.Expr,
                                                                witness: Witness) -> None:
    proof = prove_unbounded([Y], [F], [witness])
    assert proof is not None and proof.limit in (sp.oo, -sp.oo)
    h = sp.lambdify(Y, F, "mpmath")
    with mpmath.workdps(50):
        v = mpmath.mpf(float(proof.step[0]))
        u0 = mpmath.mpf(float(f"{witness.u[0]:.4g}"))  # the witness, rounded to 4 digits
        sizes = []
        for at, _ in proof.probes:
            if proof.parameter == "n":  # a multiple of the period 2π, outwards
                u = u0 + mpmath.sign(u0) * 2 * mpmath.pi * int(at)
            else:  # the ray ±(R + s)
                u = mpmath.sign(u0) * (witness.radius + mpmath.mpf(at))
            sizes.append(abs(h(u + v) - h(u)))
        assert sizes == sorted(sizes) and sizes[-1] > 2 * sizes[0]


def test_globally_lipschitz_maps_never_get_a_proof_of_growth() -> None:
    # each has a bounded derivative, so no increment can diverge: a proof would be false
    witnesses = [Witness((1e3,), (1.0,), 1e3), Witness((-999.3,), (1.0,), 1e3)]
    for F in (sp.tanh(Y), Y * sp.atan(Y), Y + 3 * sp.sin(Y), Y**3 / sp.sqrt(1 + Y**4),
              sp.sin(Y) * Y / (1 + sp.Abs(Y)), sp.Max(Y, 0) - 2 * SAT):
        assert prove_unbounded([Y], [F], witnesses) is None, F


def test_oscillating_increments_without_a_period_give_no_proof() -> None:
    # e^y·sin(y²) is not incrementally stable, but sympy's limit along a ray is an
    # AccumBounds, and sin(y²) has no period for a lattice: no proof, so no 'falsified'
    witnesses = [Witness((300.0,), (1.0,), 300.0)]
    assert prove_unbounded([Y], [sp.exp(Y) * sp.sin(Y**2)], witnesses) is None


def test_a_map_growing_in_x2_through_a_coefficient_of_x1_is_proved_unbounded(run_cli,
                                                                             tmp_path) -> None:
    # Example 15: F has f''(x1)·x2², M = Φ has f'(x1)·x2; neither is a polynomial, and
    # f = tanh is proved; the verdicts of specs/example15.yaml, now on a sympy proof
    path = tmp_path / "example15.yaml"
    path.write_text(EXAMPLE15)
    _, r = analyse(run_cli, str(path), "--radius", "1", "--radius", "10", "--radius", "100",
                   "--radius", "1000")
    for name in ("F", "M"):
        assert r[name]["verdict"] == "falsified"
        assert "is unbounded in R, along (x1, x2, x3) = " in r[name]["summary"]
    assert r["f"]["verdict"] == "proved"


def test_a_time_varying_map_is_proved_unbounded_at_one_time(run_cli, tmp_path) -> None:
    # −(1 + cos t)·y·|y|: at any t with cos t > −1 the increment grows like R
    code, r = analyse(run_cli, ode_spec(tmp_path, "tv", 'map: "-(1 + cos(t))*y*abs(y)"'))
    c = r["controller"]
    assert code == 1 and c["verdict"] == "falsified"
    assert "is unbounded in R" in c["summary"]


def test_a_degree_in_y_whose_coefficient_vanishes_over_the_horizon_is_not_growth(
        run_cli, tmp_path) -> None:
    # −max(0, t − 100)·y² is a polynomial of degree 2 in y, but 0 for t in [0, 20]: the
    # map is −y on the horizon, and its exact order is read where the sampled worst is
    code, r = analyse(run_cli, ode_spec(tmp_path, "tz", 'map: "-y - max(0, t - 100)*y**2"'))
    c = r["controller"]
    assert c["verdict"] == "no_counterexample", c["summary"]
    assert "growing terms vanish at t = " in c["summary"]
    assert phi(c, 1.0) == pytest.approx(1.0, rel=1e-9)


# --- inconclusive: growth in the table, no proof either way ---------------------------


def test_a_growing_table_without_a_proof_is_inconclusive_and_names_the_radius(run_cli,
                                                                              tmp_path) -> None:
    # 1e-6 y³/√(1 + 1e-20 y⁴) is 1e-6 y³ up to |y| ≈ 1e5 and 1e4·|y|·sign(y) beyond:
    # globally Lipschitz, but not rational, so neither a bound nor a growth proof exists
    # here; the table (up to 1e4) sees R².
    code, r = analyse(run_cli, l_spec(tmp_path, "nd", ["1e-6*y**3/sqrt(1 + 1e-20*y**4)"]),
                      "--map", "F")
    F = r["F"]
    assert code == 3 and F["verdict"] == "inconclusive"
    assert "grows like R^2.00 up to R = 10000" in F["summary"]
    assert "no proof that it is unbounded" in F["summary"]
    assert "up to R = 10000" in F["evidence"]["reason"]
    # the truth: F' is bounded (a dense grid reaches its sup near |y| ≈ 1e5 and F' → 1e4)
    y = np.geomspace(1.0, 1e9, 400_001)
    slope = 3e-6 * y**2 / (1 + 1e-20 * y**4) ** 1.5
    assert np.max(slope) < 2e4 and slope[-1] == pytest.approx(0.0, abs=1e-3)


def test_overflow_without_a_proof_is_inconclusive(run_cli, tmp_path) -> None:
    # e^y·sin(y²) is not incrementally stable, but the increments oscillate along every
    # ray and sin(y²) has no period: no proof; the values overflow past y ≈ 709.
    code, r = analyse(run_cli, l_spec(tmp_path, "ov", ["exp(y)*sin(y**2)"]), "--map", "F")
    F = r["F"]
    assert code == 3 and F["verdict"] == "inconclusive", F["summary"]
    assert "overflows beyond" in F["summary"]
    assert "no proof that it is unbounded" in F["evidence"]["reason"]


# --- kinks: the registry's declared constants, never a derivative ---------------------


@pytest.mark.parametrize(("expr", "lipschitz", "true_slope"), [
    # |y| and max(y, 0) and sat are 1-Lipschitz (declared): 3 + 2 + 5; the pieces' slopes
    # are 3 − 2 + 5 = 6 (0 < y < 1/5), −3 + 5 = 2, 1, −3
    (3 * sp.Abs(Y) - 2 * sp.Max(Y, 0) + SAT.xreplace({Y: 5 * Y}), 10.0, 6.0),
    # in the sup norm of (y1, y2): max is 1-Lipschitz, min(2 y1, −y2) 2-Lipschitz
    (sp.Max(Y1, Y2) + sp.Min(2 * Y1, -Y2), 3.0, 3.0),
])
def test_kinks_are_crossed_with_the_declared_constants(expr: sp.Expr, lipschitz: float,
                                                       true_slope: float) -> None:
    inputs = sorted(expr.free_symbols, key=str)
    b = increment_bound(expr, inputs)
    assert b.lipschitz == lipschitz
    assert b.lipschitz >= true_slope
    # a sampled check of |F(u + v) − F(u)| <= L‖v‖∞ across the kinks
    rng = np.random.default_rng(0)
    f = sp.lambdify(inputs, expr, "numpy")
    u = rng.uniform(-1, 1, size=(len(inputs), 100_000))
    v = rng.uniform(-0.3, 0.3, size=u.shape)
    increments = np.abs(f(*(u + v)) - f(*u))
    assert np.all(increments <= b.lipschitz * np.max(np.abs(v), axis=0) * (1 + 1e-12))
    assert np.max(increments / np.max(np.abs(v), axis=0)) >= true_slope * 0.99


def test_a_jump_has_no_lipschitz_constant() -> None:
    b = increment_bound(sp.sign(Y), [Y])
    assert b.lipschitz == math.inf and b.spread == 2.0
    # whatever the registry would say, a discontinuous function gets none
    wrong = dataclasses.replace(KNOWN_FUNCTIONS["sign"], lipschitz=1.0)
    assert _declared_lipschitz(wrong) == math.inf
    assert _declared_lipschitz(KNOWN_FUNCTIONS["max"]) == 1.0


def test_a_kinked_map_is_proved_through_the_cli(run_cli, tmp_path) -> None:
    code, r = analyse(run_cli, l_spec(tmp_path, "k", ["3*abs(y) - 2*max(y, 0) + sat(5*y)"]),
                      "--map", "F")
    F = r["F"]
    assert code == 0 and F["verdict"] == "proved"
    assert F["metrics"]["lipschitz"] == 10.0
    for d in (0.1, 1.0, 10.0):  # the sampled worst increments stay below 10 δ
        assert F["metrics"][f"phi_tilde({d:g})"] <= 10 * d
