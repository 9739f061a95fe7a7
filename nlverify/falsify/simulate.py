"""One simulation of a batch of cases, reduced to the numbers a search judges.

The margin of a case is one number, a violation when ≥ 1: for divergence
log(1 + sup|x|)/log(1 + bound) below the state bound and 1 + (T − t_esc)/T beyond it; for
a tracking bound the ratio error/bound. It is what the adversarial optimizer maximizes.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from nlverify.falsify.cases import CaseBatch
from nlverify.falsify.options import MonteCarloOptions
from nlverify.model.system import System
from nlverify.progress import Progress, no_progress
from nlverify.sim.engine import SimulationSettings, simulate_batch


@dataclasses.dataclass(frozen=True)
class Outcomes:
    """Per case (arrays of length N): the engine's summary of one run."""

    horizon: float
    threshold: float
    sup_state: np.ndarray  # max over states of sup |x_i|
    final_state: np.ndarray  # (N, n)
    final_error: np.ndarray  # r(T) − y(T), NaN where diverged
    sup_error: np.ndarray  # sup |r − y| after the transient, inf where diverged
    escape_time: np.ndarray  # first time |x| ≥ threshold (or non-finite), NaN if none

    @property
    def diverged(self) -> np.ndarray:
        return ~np.isnan(self.escape_time)

    def row(self, k: int) -> dict[str, float]:
        """The stored metrics of case k (what replay must reproduce bit for bit)."""
        return {"sup_state": float(self.sup_state[k]), "final_error": float(self.final_error[k]),
                "sup_error": float(self.sup_error[k]), "escape_time": float(self.escape_time[k])}


@dataclasses.dataclass(frozen=True)
class Simulator:
    """Runs cases of one System with the search's settings."""

    system: System
    options: MonteCarloOptions
    progress: Progress = no_progress

    def settings(self, horizon: float | None = None, threshold: float | None = None
                 ) -> SimulationSettings:
        o = self.options
        sampling: Any = "spec"
        if o.rate_hz is not None:
            spec = self.system.sampling
            sampling = (o.rate_hz, spec.method if spec is not None else "rk4")
        return SimulationSettings(horizon=horizon or o.horizon, dt=o.dt, substeps=o.substeps,
                                  divergence_threshold=threshold or o.state_bound,
                                  transient=o.transient, sampling=sampling)

    def settings_json(self) -> dict[str, Any]:
        s = self.settings()
        return {"horizon": s.horizon, "dt": s.dt, "substeps": s.substeps,
                "divergence_threshold": s.divergence_threshold, "transient": s.transient,
                "sampling": list(s.sampling) if isinstance(s.sampling, tuple) else s.sampling,
                "engine": self.options.engine}

    def run(self, cases: CaseBatch, horizon: float | None = None,
            threshold: float | None = None) -> Outcomes:
        settings = self.settings(horizon, threshold)
        if len(cases) == 0:
            empty = np.zeros(0)
            return Outcomes(settings.horizon, settings.divergence_threshold, empty,
                            np.zeros((0, len(self.system.loop.states))), empty, empty, empty)
        n = len(cases)
        fields = {"sup_state": np.zeros(n), "final_state": np.zeros((n, len(cases.x0[0]))),
                  "final_error": np.zeros(n), "sup_error": np.zeros(n),
                  "escape_time": np.zeros(n)}
        # A merged batch pays for the union of its families' terms (32 sines of the noise
        # family for every case): simulate each family on its own and put the rows back.
        done = 0
        for rows, batch in cases.groups():
            def moved(message: str, fraction: float, done: int = done, size: int = len(rows),
                      family: str = batch.family) -> None:
                # the fraction of the whole batch: moves per family group and per chunk
                self.progress(f"{family}: {message}", (done + fraction * size) / n)

            result = simulate_batch(self.system, batch, settings, x0=cases.x0[rows],
                                    engine=self.options.engine, progress=moved)
            done += len(rows)
            fields["sup_state"][rows] = np.max(result.sup_state, axis=1, initial=0.0)
            fields["final_state"][rows] = result.final_state
            for key in ("final_error", "sup_error", "escape_time"):
                fields[key][rows] = np.asarray(getattr(result, key), dtype=float)
        return Outcomes(settings.horizon, settings.divergence_threshold, **fields)


def margin(out: Outcomes, options: MonteCarloOptions) -> np.ndarray:
    """The violation margin of every case (≥ 1: violated), see the module docstring."""
    with np.errstate(all="ignore"):
        size = np.log1p(np.nan_to_num(out.sup_state, nan=np.inf)) / math.log1p(out.threshold)
        late = 1.0 + (out.horizon - np.nan_to_num(out.escape_time, nan=out.horizon)) / out.horizon
        score = np.where(out.diverged, np.maximum(late, 1.0), np.minimum(size, 1.0 - 1e-12))
        tracking = options.tracking
        if tracking is not None and tracking.final is not None:
            score = np.maximum(score, np.nan_to_num(np.abs(out.final_error), nan=0.0)
                               / tracking.final)
        if tracking is not None and tracking.sup is not None:
            ratio = np.abs(out.sup_error) / tracking.sup
            score = np.maximum(score, np.where(np.isfinite(ratio), ratio, 0.0))
    return np.asarray(score, dtype=float)
