"""What a user asks of an adaptive loop, from its nominal trajectory and its frozen twin.

The adaptive loop (the ``adaptive`` controller form) and its frozen design (ψ̂' = 0 from
ψ̂(0) = ψ, the exact cancellation: y = T r) are simulated by the montecarlo check's
engine without disturbance, on the same grid, traces kept. From them: boundedness of
every loop state (ψ̂ included) over [0, T], the tracking error sup |y − r| over the final
window, the transient peaks of |y − r| and |u| against the frozen design's, the final
parameter error max_i |ψ_i − ψ̂_i(T)| and the excitation of W over the final window: the
Gram matrix (1/L) ∫ W Wᵀ dt over the window of length L, whose smallest eigenvalue is
positive exactly when W excites every direction of ψ there (a finite-window proxy of
persistent excitation; ψ̂ → ψ needs it). Draws over ψ̂(0) run in the nominal batch;
draws over spec parameters (the true θ, γ) rebuild the system per draw.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping

import numpy as np

from nlverify.errors import UsageError
from nlverify.evidence import NoteEvidence
from nlverify.falsify.options import AdaptiveOptions, MonteCarloOptions
from nlverify.falsify.simulate import Simulator
from nlverify.model.adaptive import AdaptiveLoop
from nlverify.model.system import System
from nlverify.sim.disturbances import draw
from nlverify.sim.engine import simulate_batch
from nlverify.sim.vectorized import Trace
from nlverify.verdicts import CheckResult, Verdict

Rebuild = Callable[[Mapping[str, float | str]], System]


@dataclasses.dataclass(frozen=True)
class Run:
    """One trajectory's adaptive metrics (peaks over [0, T], the rest at or near T)."""

    bounded: bool
    peak_error: float
    peak_u: float
    window_error: float
    psi_error: float
    sup_psi_hat: float
    excitation: float  # λ_min of the window's Gram matrix of W
    excitation_ratio: float  # λ_min / λ_max (0 when W vanishes on the window)
    escape_time: float


@dataclasses.dataclass(frozen=True)
class Report:
    """The nominal run, its frozen twin and the draws."""

    nominal: Run
    frozen: Run
    draws: tuple[tuple[dict[str, float], Run], ...]
    window: tuple[float, float]


def check_options(system: System, options: AdaptiveOptions | None) -> None:
    """Refuse adaptive options that name what the loop does not have."""
    view = AdaptiveLoop.of(system)
    if options is None:
        return
    if view is None:
        raise UsageError(f"montecarlo adaptive: the '{system.controller_form}' controller is "
                         "not adaptive (controller.adaptive)")
    for name in options.initial:
        if name not in view.names:
            raise UsageError(f"montecarlo adaptive.initial: '{name}' is not an entry of psi "
                             f"(entries: {', '.join(view.names)})")
    for name in options.parameters:
        if name not in system.parameters:
            raise UsageError(f"montecarlo adaptive.parameters: no parameter '{name}' "
                             f"(parameters: {', '.join(sorted(system.parameters))})")


