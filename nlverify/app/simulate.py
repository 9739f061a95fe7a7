"""`nlverify simulate`: a few trajectories of a spec, their metrics and a plot."""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from nlverify.errors import UsageError
from nlverify.model.system import System
from nlverify.progress import Progress, no_progress
from nlverify.sim.compiled_model import sim_model
from nlverify.sim.disturbances import DisturbanceBatch, draw
from nlverify.sim.engine import (
    BatchResult,
    SimulationSettings,
    simulate_batch,
)
from nlverify.sim.step_stability import rk4_instability
from nlverify.spec.load import load_spec_file
from nlverify.spec.overrides import Value
from nlverify.units import built_system


@dataclasses.dataclass(frozen=True)
class SimulationRun:
    """The trajectories of one `simulate` call: system, disturbances, metrics, traces."""

    file: str
    system: System
    disturbance: DisturbanceBatch
    settings: SimulationSettings
    result: BatchResult
    engine: str
    warnings: tuple[str, ...] = ()
    plot: str | None = None  # the SVG written
    units: Mapping[str, str] = dataclasses.field(default_factory=dict)  # the spec's units:

    def to_json(self) -> dict[str, Any]:
        r = self.result
        grid = r.grid
        return {
            "spec": {"name": self.system.name, "file": self.file},
            "engine": self.engine,
            "horizon": grid.horizon if grid else self.settings.horizon,
            "step": grid.h if grid else None,
            "sampling": None if self.system.sampling is None else {
                "rate_hz": self.system.sampling.rate_hz, "method": self.system.sampling.method},
            "parameters": self.system.parameters,
            "disturbance_channels": list(self.system.loop.w_names),
            "disturbance_bounds": self.system.loop.w_bound.tolist(),
            "elapsed_s": r.elapsed_s,
            # None, not NaN (which is not JSON), when no trajectory of the prefix stayed
            # below the threshold on both grids.
            "step_halving_error": r.step_halving_error if r.step_halving_error is not None
            and np.isfinite(r.step_halving_error) else None,
            "transient": grid.transient if grid else None,
            "warnings": list(self.warnings),
            "trajectories": [{"index": k, "disturbance": self.disturbance.case(k),
                              **r.summary(k)} for k in range(len(r))],
            "plot": self.plot,
        }


def check_plot(plot: str | None) -> None:
    """Refuse a ``--plot`` path that is not ``*.svg`` or whose folder is not writable.

    Raises
    ------
    UsageError
        For such a path (None, no plot, passes).
    """
    if plot is not None and not plot.endswith(".svg"):
        raise UsageError(f"--plot {plot}: the plot is an SVG file; name it *.svg")
    if plot is not None and not os.access(Path(plot).resolve().parent, os.W_OK):
        raise UsageError(f"--plot {plot}: the folder {Path(plot).resolve().parent} does not "
                         "exist or is not writable")


