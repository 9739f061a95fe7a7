"""Soundness harness (issue 19): no false ``proved`` and no false ``falsified``.

Hypothesis draws loops of the classes the audit found (kinks; polytopes over non-affine
parameters and states boxes over sin, abs, divisions; scalar maps with large constants;
slow LTI loops in montecarlo; the damping design's "(proved)" bounds) and random
polynomial loops of 1 to 3 states with random disturbance boxes, runs the tool on each
through its library API (a few per class through the CLI too), and judges every verdict
by an oracle independent of the code under test (tests/soundness/oracles.py: exact
eigenvalues, solve_ivp at rtol 1e-10 from the claimed sets under bang-bang and constant
vertex disturbances, sympy for sup |F'| and growth degrees).

Reproducible: ``derandomize=True`` and no example database, so CI draws the same loops
every run. No shrinking: a shrink re-runs the tool dozens of times; instead every false
claim of the run is collected and reported at the end (set ``SOUNDNESS_FINDINGS=DIR`` to
have each written there as a corpus case). ``too_slow`` is suppressed because each draw
computes its truth (exact eigenvalues, simulations) in the strategy, by design.

Draws: kink 40, polynomial 16, piecewise polynomial 8, robust region 12, polytope 45,
states box 16, map 80, montecarlo 8, design 25, Taylor models 12, sampled loops 16,
sampled rate sweeps 4, Lur'e loops 24, contraction 20, step-response requirements 8,
harmonic reductions 4 (330; fewer kink, polynomial and states-box
draws than before, for the CI budget: the corpus keeps every case they found),
plus 2 per class through the CLI.
The regression corpus (tests/soundness/corpus) keeps every false claim found, with its
truth, and is re-judged on every run.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from tests.soundness import draws, oracles
from tests.soundness.cases import Case, Outcome, judge, outcome_from_cli, run_case

CORPUS = Path(__file__).resolve().parent / "soundness" / "corpus"

pytestmark = pytest.mark.usefixtures("kernel_cache")


def _settings(n: int, *extra: HealthCheck) -> settings:
    return settings(max_examples=n, deadline=None, derandomize=True, database=None,
                    phases=[Phase.explicit, Phase.generate],
                    suppress_health_check=[HealthCheck.too_slow, *extra])


def _keep(case: Case, found: list[str]) -> None:
    folder = os.environ.get("SOUNDNESS_FINDINGS")
    if folder:
        Path(folder).mkdir(parents=True, exist_ok=True)
        kept = Case(case.kind, case.name, case.spec, case.truth, note="; ".join(found))
        (Path(folder) / f"{case.name}.yaml").write_text(kept.to_yaml())


def _harness(strategy: st.SearchStrategy[Case], n: int) -> None:
    """Run ``n`` draws of ``strategy`` and fail with every false claim found."""
    findings: list[str] = []
    counts: dict[str, int] = {}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)

        @_settings(n)
        @given(strategy)
        def draw(case: Case) -> None:
            outcome = run_case(case, folder)
            for r in outcome.results.values():
                counts[r.get("verdict", "")] = counts.get(r.get("verdict", ""), 0) + 1
            found = judge(case, outcome)
            if found:
                _keep(case, found)
                findings.append(f"{case.name}: " + " | ".join(found) + f"\n{case.spec}"
                                f"truth: {case.truth}")

        draw()
    print(f"verdicts over {n} draws: {counts}")
    assert not findings, f"{len(findings)} false claims:\n\n" + "\n\n".join(findings)


# --- the draws, one test per class so that xdist spreads them --------------------------------

@pytest.mark.slow
def test_kinks_no_false_claim() -> None:
    _harness(draws.kink_cases(), 40)


@pytest.mark.slow
def test_polynomial_loops_no_false_claim() -> None:
    _harness(draws.polynomial_cases(), 16)


@pytest.mark.slow
def test_piecewise_polynomial_loops_no_false_claim() -> None:
    _harness(draws.polynomial_cases(piecewise=True), 8)


@pytest.mark.slow
def test_robust_regions_no_false_claim() -> None:
    _harness(draws.robust_cases(), 12)


@pytest.mark.slow
def test_lure_loops_no_false_claim() -> None:
    _harness(draws.lure_cases(), 24)


@pytest.mark.slow
def test_taylor_models_no_false_claim() -> None:
    _harness(draws.taylor_cases(), 12)


@pytest.mark.slow
def test_polytopes_no_false_claim() -> None:
    _harness(draws.polytope_cases(), 45)


@pytest.mark.slow
def test_states_boxes_no_false_claim() -> None:
    _harness(draws.states_box_cases(), 16)


@pytest.mark.slow
def test_maps_no_false_claim() -> None:
    _harness(draws.map_cases(), 80)


@pytest.mark.slow
def test_slow_lti_montecarlo_no_false_claim() -> None:
    _harness(draws.montecarlo_cases(), 8)


@pytest.mark.slow
def test_design_bounds_no_false_claim() -> None:
    _harness(draws.design_cases(), 25)


@pytest.mark.slow
def test_sampled_loops_no_false_claim() -> None:
    _harness(draws.sampled_cases(), 16)


@pytest.mark.slow
def test_sampled_sweeps_no_false_claim() -> None:
    _harness(draws.sampled_sweep_cases(), 4)


@pytest.mark.slow
def test_contraction_no_false_claim() -> None:
    _harness(draws.contraction_cases(), 20)


def test_requirements_no_false_claim() -> None:
    _harness(draws.requirements_cases(), 8)


@pytest.mark.slow
def test_harmonics_no_false_claim() -> None:
    _harness(draws.harmonics_cases(), 4)


STRATEGIES = {"kink": draws.kink_cases, "polynomial": draws.polynomial_cases,
              "polytope": draws.polytope_cases, "states_box": draws.states_box_cases,
              "map": draws.map_cases, "montecarlo": draws.montecarlo_cases,
              "design": draws.design_cases, "robust": draws.robust_cases,
              "taylor": draws.taylor_cases, "sampled": draws.sampled_cases,
              "lure": draws.lure_cases, "contraction": draws.contraction_cases,
              "requirements": draws.requirements_cases,
              "harmonics": draws.harmonics_cases}


@pytest.mark.slow
@pytest.mark.parametrize("kind", list(STRATEGIES))
def test_through_the_cli_no_false_claim(kind: str, run_cli: Callable[..., tuple[int, str,
                                                                                   str]],
                                        tmp_path: Path) -> None:
    """Two draws per class through ``nlverify check --json`` / ``design damping --json``
    (verdicts and metrics only: the CLI's JSON has no evidence, so the judges needing the
    claimed P see just the verdict). ``function_scoped_fixture`` is suppressed: run_cli
    reads the captured output afresh on every call, so sharing it across draws is safe."""
    findings: list[str] = []

    @_settings(2, HealthCheck.function_scoped_fixture)
    @given(STRATEGIES[kind]())
    def draw(case: Case) -> None:
        outcome = outcome_from_cli(run_cli, case, tmp_path)
        found = judge(case, outcome)
        if found:
            findings.append(f"{case.name}: {found}\n{case.spec}")

    draw()
    assert not findings, "\n\n".join(findings)


# --- the regression corpus -------------------------------------------------------------------

def _corpus() -> list[Path]:
    return sorted(CORPUS.glob("*.yaml"))


@pytest.mark.parametrize("path", _corpus(), ids=lambda p: p.stem)
def test_corpus_case_has_no_false_claim(path: Path, tmp_path: Path) -> None:
    """Every false claim the harness (or the audit of issue 19) found, re-judged."""
    case = Case.from_yaml(path.read_text())
    found = judge(case, run_case(case, tmp_path))
    assert not found, f"{case.note}\nstill: {found}"


def test_corpus_cases_are_well_formed() -> None:
    assert _corpus(), "the corpus is empty"
    for path in _corpus():
        case = Case.from_yaml(path.read_text())
        assert case.kind in STRATEGIES and case.note and case.spec.startswith("nlverify: 1")


# --- each oracle catches a planted false claim -----------------------------------------------

def test_linearization_oracle_refutes_wrong_verdicts() -> None:
    assert oracles.linearization_refutes("proved", 0.5, None)
    assert oracles.linearization_refutes("proved", 0.0, None)
    assert oracles.linearization_refutes("proved", -1.0, 1.5)  # rate above −max Re λ
    assert oracles.linearization_refutes("falsified", -1.0, None)
    assert oracles.linearization_refutes("proved", -1.0, 0.999) is None
    assert oracles.linearization_refutes("falsified", 1e-3, None) is None


def test_sweep_point_oracle_refutes_wrong_verdicts() -> None:
    assert oracles.sweep_point_refutes("no_counterexample", 1.0005, 1.0005)  # the bug
    assert oracles.sweep_point_refutes("falsified", 0.9, 0.9)
    assert oracles.sweep_point_refutes("falsified", 1.2, 1.1)  # a wrong radius carried
    assert oracles.sweep_point_refutes("falsified", 1.2, None)
    assert oracles.sweep_point_refutes("falsified", 1.2, 1.2) is None
    assert oracles.sweep_point_refutes("no_counterexample", 0.9, 0.9) is None


def test_sampled_oracle_refutes_wrong_verdicts() -> None:
    # x' = x + u under u = -3 e (a gain as 3(s + 1)/(s + 1)) at 1 Hz: pole 3 - 2e, unstable
    radius = oracles.sampled_loop_radius(np.array([[1.0]]), np.array([[1.0]]), [3.0, 3.0],
                                         [1.0, 1.0], 1.0, "zoh")
    assert radius == pytest.approx(2 * np.e - 3, rel=1e-9)
    assert oracles.sampled_refutes("proved", radius, None)
    assert oracles.sampled_refutes("falsified", radius, None) is None
    assert oracles.sampled_refutes("falsified", 0.9, None)
    assert oracles.sampled_refutes("proved", 0.9, 0.8)  # ρ below the radius
    assert oracles.sampled_refutes("proved", 0.9, 0.91) is None


def test_exact_eigenvalues() -> None:
    m = oracles.exact_matrix([[0, 1], [-6, -5]])
    assert sorted(e.real for e in oracles.eigenvalues(m)) == pytest.approx([-3, -2])
    assert oracles.abscissa(oracles.exact_matrix([[1, 10], [0, -1]])) == pytest.approx(1)


def _kink_truth(*rhs: str) -> oracles.SwitchedTruth:
    from tests.soundness.cases import _numeric

    states = [f"x{i + 1}" for i in range(len(rhs))]
    return oracles.switched_truth(_numeric({"states": states, "rhs": list(rhs)}), len(rhs))


def test_switched_oracle_sees_the_unstable_side_of_a_kink() -> None:
    # x' = max(x, −3x) is x' = x for x > 0 (the issue's loop): unstable, though the
    # "average" Jacobian (1 − 3)/2 = −1 is stable; x' = max(−x, −2x) decays on both sides
    assert _kink_truth("Max(x1, -3*x1)").stable is False
    assert _kink_truth("Max(-x1, -2*x1)").stable is True
    # x'' + x' + 2x + |x| = 0: pieces with stiffness 3 and 1, damped: stable; with
    # negative damping it grows
    assert _kink_truth("x2", "-2*x1 - x2 - Abs(x1)").stable is True
    assert _kink_truth("x2", "-2*x1 + x2 - Abs(x1)").stable is False


def test_quadratic_decay_oracle_refutes_a_rate_too_fast() -> None:
    def f(x: np.ndarray) -> np.ndarray:
        return np.array([-x[0]])

    P = np.eye(1)
    assert oracles.quadratic_decay_refutes(f, P, np.zeros(1), 1.0) is None
    assert oracles.quadratic_decay_refutes(f, P, np.zeros(1), 1.1) is not None


def _scalar_loop(expr: str, bound: float) -> oracles.Loop:
    x, d = sp.symbols("x1 d1", real=True)
    return oracles.Loop.from_sympy([sp.sympify(expr, locals={"x1": x, "d1": d})], [x], [d],
                                   [bound])


def test_level_set_oracle_refutes_a_bound_too_small() -> None:
    # x' = −x + d, |d| <= 1: {x² <= 1} is invariant and attracting, {x² <= 0.81} is not
    loop = _scalar_loop("-x1 + d1", 1.0)
    assert oracles.level_set_refutes(loop, np.eye(1), np.zeros(1), 1.0) is None
    assert oracles.level_set_refutes(loop, np.eye(1), np.zeros(1), 0.81) is not None
    # the claimed box must contain the reachable set
    assert oracles.level_set_refutes(loop, np.eye(1), np.zeros(1), 1.0,
                                     box={0: (-0.9, 0.9)}) is not None
    # an unstable loop escapes
    assert oracles.level_set_refutes(_scalar_loop("x1 + d1", 0.1), np.eye(1), np.zeros(1),
                                     1.0) is not None


def test_region_of_attraction_oracle_refutes_a_region_too_large() -> None:
    # x' = −x + x³ converges exactly from |x| < 1
    loop = _scalar_loop("-x1 + x1**3 + 0*d1", 0.0)
    assert oracles.region_of_attraction_refutes(loop, np.eye(1), np.zeros(1), 0.8) is None
    assert oracles.region_of_attraction_refutes(loop, np.eye(1), np.zeros(1), 1.2) is not None


def test_contraction_oracle_refutes_a_metric_that_does_not_contract() -> None:
    x, d = sp.symbols("x1 d1", real=True)
    jac = sp.Matrix([[-1 + 3 * x**2 * d]])  # x' = −x + x³d: J = −1 + 3x²d
    box = [(-0.5, 0.5), (-0.2, 0.2)]  # |3x²d| <= 0.15: rate 0.85 holds, 0.9 does not
    assert oracles.contraction_refutes(jac, [x, d], box, np.eye(1), 0.85) is None
    assert oracles.contraction_refutes(jac, [x, d], box, np.eye(1), 0.9) is not None
    assert oracles.contraction_refutes(jac, [x, d], [(-1.0, 1.0), (-1.0, 1.0)], np.eye(1),
                                       0.0) is not None


def test_polytope_oracle_refutes_a_non_affine_interior() -> None:
    # a11 = −1 + 4(p³ − p) on p in [−1, 1]: −1 at both vertices and the midpoint, but
    # 4(p³ − p) reaches 8/(3√3) ≈ 1.54 at p = −1/√3, so the interior is unstable
    p, x1, x2 = sp.symbols("p x1 x2", real=True)
    jac = sp.Matrix([[-1 + 4 * (p**3 - p), 0], [0, -1]])
    box = {p: (-1.0, 1.0)}
    assert oracles.polytope_refutes(jac, box, np.eye(2), 0.5) is not None
    safe = sp.Matrix([[-1 + (p**3 - p) / 4, 0], [0, -1]])
    assert oracles.polytope_refutes(safe, box, np.eye(2), 0.5) is None
    # a claimed rate too fast for P = I
    assert oracles.polytope_refutes(safe, box, np.eye(2), 0.99) is not None


def test_map_oracle_refutes_wrong_map_verdicts() -> None:
    y = draws.Y
    rational = oracles.rational_map_truth(30000 * y / (1 + y**2), y)
    assert rational.stable and rational.lipschitz == pytest.approx(30000)
    assert oracles.map_refutes("falsified", rational, {}) is not None
    assert oracles.map_refutes("proved", rational, {"lipschitz": 20000.0}) is not None
    assert oracles.map_refutes("proved", rational, {"lipschitz": 30000.0}) is None
    cubic = oracles.rational_map_truth(y**3 - y, y)
    assert not cubic.stable and cubic.growth_order == 2
    assert oracles.map_refutes("proved", cubic, {}) is not None
    assert oracles.map_refutes("falsified", cubic, {"growth_order": 1.0}) is not None
    kinks = oracles.piecewise_linear_truth(3 * sp.Abs(y - 1) - sp.Max(y, 0), y, [0, 1])
    assert kinks.lipschitz == pytest.approx(4) and kinks.stable
    sat = oracles.piecewise_linear_truth(5 * sp.Min(sp.Max(y, -1), 1), y, [-1, 1])
    assert sat.spread == pytest.approx(10)
    assert oracles.map_refutes("proved", sat, {"lipschitz": 5.0, "spread": 9.0}) is not None


def test_montecarlo_and_poles_oracles() -> None:
    stable, unstable = np.array([-0.002, -1.0]), np.array([0.01, -1.0])
    assert oracles.montecarlo_refutes("falsified", stable) is not None
    assert oracles.montecarlo_refutes("falsified", unstable) is None
    assert oracles.poles_refutes("proved", unstable) is not None
    assert oracles.poles_refutes("falsified", stable) is not None


def test_lower_bound_oracle_refutes_the_square_of_an_interval() -> None:
    # β = (c + d)² with |d| <= 2, c = 1.5: β vanishes at d = −1.5; "|β| ≥ 1/10000" is false
    y, d = sp.symbols("y d1", real=True)
    beta = (sp.Rational(3, 2) + d) ** 2
    assert oracles.min_abs_over_interval(beta, d, -2.0, 2.0) == 0
    assert oracles.lower_bound_refutes(beta, sp.Rational(1, 10000), [y], d, (-2.0, 2.0),
                                       [[0.0]]) is not None
    beta = (3 + d) ** 2  # min 1 at d = −2
    assert oracles.lower_bound_refutes(beta, sp.Integer(1), [y], d, (-2.0, 2.0),
                                       [[0.0]]) is None


def test_design_lyapunov_oracle_refutes_a_wrong_gain_or_P() -> None:
    # y' = u: A = 0, B = 1; K = 1 and P = 1/2 give Q = 1
    assert oracles.lyapunov_design_refutes([[0]], [[1]], [[1.0]], [[0.5]]) is None
    assert oracles.lyapunov_design_refutes([[0]], [[1]], [[1.0]], [[-0.5]]) is not None
    assert oracles.lyapunov_design_refutes([[0]], [[1]], [[-1.0]], [[0.5]]) is not None


def test_judge_reports_a_planted_false_verdict_of_each_kind() -> None:
    """The judges read the tool's result format: a planted wrong verdict is reported."""
    mc = Case("montecarlo", "planted", "", {"poles": [[-0.002, 0.0]]})
    assert judge(mc, Outcome({"montecarlo:loop": {"verdict": "falsified"}}))
    kink = Case("kink", "planted", "", {"states": ["x1"], "rhs": ["Max(x1, -x1)"],
                                        "stable": False, "exponent": 5.0,
                                        "piece_abscissae": [1.0, -1.0]})
    assert judge(kink, Outcome({"lyapunov:linearization": {"verdict": "proved"}}))
    mp = Case("map", "planted", "", {"stable": True, "lipschitz": 3e4, "spread": 3e4,
                                     "growth_order": None})
    assert judge(mp, Outcome({"incremental:F": {"verdict": "falsified", "metrics": {}}}))
    design = Case("design", "planted", "", {"states": ["y"], "beta": "(3/2 + d1)**2",
                                            "beta_disturbance": "d1", "box": [-2.0, 2.0]})
    claim = {"checks": ["β is positive for every admissible d: |β| ≥ 1/10000 > 0 (proved)"]}
    assert judge(design, Outcome({"design:checks": {"verdict": "", "evidence": claim}}))
    assert judge(mc, Outcome({}, error="PolynomialError: boom"))
    # x' = −x + x³ + d, |d| <= 0.1: invariant only up to |x| = 0.9456 (V = x² = 0.894)
    robust = Case("robust", "planted", "", {"states": ["x1"], "disturbances": ["d1"],
                                            "bounds": [0.1], "rhs": ["-x1 + x1**3 + d1"]})
    box = {"x1_out_min": -0.96, "x1_out_max": 0.96, "x1_in_min": -0.2, "x1_in_max": 0.2}
    claim = {"verdict": "proved", "evidence": {
        "P": [[1.0]], "center": [0.0], "level": 0.92, "margins": {"epsilon": 1e-3},
        "bounds": {"level_in": 0.04, **box}}}
    assert judge(robust, Outcome({"lyapunov:robust_region": claim}))