def evaluate(system: System, options: MonteCarloOptions, seed: int,
             rebuild: Rebuild | None, fixed: Mapping[str, float | str]) -> Report:
    """Simulate the nominal loop, the frozen design and the draws; their metrics
    (``fixed``: the overrides every parameter draw keeps, such as a sweep's point)."""
    view = AdaptiveLoop.of(system)
    assert view is not None
    wanted = options.adaptive or AdaptiveOptions.model_validate({})
    rng = np.random.default_rng(seed)
    x0 = np.tile(system.loop.x0, (1 + wanted.draws, 1))
    initial_draws = [dict[str, float]() for _ in range(wanted.draws)]
    for name, (low, high) in wanted.initial.items():
        i = view.indices[view.names.index(name)]
        starts = rng.uniform(low, high, wanted.draws)
        x0[1:, i] = starts
        for d, v in zip(initial_draws, starts, strict=True):
            d[f"{name}(0)"] = float(v)
    runs = _runs(system, view, options, x0)
    frozen_view = view.frozen(system)
    (frozen,) = _runs(frozen_view, view, options, frozen_view.loop.x0[None])
    draws = list(zip(initial_draws, runs[1:], strict=True))
    if wanted.parameters and wanted.draws:
        if rebuild is None:
            raise UsageError("montecarlo adaptive.parameters: needs the spec to rebuild the "
                             "system per draw")
        for k in range(wanted.draws):
            values = {n: float(rng.uniform(lo, hi)) for n, (lo, hi) in
                      wanted.parameters.items()}
            point = rebuild({**fixed, **values})
            start = x0[1 + k].copy()
            start[list(view.indices)] = point.loop.x0[list(view.indices)]
            for name in wanted.initial:
                i = view.indices[view.names.index(name)]
                start[i] = x0[1 + k, i]
            point_view = AdaptiveLoop.of(point)
            assert point_view is not None
            (run,) = _runs(point, point_view, options, start[None])
            draws[k] = ({**draws[k][0], **values}, run)
    horizon = options.horizon
    length = _window_length(system, options)
    return Report(runs[0], frozen, tuple(draws), (horizon - length, horizon))


def _window_length(system: System, options: MonteCarloOptions) -> float:
    """The final window: tracking.final's (tracking.window, default T/10), else T/10."""
    window = Simulator(system, options).window
    return float(window) if window is not None else options.horizon / 10


def _runs(system: System, view: AdaptiveLoop, options: MonteCarloOptions, x0: np.ndarray
          ) -> list[Run]:
    """The runs' metrics: peaks, final values and the window's sup from the engine's
    streamed metrics (every plant step), the Gram matrix from the kept traces."""
    length = _window_length(system, options)
    start = options.horizon - length
    simulator = Simulator(system, options)
    batch = draw("zero", len(x0), system.loop.w_bound, seed=0)
    whole = simulate_batch(system, batch, dataclasses.replace(
        simulator.settings(transient=0.0), keep=tuple(str(k) for k in range(len(x0)))),
        x0=x0, engine=options.engine)
    window = simulate_batch(system, batch, simulator.settings(transient=start), x0=x0,
                            engine=options.engine)
    indices = list(view.indices)
    runs = []
    for k in range(len(x0)):
        escape = float(whole.escape_time[k])
        excitation, ratio = _excitation(system, whole.traces[str(k)], start)
        runs.append(Run(
            bool(np.isnan(escape)), float(whole.sup_error[k]), float(np.max(whole.sup_u[k])),
            float(window.sup_error[k]),
            float(np.max(np.abs(whole.final_state[k, indices] - view.truth))),
            float(np.max(whole.sup_state[k, indices])), excitation, ratio, escape))
    return runs


def _excitation(system: System, trace: Trace, start: float) -> tuple[float, float]:
    """λ_min and λ_min/λ_max of (1/L) ∫ W Wᵀ dt over [start, T] (trapezoid, the trace's
    samples), NaN where the run left the bound."""
    loop = system.loop
    t, x = trace.t, trace.x
    inside = t >= start - 1e-12
    if inside.sum() < 2:
        return float("nan"), float("nan")
    W = loop.signal("W", t[inside], x[inside], np.zeros((int(inside.sum()), len(loop.w))))
    span = t[inside][-1] - t[inside][0]
    gram = np.trapezoid(W[:, :, None] * W[:, None, :], t[inside], axis=0) / span
    if not np.all(np.isfinite(gram)):
        return float("nan"), float("nan")
    eig = np.linalg.eigvalsh(gram)
    return float(eig[0]), float(eig[0] / eig[-1]) if eig[-1] > 0 else 0.0