def simulate_spec(path: str, family: str = "zero", options: Mapping[str, float] | None = None,
                  *, n: int | None = None, seed: int = 0,
                  overrides: Sequence[tuple[str, Value]] = (), engine: str = "fast",
                  horizon: float = 20.0, dt: float | None = None,
                  error_estimate: bool = True, plot: str | None = None,
                  progress: Progress = no_progress) -> SimulationRun:
    """Simulate a few trajectories of a spec under a disturbance family.

    Parameters
    ----------
    path
        The spec file.
    family, options
        Disturbance family and its options (see :mod:`nlverify.sim.disturbances`).
    n
        Number of trajectories (default 1 for ``zero``, else 3).
    seed
        Seed of the disturbance draws.
    overrides
        ``--set`` overrides, in order (parameters, sampling, reference, bounds).
    engine
        One of :data:`nlverify.sim.registry.ENGINES`.
    horizon
        Final time.
    dt
        Plant step of the fixed-step engines (default: the engine's).
    error_estimate
        Also report the fast engine's step-halving error estimate.
    plot
        Write an SVG of the trajectories here (see :func:`plot_run`).
    """
    loaded = load_spec_file(path)
    _, system = built_system(loaded.text, loaded.file, tuple(overrides))
    count = n if n is not None else (1 if family == "zero" else 3)
    given: dict[str, Any] = dict(options or {})
    if family == "piecewise":
        # Levels for the whole horizon: past the drawn ones the signal would stay constant.
        given.setdefault("horizon", horizon)
    batch = draw(family, count, system.loop.w_bound, seed=seed, **given)
    settings = SimulationSettings(horizon=horizon, dt=dt,
                                  keep=tuple(str(k) for k in range(count)),
                                  error_estimate=error_estimate and engine != "reference")
    result = simulate_batch(system, batch, settings, engine=engine, progress=progress)
    run = SimulationRun(path, system, batch, settings, result, engine,
                        step_warnings(system, settings, result, engine), plot,
                        loaded.spec.units)
    if plot is not None:
        plot_run(run, plot)
    return run


def step_warnings(system: System, settings: SimulationSettings, result: BatchResult,
                  engine: str) -> tuple[str, ...]:
    """A warning when fixed-step RK4 amplifies a damped mode of the loop at the plant
    step, linearized at the start and at the trajectories' final states."""
    if engine == "reference" or result.grid is None:  # adaptive: no fixed step
        return ()
    model = sim_model(system, settings.sampling)
    states = np.vstack([model.x0[None], result.final_state])
    found = rk4_instability(model, result.grid.h, states)
    return () if found is None else (found.message(),)


PANEL_HEIGHT = 2.0  # inches per signal of `simulate --plot`


def plot_run(run: SimulationRun, out: str) -> None:
    """An SVG with one panel per signal (each output y, applied input u, free disturbance
    channel w and loop state), every trajectory in it: signals of different scales never
    share an axis. Each line is in its panel's legend by signal and trajectory (``y #2``),
    one colour per trajectory; the spec's units on the axes.
    """
    from matplotlib.figure import Figure

    from nlverify.report.plots import label

    system = run.system
    groups = (("output", system.output_names), ("input (applied)", [s.name for s in system.u]),
              ("disturbance (free channel)", list(system.loop.w_names)),
              ("state", list(run.result.state_names)))
    panels = [(f"{kind} {name}", name) for kind, names in groups for name in names]
    # Figure(), not pyplot: no global state, no GUI backend, nothing to close.
    fig = Figure(figsize=(8, 1.0 + PANEL_HEIGHT * len(panels)), layout="constrained")
    axes = fig.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0]
    for number, (key, trace) in enumerate(run.result.traces.items()):
        # The free disturbances as the engine applied them, on (at most) 600 of the times.
        times = trace.t[:: max(1, len(trace.t) // 600)]
        signal = run.disturbance.select([int(key)])
        w = np.array([signal.evaluate(t)[0] for t in times]).reshape(len(times), -1)
        columns = [(trace.t, trace.y), (trace.t, trace.u), (times, w), (trace.t, trace.x)]
        series = [(t, values[:, i]) for (t, values), (_, names) in zip(columns, groups,
                                                                       strict=True)
                  for i in range(len(names))]
        for ax, (t, values), (_, name) in zip(axes, series, panels, strict=True):
            ax.plot(t, values, color=f"C{number % 10}", lw=0.9, label=f"{name} #{key}")
    for ax, (title, name) in zip(axes, panels, strict=True):
        ax.set_title(title, loc="left", fontsize=10)
        ax.set_ylabel(label(name, run.units))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=6, loc="upper right")
    axes[-1].set_xlabel(label("t", run.units, "time"))
    fig.suptitle(f"{system.name}: {run.disturbance.family} disturbance, {run.engine} "
                 "engine", fontsize=11)
    fig.savefig(out, format="svg")

