"""The λ program on a built system: data, signals, the procedure, the closed loop."""

from __future__ import annotations

import time

import numpy as np

from nlverify.evidence import LambdaCheckpoint, LambdaIteration, LambdaProgramEvidence
from nlverify.model.system import System
from nlverify.spec.models import LambdaSimulation
from nlverify.youla.factors import combination
from nlverify.youla.loop import LoopRun, simulate_loop
from nlverify.youla.program import ProgramSolution, solve_program
from nlverify.youla.setup import LambdaSetup, lambda_setup
from nlverify.youla.signals import DataLog, program_signals, trapezoid_weights, truncated_norm
from nlverify.youla.transfer import Rational

FILTERING = ("scipy lsim of each filter on the piecewise-linear interpolation of the "
             "samples (exact continuous-time integration); trapezoidal truncated norms")
SIMULATION = ("nlverify reference engine (solve_ivp DOP853, rtol 1e-9, atol 1e-12), "
              "continuous controller u = C(r - y)")


def tracking_error(log: DataLog, horizon: float) -> float:
    """‖ŷ − y‖₂ on [0, horizon] (trapezoidal)."""
    return truncated_norm(log.y_hat - log.y, trapezoid_weights(log.t, horizon))


def _data(system: System, setup: LambdaSetup) -> tuple[DataLog, LoopRun | None]:
    if isinstance(setup.data, LambdaSimulation):
        sim = setup.data
        run = simulate_loop(system, setup.factors.C0, sim.horizon, sim.dt, sim.disturbance)
        return run.log, run
    return setup.data, None


def _nominal_stable(setup: LambdaSetup, C: Rational) -> bool:
    """C is proper and the loop of P0 and C has its poles in Re s < 0."""
    if not C.proper:
        return False
    P0 = setup.factors.P0
    char = np.polyadd(np.polymul(P0.den, C.den), np.polymul(P0.num, C.num))
    roots = np.roots(char) if np.trim_zeros(char, "f").size > 1 else np.zeros(0)
    return bool(np.all(roots.real < 0))


def analyse(system: System, *, max_iterations: int, tolerance: float,
            min_improvement: float) -> LambdaProgramEvidence:
    """Solve the spec's λ program and close the loop under C(λ*).

    The data run under C₀ (or, for a CSV log, a simulation of the spec's plant under C₀
    with its reference) is the baseline of the measured improvement.
    """
    setup = lambda_setup(system)
    started = time.perf_counter()
    log, data_run = _data(system, setup)
    if data_run is not None and data_run.diverged:
        solution = diverged_data(setup, data_run.escape_time)
    else:
        signals = program_signals(setup.factors, setup.basis, log)
        solution = solve_program(signals, setup.gamma, setup.checkpoints, setup.horizon,
                                 setup.budget, max_iterations=max_iterations,
                                 tolerance=tolerance, min_improvement=min_improvement)
    solve_s = time.perf_counter() - started
    lam = solution.lam
    C = setup.factors.controller(combination(setup.basis, lam))
    measured_c0 = measured = escape = None
    if solution.status == "solved" and np.any(lam) and _nominal_stable(setup, C):
        if data_run is None:
            dt = float(log.t[1] - log.t[0])
            data_run = simulate_loop(system, setup.factors.C0, setup.horizon, dt, {})
            disturbance: dict[str, float] = {}
        else:
            assert isinstance(setup.data, LambdaSimulation)
            dt, disturbance = setup.data.dt, dict(setup.data.disturbance)
        if not data_run.diverged:  # a CSV log's C0 may not stabilize the spec's plant
            updated = simulate_loop(system, C, setup.horizon, dt, disturbance)
            measured_c0 = tracking_error(data_run.log, setup.horizon)
            measured = None if updated.diverged else tracking_error(updated.log,
                                                                     setup.horizon)
            escape = updated.escape_time
    return _evidence(setup, solution, C, log, measured_c0, measured, escape, solve_s)


def _finite(value: float) -> float | None:
    return value if np.isfinite(value) else None


def diverged_data(setup: LambdaSetup, escape: float | None) -> ProgramSolution:
    """The spec's plant diverges under C0: it is not a plant C0 stabilizes, so it has no
    stable Q_p at all and no λ is consistent with it."""
    zero = np.zeros(len(setup.basis))
    return ProgramSolution("data_diverged", zero, float("nan"), float("nan"), setup.budget,
                           (), (), None, f"the spec's plant under C0 diverges (escape at "
                           f"t = {escape:.4g}): C0 does not stabilize it, so no stable Q_p "
                           "describes it")


def _evidence(setup: LambdaSetup, solution: ProgramSolution, C: Rational, log: DataLog,
              measured_c0: float | None, measured: float | None, escape: float | None,
              solve_s: float) -> LambdaProgramEvidence:
    lam = solution.lam
    uppers = [n.upper for n in setup.basis_norms]
    return LambdaProgramEvidence(
        status=solution.status, reason=solution.reason, gamma=setup.gamma,
        budget=solution.budget, lam=[float(v) for v in lam],
        small_gain=float(setup.gamma * np.sum(np.abs(lam))),
        small_gain_certified=float(setup.gamma * np.sum(np.abs(lam) * np.asarray(uppers))),
        basis_norms=uppers, bezout_residual=setup.factors.bezout_residual,
        iterations=[LambdaIteration(lam=list(i.lam), objective=i.objective, status=i.status,
                                    accepted=i.accepted, solve_time_s=i.solve_time_s)
                    for i in solution.iterations],
        checkpoints=[LambdaCheckpoint(t=c.t, eta1_norm=c.eta1_norm,
                                      gamma_eta2_norm=c.gamma_eta2_norm,
                                      reachable=c.reachable, satisfied=c.satisfied)
                     for c in solution.checkpoints],
        failing_checkpoint=None if solution.failing is None else solution.failing.t,
        horizon=setup.horizon, predicted_error_c0=_finite(solution.objective_0),
        predicted_error=_finite(solution.objective), measured_error_c0=measured_c0,
        measured_error=measured, measured_escape_time=escape,
        nominal_stable=_nominal_stable(setup, C), controller=C.to_json(),
        data=log.source, filtering=FILTERING, simulation=SIMULATION, solve_time_s=solve_s)
