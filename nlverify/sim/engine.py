"""Batched closed-loop simulation: the public entry point of the simulation engines.

``simulate_batch`` integrates N trajectories of a System's closed loop (continuous or
sampled controller) and returns streamed per-trajectory metrics. Engines:

- ``fast``: the compiled numba kernel (:mod:`nlverify.sim.kernel`), or the numpy engine
  when numba cannot compile the model;
- ``numpy``: the vectorized numpy engine (:mod:`nlverify.sim.vectorized`);
- ``reference``: scipy ``solve_ivp``, one trajectory at a time (:mod:`nlverify.sim.reference`).

All engines use the same grid (:mod:`nlverify.sim.stepping`): the sups are taken at the
end of every plant step.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from nlverify.errors import UsageError
from nlverify.model.system import System
from nlverify.progress import Progress, no_progress
from nlverify.sim import vectorized
from nlverify.sim.compiled_model import Sampling, SimModel, sim_model
from nlverify.sim.disturbances import DisturbanceBatch
from nlverify.sim.disturbances import draw as draw_disturbance
from nlverify.sim.domain import DomainExit, domain_exits
from nlverify.sim.registry import ENGINES
from nlverify.sim.stepping import Grid, Metrics, make_grid
from nlverify.sim.vectorized import Trace

CHUNK = 2048  # trajectories per chunk: bounds memory whatever N is

__all__ = ["BatchResult", "SimulationSettings", "Trace", "simulate_batch", "ENGINES"]



@dataclasses.dataclass(frozen=True)
class SimulationSettings:
    """How to simulate: horizon, step, divergence threshold, what to keep.

    Parameters
    ----------
    horizon
        Final time T.
    dt
        Plant step; default: sample period / substeps when sampled, else 1e-3.
    substeps
        Plant RK4 substeps per controller sample.
    divergence_threshold
        A trajectory has escaped once some |x_i| exceeds this (or is not finite).
    transient
        The tracking-error sup is taken over t >= transient (default horizon / 2).
    keep
        Traces to keep: "worst", "median", "nominal" or trajectory indices as strings.
    sampling
        "spec" (the spec's controller sampling), "continuous", or (rate_hz, method).
    error_estimate
        Also run a prefix of the batch at half the plant step and report the difference
        (``BatchResult.step_halving_error``).
    rtol, atol, method, max_evaluations
        Reference engine: solve_ivp tolerances, method and the right-hand-side
        evaluation budget per trajectory (beyond it: SolverError, not a hang).
    """

    horizon: float = 20.0
    dt: float | None = None
    substeps: int = 10
    divergence_threshold: float = 1e6
    transient: float | None = None
    keep: tuple[str, ...] = ()
    sampling: Sampling = "spec"
    error_estimate: bool = False
    rtol: float = 1e-9
    atol: float = 1e-12
    method: str = "DOP853"
    max_evaluations: int = 5_000_000

    def __post_init__(self) -> None:
        if not self.horizon > 0 or (self.dt is not None and not self.dt > 0):
            raise UsageError("the horizon and the step dt must be positive")
        if self.substeps < 1 or not self.divergence_threshold > 0:
            raise UsageError("substeps must be >= 1 and the divergence threshold positive")
        for k in self.keep:
            if k not in ("worst", "median", "nominal") and not k.isdigit():
                raise UsageError(f"keep '{k}': expected worst, median, nominal or an index")


@dataclasses.dataclass
class BatchResult:
    """Per-trajectory metrics of a batch (N trajectories, n loop states).

    Diverged trajectories have ``sup_error`` = inf and ``final_error`` = NaN; their sups
    and ``final_state`` are those of the last step below the threshold. Those among them
    that became non-finite because an expression left its domain are in ``domain`` (their
    ``escape_time`` is the time they left it).
    """

    state_names: tuple[str, ...]
    sup_state: np.ndarray            # (N, n) sup |x_i| over [0, T] (up to escape)
    sup_y: np.ndarray                # (N, p)
    sup_u: np.ndarray                # (N, m_u)
    sup_error: np.ndarray            # (N,) sup |r - y1| over t >= transient
    final_error: np.ndarray          # (N,) r(T) - y1(T)
    final_state: np.ndarray          # (N, n)
    escape_time: np.ndarray          # (N,) NaN where the trajectory stayed below threshold
    diverged: np.ndarray             # (N,) bool
    traces: dict[str, Trace]         # kept trajectories
    step_halving_error: float | None  # fast engine's error estimate when requested
    engine: str = "fast"             # the engine that ran ("numpy" when numba could not)
    elapsed_s: float = 0.0           # simulation wall time, compilation excluded
    grid: Grid | None = None
    compile_s: float = 0.0           # kernel compilation (0 when cached in this process)
    # escaped trajectories that left the model's domain instead (sqrt of a negative, ...)
    domain: dict[int, DomainExit] = dataclasses.field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.diverged)

    def summary(self, k: int) -> dict[str, Any]:
        """Trajectory k's metrics as JSON-able data."""
        def num(v: float) -> float | None:
            return float(v) if np.isfinite(v) else None
        exit_ = self.domain.get(k)
        return {
            "diverged": bool(self.diverged[k]),
            "escape_time": num(self.escape_time[k]),
            "left_domain": None if exit_ is None else exit_.describe(),
            "sup_error": num(self.sup_error[k]),
            "final_error": num(self.final_error[k]),
            "sup_y": [num(v) for v in self.sup_y[k]],
            "sup_u": [num(v) for v in self.sup_u[k]],
            "sup_state": dict(zip(self.state_names, (num(v) for v in self.sup_state[k]),
                                  strict=True)),
            "final_state": dict(zip(self.state_names,
                                    (num(v) for v in self.final_state[k]), strict=True)),
        }


def parameter_matrix(model: SimModel, n: int, parameters: Mapping[str, Any] | None
                     ) -> np.ndarray:
    """(N, n_p) values of the parameters the System keeps symbolic."""
    p = np.tile(model.p_nominal, (n, 1))
    names = [s.name for s in model.p]
    for name, value in (parameters or {}).items():
        if name not in names:
            raise UsageError(f"parameter '{name}' is not a per-trajectory parameter of this "
                             f"system (those are: {', '.join(names) or 'none'})")
        p[:, names.index(name)] = np.broadcast_to(np.asarray(value, dtype=float), (n,))
    return p


def simulate_batch(system: System, disturbance: DisturbanceBatch,
                   settings: SimulationSettings = SimulationSettings(),  # noqa: B008
                   x0: np.ndarray | None = None, engine: str = "fast",
                   progress: Progress = no_progress,
                   parameters: Mapping[str, Any] | None = None,
                   exits: bool = True) -> BatchResult:
    """Simulate N closed-loop trajectories, one per disturbance signal of the batch.

    Parameters
    ----------
    system
        The built System (its sampling is used unless ``settings.sampling`` overrides it).
    disturbance
        N signals for the free disturbance channels ``system.loop.w``.
    settings
        Horizon, steps, threshold, traces to keep.
    x0
        (N, n) initial loop states; default ``system.loop.x0`` for every trajectory.
    engine
        One of :data:`nlverify.sim.registry.ENGINES`.
    progress
        Called with (message, fraction done).
    parameters
        Per-trajectory values (scalars or (N,) arrays) of parameters the System keeps
        symbolic (see ``build_system(..., symbolic=...)``); others take their nominal value.
    exits
        Tell the escaped trajectories that left the model's domain (``BatchResult.domain``,
        a replay of each escape); False leaves ``domain`` empty, for a caller that uses
        only the metrics (they are the same either way).

    Returns
    -------
    BatchResult
    """
    if engine not in ENGINES:
        raise UsageError(f"unknown engine '{engine}' (engines: {', '.join(ENGINES)})")
    model = sim_model(system, settings.sampling)
    n = len(disturbance)
    if disturbance.n_channels != len(model.w):
        raise UsageError(f"the disturbance batch has {disturbance.n_channels} channel(s); the "
                         f"loop has {len(model.w)} ({', '.join(s.name for s in model.w)})")
    x = np.tile(model.x0, (n, 1)) if x0 is None else np.asarray(x0, dtype=float)
    if x.shape != (n, model.n_states):
        raise UsageError(f"x0 must have shape ({n}, {model.n_states}), got {x.shape}")
    p = parameter_matrix(model, n, parameters)
    grid = make_grid(model, settings.horizon, settings.dt, settings.substeps,
                     settings.transient, settings.divergence_threshold)
    started = time.perf_counter()
    runner = _runner(engine, model, settings, n * grid.steps)
    compile_s = time.perf_counter() - started
    started = time.perf_counter()
    parts = []
    for lo in range(0, n, CHUNK):
        hi = min(n, lo + CHUNK)
        progress(f"simulating trajectories {lo + 1}-{hi} of {n} ({engine})", lo / max(n, 1))
        metrics, _ = runner(model, disturbance.select(slice(lo, hi)), x[lo:hi], p[lo:hi],
                            grid, False)
        parts.append(metrics)
    progress("simulation done", 1.0)
    metrics = Metrics.concatenate(parts) if parts else Metrics.empty(0, model)
    _escaped_at_start(metrics, x, settings.divergence_threshold)
    found = domain_exits(runner, model, grid, disturbance, x, p, metrics) if exits else {}
    elapsed = time.perf_counter() - started
    traces = _traces(settings.keep, metrics, runner, model, disturbance, x, p, grid)
    estimate = _step_halving(runner, model, settings, disturbance, x, p, metrics) \
        if settings.error_estimate else None
    return BatchResult(model.state_names, metrics.sup_state, metrics.sup_y, metrics.sup_u,
                       metrics.sup_error, metrics.final_error, metrics.final_state,
                       metrics.escape_time, ~np.isnan(metrics.escape_time), traces, estimate,
                       engine if runner is not vectorized.run_chunk else "numpy", elapsed,
                       grid, compile_s, found)


def _escaped_at_start(metrics: Metrics, x0: np.ndarray, threshold: float) -> None:
    """Trajectories that start beyond the threshold escape at t = 0 in every engine
    (the engines test the state after each step, not before the first)."""
    with np.errstate(invalid="ignore"):
        out = ~np.all(np.isfinite(x0), axis=1) | (np.max(np.abs(x0), axis=1, initial=0.0)
                                                   > threshold)
    if out.any():
        for array in (metrics.sup_state, metrics.sup_y, metrics.sup_u):
            array[out] = 0.0
        metrics.final_state[out] = x0[out]
        metrics.escape_time[out] = 0.0
        metrics.finish()


def _runner(engine: str, model: SimModel, settings: SimulationSettings, work: int
            ) -> Any:
    if engine == "reference":
        from nlverify.sim import reference

        return reference.runner(settings.rtol, settings.atol, settings.method,
                                settings.max_evaluations)
    if engine == "fast":
        from nlverify.sim import kernel

        compiled = kernel.compiled_runner(model, kernel.worth_specializing(model, work))
        if compiled is not None:
            return compiled
    return vectorized.run_chunk


def _pick(keep: tuple[str, ...], metrics: Metrics) -> dict[str, int]:
    n = len(metrics.escape_time)
    picks: dict[str, int] = {}
    if n == 0:
        return picks
    escaped = ~np.isnan(metrics.escape_time)
    # Worst: the earliest escape, else the largest tracking error after the transient.
    severity = np.where(escaped, np.inf, metrics.sup_error)
    for k in keep:
        if k == "worst":
            picks[k] = int(np.nanargmin(np.where(escaped, metrics.escape_time, np.inf))
                           if escaped.any() else np.argmax(severity))
        elif k == "median":
            picks[k] = int(np.argsort(severity, kind="stable")[n // 2])
        elif k.isdigit():
            if int(k) >= n:
                raise UsageError(f"keep '{k}': the batch has only {n} trajectories")
            picks[k] = int(k)
    return picks


def _traces(keep: tuple[str, ...], metrics: Metrics, runner: Any, model: SimModel,
            disturbance: DisturbanceBatch, x: np.ndarray, p: np.ndarray, grid: Grid
            ) -> dict[str, Trace]:
    """Rerun the kept trajectories, recording them in full (they are few)."""
    picks = _pick(keep, metrics)
    traces: dict[str, Trace] = {}
    if picks:
        rows = list(picks.values())
        _, recorded = runner(model, disturbance.select(rows), x[rows], p[rows], grid, True)
        traces = dict(zip(picks, recorded, strict=True))
    if "nominal" in keep:
        zero = draw_disturbance("zero", 1, np.zeros(len(model.w)), seed=0)
        _, (trace,) = runner(model, zero, model.x0[None], model.p_nominal[None], grid, True)
        traces["nominal"] = trace
    return traces


def _step_halving(runner: Any, model: SimModel, settings: SimulationSettings,
                  disturbance: DisturbanceBatch, x: np.ndarray, p: np.ndarray,
                  metrics: Metrics, prefix: int = 8) -> float:
    """The step-halving error estimate over the whole trajectory of a prefix of the batch.

    The prefix is run on the grid and on the grid of half the plant step, recorded in
    full; the estimate is the max over the trajectories, the recorded instants common to
    both grids and the signals (loop states, outputs, inputs) of |v_h(t) − v_{h/2}(t)|
    divided by the signal's scale, its sup |v| over the trajectory (a signal identically
    zero on both grids has no error). Trajectories that escape on either grid are left
    out; NaN when none is left. For RK4 the difference is 15/16 of the error of the
    coarse grid.
    """
    k = min(prefix, len(x))
    coarse = make_grid(model, settings.horizon, settings.dt, settings.substeps,
                       settings.transient, settings.divergence_threshold)
    fine = make_grid(model, settings.horizon, settings.dt, settings.substeps,
                     settings.transient, settings.divergence_threshold, halve=True)
    rows = disturbance.select(slice(0, k))
    half, fine_traces = runner(model, rows, x[:k], p[:k], fine, True)
    _, coarse_traces = runner(model, rows, x[:k], p[:k], coarse, True)
    ok = np.isnan(metrics.escape_time[:k]) & np.isnan(half.escape_time)
    worst = float("nan")
    for j in np.flatnonzero(ok):
        a, b = coarse_traces[j], fine_traces[j]
        # instants in units of the fine step: the coarse grid's are even
        ia, ib = np.rint(a.t / fine.h).astype(np.int64), np.rint(b.t / fine.h).astype(np.int64)
        _, pa, pb = np.intersect1d(ia, ib, assume_unique=True, return_indices=True)
        va = np.hstack([a.x[pa], a.y[pa], a.u[pa]])
        vb = np.hstack([b.x[pb], b.y[pb], b.u[pb]])
        scale = np.max(np.abs(np.vstack([va, vb])), axis=0, initial=0.0)
        diff = np.max(np.abs(va - vb), axis=0, initial=0.0)
        used = scale > 0
        error = float(np.max(diff[used] / scale[used], initial=0.0))
        worst = error if np.isnan(worst) else max(worst, error)
    return worst