def test_lure_judge_refutes_planted_false_claims() -> None:
    from tests.soundness.cases import _judge_lure

    # x1' = x2, x2' = -x1 - x2 - 10 sat(x1) + d1 (|d1| <= 0.5), stable for every slope in
    # [0, 1]; and the same with +10 sat(x1): A + kBC unstable for k > 0.1
    def truth(g: float) -> dict:
        return {"states": ["x1", "x2"], "disturbances": ["d1"], "bounds": [0.5],
                "function": "sat", "A": [[0, 1], [-1, -1]], "B": [[0], [g]], "C": [[1, 0]],
                "E": [[0], [1]], "sector": [0.0, 1.0],
                "rhs": ["x2", f"-x1 - x2 + ({g})*Min(Max(x1, -1), 1) + d1"]}

    def claim(level: float, box: float, gain: float, target: str = "circle") -> dict:
        return {"verdict": "proved", "metrics": {"l2_gain": gain}, "evidence": {
            "P": [[1.5, 0.5], [0.5, 1.0]], "center": [0.0, 0.0], "level": level,
            "region": {"x1": [-box, box], "x2": [-box, box]},
            "rechecked": {"channels": [{"c": [1.0, 0.0]}],
                          "multipliers": {"q": [0.0]}}}}

    unstable = _judge_lure(truth(10.0), "lyapunov:popov", claim(1.0, 2.0, 10.0))
    assert "eigenvalue" in (unstable or "")
    # verdict only (the CLI's JSON): the slopes are still checked
    assert "eigenvalue" in (_judge_lure(truth(10.0), "lyapunov:circle",
                                        {"verdict": "proved", "metrics": {}}) or "")
    # the L2 gain of x2' = -x1 - x2 + d1 alone (k = 0) is 1: a claimed 0.5 is refuted
    assert "L2 gain" in (_judge_lure(truth(-10.0), "lyapunov:popov", claim(1e3, 1e2, 0.5))
                         or "")
    # a level far too small for |d1| <= 0.5: V' > 0 on its boundary
    assert "V'" in (_judge_lure(truth(-10.0), "lyapunov:popov", claim(1e-4, 1.0, 10.0)) or "")


def test_taylor_judge_refutes_planted_false_regions() -> None:
    from tests.soundness.cases import _judge_taylor

    # x' = -x + sin(x)*x**2: V' = 2x(-x + x^2 sin x) > 0 where x sin x > 1 (|x| > 1.12)
    truth = {"states": ["x1"], "disturbances": [], "bounds": [],
             "rhs": ["-x1 + sin(x1)*x1**2"]}

    def claim(level: float, region: list[float]) -> dict:
        return {"verdict": "proved", "evidence": {
            "P": [[1.0]], "center": [0.0], "level": level,
            "rechecked": {"taylor_region": {"x1": region}}}}

    target = "lyapunov:region_of_attraction"
    assert "V'" in (_judge_taylor(truth, target, claim(4.0, [-3, 3])) or "")
    assert "leaves the Taylor region" in (_judge_taylor(truth, target, claim(1.0, [-0.5, 0.5]))
                                          or "")
    assert _judge_taylor(truth, target, claim(1.0, [-1, 1])) is None