def adaptive_result(target: str, system: System, options: MonteCarloOptions, seed: int,
                    rebuild: Rebuild | None, fixed: Mapping[str, float | str]
                    ) -> CheckResult:
    """The montecarlo check's ``adaptive`` result: ``falsified`` when a run (nominal or
    drawn) escapes, misses a ``tracking.final`` bound over the final window or exceeds
    ``adaptive.peak_ratio``; otherwise ``no_counterexample`` with the metrics."""
    report = evaluate(system, options, seed, rebuild, fixed)
    wanted = options.adaptive or AdaptiveOptions.model_validate({})
    final = options.tracking.final if options.tracking is not None else None
    n, f = report.nominal, report.frozen
    ratio = _ratio(n.peak_error, f.peak_error)
    metrics = {
        "peak_error": n.peak_error, "frozen_peak_error": f.peak_error,
        "peak_error_ratio": ratio, "peak_u": n.peak_u, "frozen_peak_u": f.peak_u,
        "peak_u_ratio": _ratio(n.peak_u, f.peak_u), "window_error": n.window_error,
        "psi_error": n.psi_error, "sup_psi_hat": n.sup_psi_hat,
        "excitation": n.excitation, "excitation_ratio": n.excitation_ratio,
        "persistently_exciting": float(n.excitation >= wanted.excitation),
        "bounded": float(n.bounded),
    }
    runs = [({}, n), *report.draws]
    failures = [(values, run, why) for values, run in runs
                for why in [_failure(run, f, final, wanted.peak_ratio)] if why]
    if report.draws:
        metrics |= {"draws": len(report.draws), "failures": len(failures),
                    "worst_peak_error_ratio": max(_ratio(r.peak_error, f.peak_error)
                                                  for _, r in runs)}
    start, end = report.window
    excited = (f"persistently exciting (λmin {n.excitation:.3g} >= {wanted.excitation:g})"
               if n.excitation >= wanted.excitation else
               f"not persistently exciting (λmin {n.excitation:.3g} < {wanted.excitation:g})")
    words = (f"peak |y − r| {n.peak_error:.4g} against {f.peak_error:.4g} frozen "
             f"(×{ratio:.3g}), peak |u| {n.peak_u:.4g} against {f.peak_u:.4g}; sup |y − r| "
             f"{n.window_error:.3g} over [{start:g}, {end:g}]; final |ψ − ψ̂| "
             f"{n.psi_error:.3g}, sup |ψ̂| {n.sup_psi_hat:.3g}; W {excited} over the window "
             f"(λmin/λmax {n.excitation_ratio:.2g} of its Gram matrix)")
    if failures:
        values, run, why = failures[0]
        where = ("the nominal run" if not values else
                 "the draw " + ", ".join(f"{k} = {v:.6g}" for k, v in values.items()))
        return CheckResult("montecarlo", target, Verdict.FALSIFIED,
                           f"{why} in {where} ({len(failures)} of {len(runs)} runs); "
                           f"nominal: {words}", metrics, NoteEvidence(reason=why))
    drawn = f" and {len(report.draws)} draws" if report.draws else ""
    return CheckResult("montecarlo", target, Verdict.NO_COUNTEREXAMPLE,
                       f"bounded on [0, {end:g}] (every state, ψ̂ included) in the nominal "
                       f"run{drawn}: {words}", metrics, NoteEvidence(reason=words))


def _ratio(a: float, b: float) -> float:
    return a / b if b > 0 else (1.0 if a == 0 else float("inf"))


def _failure(run: Run, frozen: Run, final: float | None, peak_ratio: float | None
             ) -> str:
    if not run.bounded:
        return f"escape at t = {run.escape_time:.4g} (a state, ψ̂ included, leaves the bound)"
    if final is not None and not run.window_error <= final:
        return (f"no tracking: sup |y − r| = {run.window_error:.4g} > {final:g} over the "
                "final window")
    if peak_ratio is not None and not _ratio(run.peak_error, frozen.peak_error) <= peak_ratio:
        return (f"transient: peak |y − r| = {run.peak_error:.4g} is "
                f"{_ratio(run.peak_error, frozen.peak_error):.3g} times the frozen design's "
                f"{frozen.peak_error:.4g} (limit ×{peak_ratio:g})")
    return ""
