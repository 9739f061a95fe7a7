"""One simulation of a batch of cases, reduced to the numbers a search judges.

The margin of a case is one number, a violation when ≥ 1: for divergence
log(1 + sup|x|)/log(1 + bound) below the state bound and 1 + (T − t_esc)/T beyond it; for
a tracking bound the ratio error/bound. It is what the adversarial optimizer maximizes.

A ``tracking.final`` bound is judged on sup |r − y| over the final window [T − W, T]
(W = ``tracking.window``, default T/10), not at the one instant T: a loop on a limit
cycle passing near r at T must not pass. The engine takes its tracking-error sup from
the transient on, so the window's start is the engine's transient (a second run gives
the window when a ``sup`` bound after another transient is asked for as well).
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
    sup_output: np.ndarray  # max over outputs of sup |y_i| (what an l1 bound bounds)
    final_state: np.ndarray  # (N, n)
    final_error: np.ndarray  # r(T) − y(T), NaN where diverged
    sup_error: np.ndarray  # sup |r − y| after the transient, inf where diverged
    escape_time: np.ndarray  # first time |x| ≥ threshold (or non-finite), NaN if none
    window_error: np.ndarray  # sup |r − y| over the final window; NaN without final bound
    # str: how the case left the model's domain ("" where it did not, or where the run
    # was asked without exits: Simulator.run(..., exits=False))
    domain: np.ndarray

    @property
    def left_domain(self) -> np.ndarray:
        return self.domain != ""

    @property
    def diverged(self) -> np.ndarray:
        return ~np.isnan(self.escape_time)

    def row(self, k: int) -> dict[str, float]:
        """The stored metrics of case k (what replay must reproduce bit for bit)."""
        return {"sup_state": float(self.sup_state[k]), "final_error": float(self.final_error[k]),
                "sup_error": float(self.sup_error[k]), "escape_time": float(self.escape_time[k]),
                "window_error": float(self.window_error[k]),
                "left_domain": float(self.domain[k] != "")}


@dataclasses.dataclass(frozen=True)
class Simulator:
    """Runs cases of one System with the search's settings."""

    system: System
    options: MonteCarloOptions
    progress: Progress = no_progress

    @property
    def rate_hz(self) -> float | None:
        """The controller's sampling rate in these runs (None: a continuous controller)."""
        sampling = self.sampling
        return None if sampling is None else sampling[0]

    @property
    def sampling(self) -> tuple[float, str] | None:
        """The controller's (rate, method) in these runs (None: a continuous controller);
        a rate of the options keeps the spec's method, else RK4."""
        spec = self.system.sampling
        if self.options.rate_hz is not None:
            return self.options.rate_hz, str(spec.method) if spec is not None else "rk4"
        return None if spec is None else (float(spec.rate_hz), str(spec.method))

    @property
    def window(self) -> float | None:
        """The length W of the final window of a ``tracking.final`` bound (None: none)."""
        tracking = self.options.tracking
        if tracking is None or tracking.final is None:
            return None
        return tracking.window if tracking.window is not None else self.options.horizon / 10

    def _window_only(self) -> bool:
        """Whether the engine's transient is the window's start (no separate sup bound)."""
        tracking = self.options.tracking
        return self.window is not None and (tracking is None or tracking.sup is None)

    def settings(self, horizon: float | None = None, threshold: float | None = None,
                 transient: float | None = None) -> SimulationSettings:
        o = self.options
        sampling: Any = "spec" if o.rate_hz is None else self.sampling
        end = horizon or o.horizon
        if transient is None:
            transient = o.transient
            if self._window_only():
                assert self.window is not None
                transient = max(0.0, end - self.window)
        return SimulationSettings(horizon=end, dt=o.dt, substeps=o.substeps,
                                  divergence_threshold=threshold or o.state_bound,
                                  transient=transient, sampling=sampling)

    def settings_json(self) -> dict[str, Any]:
        s = self.settings()
        window = self.window
        return {"horizon": s.horizon, "dt": s.dt, "substeps": s.substeps,
                "divergence_threshold": s.divergence_threshold, "transient": s.transient,
                "sampling": list(s.sampling) if isinstance(s.sampling, tuple) else s.sampling,
                "engine": self.options.engine,
                "tracking_window": None if window is None else
                [max(0.0, s.horizon - window), s.horizon]}

    def run(self, cases: CaseBatch, horizon: float | None = None,
            threshold: float | None = None, exits: bool = True) -> Outcomes:
        """The outcomes of one run of the cases; ``exits=False`` skips telling domain
        exits from escapes (a replay of every escaped case) for a caller that uses only
        the metrics, such as escape times or margins."""
        settings = self.settings(horizon, threshold)
        n, n_states = len(cases), len(self.system.loop.states)
        fields = {"sup_state": np.zeros(n), "sup_y": np.zeros(n),
                  "final_state": np.zeros((n, n_states)),
                  "final_error": np.zeros(n), "sup_error": np.zeros(n),
                  "escape_time": np.zeros(n)}
        domain = np.full(n, "", dtype=object)
        if n:
            self._simulate(cases, settings, fields, domain, exits)
        fields["window_error"] = np.full(n, np.nan)
        if n and self.window is not None:
            if self._window_only():
                fields["window_error"] = fields["sup_error"].copy()
            else:
                window = {"sup_error": np.zeros(n)}
                self._simulate(cases, self.settings(horizon, threshold, max(
                    0.0, settings.horizon - self.window)), window, domain.copy(), False)
                fields["window_error"] = window["sup_error"]
        sup_output = fields.pop("sup_y")
        return Outcomes(settings.horizon, settings.divergence_threshold, **fields,
                        sup_output=sup_output, domain=domain)

    def _simulate(self, cases: CaseBatch, settings: SimulationSettings,
                  fields: dict[str, np.ndarray], domain: np.ndarray, exits: bool) -> None:
        """Fill the given fields of every case, and how cases left the model's domain,
        from one run with the settings."""
        # A merged batch pays for the union of its families' terms (32 sines of the noise
        # family for every case): simulate each family on its own and put the rows back.
        done, n = 0, len(cases)
        for rows, batch in cases.groups():
            def moved(message: str, fraction: float, done: int = done, size: int = len(rows),
                      family: str = batch.family) -> None:
                # the fraction of the whole batch: moves per family group and per chunk
                self.progress(f"{family}: {message}", (done + fraction * size) / n)

            result = simulate_batch(self.system, batch, settings, x0=cases.x0[rows],
                                    engine=self.options.engine, progress=moved, exits=exits)
            done += len(rows)
            for key, array in fields.items():
                value = getattr(result, key)
                array[rows] = (np.max(value, axis=1, initial=0.0)
                               if key in ("sup_state", "sup_y") else value)
            for j, exit_ in result.domain.items():
                domain[rows[j]] = exit_.describe()


def margin(out: Outcomes, options: MonteCarloOptions) -> np.ndarray:
    """The violation margin of every case (≥ 1: violated), see the module docstring."""
    with np.errstate(all="ignore"):
        size = np.log1p(np.nan_to_num(out.sup_state, nan=np.inf)) / math.log1p(out.threshold)
        late = 1.0 + (out.horizon - np.nan_to_num(out.escape_time, nan=out.horizon)) / out.horizon
        score = np.where(out.diverged, np.maximum(late, 1.0), np.minimum(size, 1.0 - 1e-12))
        tracking = options.tracking
        if tracking is not None and tracking.final is not None:
            window = np.abs(out.window_error) / tracking.final
            score = np.maximum(score, np.where(np.isfinite(window), window, 0.0))
        if tracking is not None and tracking.sup is not None:
            ratio = np.abs(out.sup_error) / tracking.sup
            score = np.maximum(score, np.where(np.isfinite(ratio), ratio, 0.0))
    return np.asarray(score, dtype=float)
