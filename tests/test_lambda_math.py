"""The λ program's mathematics against closed forms, scipy and brute force.

Loop data here come from scipy.signal.lsim of the LTI loop (not from nlverify's engines),
so the program is tested against an independent simulation.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.signal

from nlverify.errors import ModelError
from nlverify.youla.factors import coprime_factors, frequency_grid
from nlverify.youla.hinf import hinf_norm
from nlverify.youla.program import MARGIN, Iteration, ProgramSolution, solve_program
from nlverify.youla.signals import DataLog, ProgramSignals, filtered, program_signals
from nlverify.youla.transfer import Rational

P0 = Rational(np.array([1.0]), np.array([1.0, 1.0]))  # 1/(s+1)
C0 = Rational(np.array([1.0]), np.array([1.0]))  # unity gain
BASIS = [Rational(np.array([1.0]), np.array([1.0])),
         Rational(np.array([1.0]), np.array([1.0, 1.0])),
         Rational(np.array([2.0]), np.array([1.0, 2.0]))]


def tf(num: list[float], den: list[float]) -> Rational:
    return Rational(np.array(num, dtype=float), np.array(den, dtype=float))


def loop_log(plant: Rational, controller: Rational, horizon: float = 10.0, dt: float = 0.01
             ) -> DataLog:
    """Step response of u = C(r − y), y = P u from rest (lsim of the closed-loop maps)."""
    t = np.arange(0.0, horizon + dt / 2, dt)
    r = np.ones_like(t)
    char = np.polyadd(np.polymul(controller.den, plant.den),
                      np.polymul(controller.num, plant.num))
    y = scipy.signal.lsim((np.polymul(plant.num, controller.num), char), r, t)[1]
    u = scipy.signal.lsim((np.polymul(controller.num, plant.den), char), r, t)[1]
    return DataLog(t, np.zeros_like(t), r, np.asarray(u), np.asarray(y), "lsim")


def trapezoid_norm(x: np.ndarray, t: np.ndarray, end: float) -> float:
    keep = t <= end + 1e-9
    return float(np.sqrt(np.trapezoid(x[keep] ** 2, t[keep])))


# ------------------------------------------------------------------ factors

@pytest.mark.parametrize(("plant", "controller"), [
    (tf([1], [1, 1]), tf([1], [1])),
    (tf([1], [1, 0]), tf([2], [1])),                     # integrator plant
    (tf([1, 2], [1, -1, 4]), tf([30, 10], [1, 8])),       # unstable plant, dynamic C0
    (tf([4], [1, 0.4, 4]), tf([1, 1], [1, 10])),          # lightly damped plant
])
def test_bezout_identity_and_stable_factors(plant: Rational, controller: Rational) -> None:
    f = coprime_factors(plant, controller)
    assert f.bezout_residual < 1e-9
    s = 1j * frequency_grid(plant, controller)[1:]  # ω > 0: P0 may have a pole at 0
    np.testing.assert_allclose(f.U(s), f.V(s) * plant(s), rtol=1e-12)
    np.testing.assert_allclose(f.N(s), f.D(s) * controller(s), rtol=1e-12)
    np.testing.assert_allclose(f.U(s) * f.N(s) + f.V(s) * f.D(s), 1.0, atol=1e-9)
    for g in (f.U, f.V, f.N, f.D):
        assert g.proper and np.all(g.poles.real < 0)
    # V D is the nominal sensitivity 1/(1 + P0 C0)
    np.testing.assert_allclose(f.V(s) * f.D(s), 1 / (1 + plant(s) * controller(s)), rtol=1e-9)


def test_controller_family_is_the_youla_formula() -> None:
    f = coprime_factors(P0, C0)
    Q = tf([0.3, 0.1], [1, 2])
    C = f.controller(Q)
    s = 1j * np.logspace(-2, 2, 50)
    expected = (f.N(s) + f.V(s) * Q(s)) / (f.D(s) - f.U(s) * Q(s))
    np.testing.assert_allclose(C(s), expected, rtol=1e-10)
    # every stable Q gives a controller that stabilizes P0
    char = np.polyadd(np.polymul(P0.den, C.den), np.polymul(P0.num, C.num))
    assert np.all(np.roots(char).real < 0)


def test_c0_that_does_not_stabilize_is_refused() -> None:
    with pytest.raises(ModelError, match="C0 does not stabilize P0") as info:
        coprime_factors(tf([1], [1, -1]), tf([0.5], [1]))  # s - 1 + 0.5 has a root at 0.5
    assert info.value.field == "lambda_program.C0"


# ------------------------------------------------------------------ H-infinity norms

@pytest.mark.parametrize("a", [0.01, 0.5, 3.0, 200.0])
def test_first_order_norm(a: float) -> None:
    n = hinf_norm(tf([1], [1, a]))
    assert n.lower <= 1 / a <= n.upper
    assert n.upper - n.lower <= 2e-9 / a


@pytest.mark.parametrize(("zeta", "omega"), [(0.01, 2.0), (0.1, 1.0), (0.3, 50.0),
                                             (0.6, 0.1)])
def test_resonance_peak(zeta: float, omega: float) -> None:
    n = hinf_norm(tf([omega ** 2], [1, 2 * zeta * omega, omega ** 2]))
    peak = 1 / (2 * zeta * np.sqrt(1 - zeta ** 2))
    np.testing.assert_allclose(n.lower, peak, rtol=1e-9)
    assert n.lower <= peak * (1 + 1e-12) and peak <= n.upper
    np.testing.assert_allclose(n.frequency, omega * np.sqrt(1 - 2 * zeta ** 2), rtol=1e-4)


def test_no_resonance_and_feedthrough() -> None:
    overdamped = hinf_norm(tf([1], [1, 2, 1]))  # 1/(s+1)^2: peak 1 at ω = 0
    np.testing.assert_allclose([overdamped.lower, overdamped.upper], 1.0, rtol=1e-8)
    lead = hinf_norm(tf([1, 0.5], [1, 2]))  # |G| rises to 1 at ω = ∞
    np.testing.assert_allclose([lead.lower, lead.upper], 1.0, rtol=1e-8)
    two_peaks = tf([1], [1, 0.02, 1]) * tf([100], [1, 0.2, 100])  # peaks near 1 and 10
    w = np.linspace(0.5, 20, 2_000_001)
    dense = float(np.max(np.abs(two_peaks(1j * w))))
    n = hinf_norm(two_peaks)
    assert n.lower >= dense * (1 - 1e-9) and n.upper >= n.lower


# ------------------------------------------------------------------ signals

def test_filter_against_analytic_responses() -> None:
    a, w = 2.0, 3.0
    g = tf([1], [1, a])
    t = np.arange(0, 5.0 + 1e-9, 0.01)
    ramp = filtered(g, t, t)  # piecewise linear: integrated exactly
    np.testing.assert_allclose(ramp, t / a - 1 / a ** 2 + np.exp(-a * t) / a ** 2, atol=1e-12)
    sine = filtered(g, t, np.sin(w * t))
    exact = (a * np.sin(w * t) - w * np.cos(w * t) + w * np.exp(-a * t)) / (a ** 2 + w ** 2)
    # linear interpolation of sin: error below dt² w² / 8 · ‖G‖∞ = 5.6e-5
    assert np.max(np.abs(sine - exact)) < 0.01 ** 2 * w ** 2 / 8 / a


def test_nominal_data_are_consistent_and_predict_the_error() -> None:
    """On data of the nominal plant Q_p = 0: η₁ = 0, and D ξ is the measured error r − y."""
    f = coprime_factors(P0, C0)
    log = loop_log(P0, C0)
    s = program_signals(f, BASIS, log)
    assert np.max(np.abs(s.eta1)) < 1e-5
    np.testing.assert_allclose(s.track_0, log.y_hat - log.y, atol=1e-5)


# ------------------------------------------------------------------ the program

def _accepted(solution: ProgramSolution) -> list[Iteration]:
    return [it for it in solution.iterations if it.accepted]


def _original_constraints_hold(s: ProgramSignals, gamma: float, times: list[float],
                               lam: np.ndarray) -> bool:
    eta2 = s.eta2_0 + s.eta2_basis @ lam
    return bool(np.sum(np.abs(lam)) <= 1 / gamma and all(
        trapezoid_norm(s.eta1, s.t, t) <= gamma * trapezoid_norm(eta2, s.t, t) for t in times))


def _binding_problem() -> ProgramSignals:
    """Objective ‖η₂(λ)‖ itself: the reverse-convex constraint binds at the optimum,
    whose value is ‖η₁‖_T / γ."""
    t = np.linspace(0, 4, 401)
    e0 = np.exp(-t) + 0.5
    basis = np.column_stack([np.sin(t), np.cos(2 * t) * 0.8])
    eta1 = 0.3 * np.ones_like(t)
    return ProgramSignals(t, np.zeros_like(t), eta1, e0, basis, e0, -basis)


def test_ccp_iterates_feasible_and_monotone_on_a_binding_constraint() -> None:
    s, gamma, times = _binding_problem(), 0.5, [1.0, 2.0, 4.0]
    sol = solve_program(s, gamma, times, 4.0, 1 / gamma * (1 - 1e-9), tolerance=1e-10)
    assert sol.status == "solved"
    kept = _accepted(sol)
    assert len(kept) >= 3  # the procedure had work to do
    objectives = [it.objective for it in kept]
    assert all(b <= a for a, b in itertools.pairwise(objectives))
    for it in kept:
        assert _original_constraints_hold(s, gamma, times, np.array(it.lam))
    # the optimum touches the constraint at t = T: objective = ‖η₁‖_T / γ (+ margin)
    bound = trapezoid_norm(s.eta1, s.t, 4.0) / gamma
    assert bound <= sol.objective <= bound * (1 + 10 * MARGIN) + 1e-7


def test_two_element_basis_against_brute_force_grid() -> None:
    f = coprime_factors(P0, C0)
    plant = tf([1], [0.2, 1.2, 1])  # P0 with an unmodelled lag
    basis = [BASIS[0], BASIS[2]]
    s = program_signals(f, basis, loop_log(plant, C0))
    gamma, times = 0.8, [2.5, 5.0, 10.0]
    sol = solve_program(s, gamma, times, 10.0, 1 / gamma * (1 - 1e-9))
    assert sol.status == "solved"
    h = 1 / gamma / 400
    axis = np.arange(-1 / gamma, 1 / gamma + h / 2, h)
    lam = np.array([(a, b) for a in axis for b in axis if abs(a) + abs(b) <= 1 / gamma])

    def norms(x0: np.ndarray, X: np.ndarray, end: float) -> np.ndarray:
        """‖x0 + X λ‖ on [0, end] for every grid λ, by Gram matrices (trapezoid)."""
        keep = s.t <= end + 1e-9
        tt = s.t[keep]
        wt = np.zeros_like(tt)
        wt[:-1] += np.diff(tt) / 2
        wt[1:] += np.diff(tt) / 2
        x0, X = x0[keep], X[keep]
        G, c, d = X.T @ (wt[:, None] * X), X.T @ (wt * x0), x0 @ (wt * x0)
        return np.sqrt(np.maximum(d + 2 * lam @ c + np.einsum("ni,ij,nj->n", lam, G, lam), 0))

    objective = norms(s.track_0, -s.track_basis, 10.0)
    feasible = np.all([trapezoid_norm(s.eta1, s.t, t) <= gamma * norms(s.eta2_0, s.eta2_basis, t)
                       for t in times], axis=0)
    k = int(np.argmin(np.where(feasible, objective, np.inf)))
    best, best_lam = objective[k], lam[k]
    w = np.sqrt(np.diff(s.t, prepend=s.t[0]) / 2 + np.diff(s.t, append=s.t[-1]) / 2)
    lipschitz = np.linalg.norm(w[:, None] * s.track_basis, 2)
    # the CCP optimum is no worse than the grid's, and the grid's is within its resolution
    assert sol.objective <= best + 1e-9
    assert sol.objective >= best - lipschitz * h * np.sqrt(2) / 2
    np.testing.assert_allclose(sol.lam, best_lam, atol=2 * h)


def test_large_gamma_keeps_lambda_zero() -> None:
    f = coprime_factors(P0, C0)
    s = program_signals(f, BASIS, loop_log(tf([1], [0.2, 1.2, 1]), C0))
    sol = solve_program(s, 1e9, [5.0, 10.0], 10.0, 1e-9 * (1 - 1e-9))
    assert sol.status == "solved"
    assert not np.any(sol.lam)
    assert "λ* = 0" in sol.reason
    assert sol.objective == sol.objective_0


def test_inconsistent_data_name_the_failing_checkpoint() -> None:
    f = coprime_factors(P0, C0)
    s = program_signals(f, BASIS, loop_log(tf([10], [1, 1]), C0))  # gain 10, not 1
    gamma, times = 0.5, [2.5, 5.0, 10.0]
    sol = solve_program(s, gamma, times, 10.0, 1 / gamma * (1 - 1e-9))
    assert sol.status == "infeasible" and sol.failing is not None
    assert sol.failing.t == 2.5
    eta1 = trapezoid_norm(s.eta1, s.t, 2.5)
    # γ‖η₂(λ)‖ is convex in λ: its maximum over the ℓ₁ ball is at a vertex ±eᵢ/γ
    vertices = [sign * np.eye(3)[i] / gamma for i in range(3) for sign in (1, -1)]
    reach = max(gamma * trapezoid_norm(s.eta2_0 + s.eta2_basis @ v, s.t, 2.5)
                for v in vertices)
    np.testing.assert_allclose([sol.failing.eta1_norm, sol.failing.reachable], [eta1, reach],
                               rtol=1e-9)
    assert reach < eta1
