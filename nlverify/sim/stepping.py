"""The time grid of a simulation and the streamed per-trajectory metrics.

Shared by every engine, so that they integrate on the same grid, take the sups at the
same instants and report the same fields.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from nlverify.errors import UsageError
from nlverify.sim.compiled_model import SimModel

MAX_STEPS = 100_000_000  # plant steps per trajectory: beyond, minutes to hours of work


@dataclasses.dataclass(frozen=True)
class Grid:
    """Fixed-step grid: ``samples`` controller samples of ``substeps`` plant steps ``h``
    (continuous loops: one "sample" per step, ``substeps`` = 1)."""

    h: float
    samples: int
    substeps: int
    transient: float
    threshold: float
    stride: int  # record every stride-th step in traces

    @property
    def steps(self) -> int:
        return self.samples * self.substeps

    @property
    def horizon(self) -> float:
        return self.steps * self.h

    def times(self) -> np.ndarray:
        """The instants at which metrics are taken: 0 and the end of every step."""
        return np.arange(self.steps + 1) * self.h

    def trace_times(self) -> np.ndarray:
        return self.times()[::self.stride]


def make_grid(model: SimModel, horizon: float, dt: float | None, substeps: int,
              transient: float | None, threshold: float, halve: bool = False) -> Grid:
    """The grid of the settings; ``halve`` halves the plant step (error estimate)."""
    if model.mode == "sampled":
        period = model.period
        samples = max(1, math.ceil(horizon / period - 1e-9))
        sub = max(1, math.ceil(period / dt - 1e-9)) if dt else max(1, int(substeps))
        sub *= 2 if halve else 1
        h = period / sub
    else:
        step = dt or 1e-3
        samples = max(1, math.ceil(horizon / step - 1e-9))
        samples *= 2 if halve else 1
        sub, h = 1, horizon / samples
    total = samples * sub
    if total > MAX_STEPS:
        raise UsageError(f"the simulation grid would have {total:.3g} steps (horizon "
                         f"{horizon:g}, step {h:.3g}); at most {MAX_STEPS:.0e}: shorten the "
                         "horizon or lengthen the step")
    return Grid(h, samples, sub, horizon / 2 if transient is None else float(transient),
                float(threshold), max(1, total // 20000))


@dataclasses.dataclass
class Metrics:
    """Streamed metrics of N trajectories (see BatchResult for the meaning of each)."""

    sup_state: np.ndarray
    sup_y: np.ndarray
    sup_u: np.ndarray
    sup_error: np.ndarray
    final_error: np.ndarray
    final_state: np.ndarray
    escape_time: np.ndarray

    @classmethod
    def empty(cls, n: int, model: SimModel) -> Metrics:
        return cls(np.zeros((n, model.n_states)), np.zeros((n, model.n_y)),
                   np.zeros((n, model.n_u)), np.zeros(n), np.full(n, np.nan),
                   np.zeros((n, model.n_states)), np.full(n, np.nan))

    def finish(self) -> None:
        """Diverged trajectories get sup_error = inf and final_error = NaN."""
        diverged = ~np.isnan(self.escape_time)
        self.sup_error[diverged] = np.inf
        self.final_error[diverged] = np.nan

    @staticmethod
    def concatenate(parts: list[Metrics]) -> Metrics:
        return Metrics(*(np.concatenate([getattr(p, f.name) for p in parts])
                         for f in dataclasses.fields(Metrics)))


def record(m: Metrics, rows: np.ndarray, t: float, x: np.ndarray, sig: np.ndarray,
           model: SimModel, grid: Grid) -> None:
    """Fold the values at time t of the trajectories ``rows`` into the metrics."""
    n_y, n_u = model.n_y, model.n_u
    m.sup_state[rows] = np.maximum(m.sup_state[rows], np.abs(x))
    m.sup_y[rows] = np.maximum(m.sup_y[rows], np.abs(sig[:, :n_y]))
    m.sup_u[rows] = np.maximum(m.sup_u[rows], np.abs(sig[:, n_y:n_y + n_u]))
    error = sig[:, -1] - sig[:, 0]
    if t >= grid.transient - 1e-12:
        m.sup_error[rows] = np.maximum(m.sup_error[rows], np.abs(error))
    m.final_error[rows] = error
