"""The Monte Carlo envelope of a stored run, re-simulated (the store keeps metrics, not
traces): random cases drawn as the run drew them, the nominal trajectory and the worst
stored case, each through the project's engine with the run's settings.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from nlverify.evidence import KeptCase
from nlverify.falsify.cases import CaseBatch, from_records, random_cases
from nlverify.falsify.options import MonteCarloOptions
from nlverify.falsify.simulate import Simulator
from nlverify.model.system import System
from nlverify.sim.engine import simulate_batch

TRAJECTORIES = 60  # re-simulated for the band (at most the run's own sample count)
POINTS = 1200  # time points kept per curve: enough for the eye, small enough for the SVG
DRAWN = 20_000  # random cases drawn (parameters only) to pick the envelope's from
_CHUNK = 20  # traces kept per batch: bounds memory (each trace has up to 20,000 rows)


@dataclasses.dataclass(frozen=True)
class Envelope:
    """Output 0 of ``samples`` re-simulated trajectories on a common time grid (NaN after an
    escape), the nominal trace, the worst stored case and its disturbance."""

    output: str
    t: np.ndarray
    samples: np.ndarray  # (N, len t)
    nominal: np.ndarray | None
    worst: tuple[np.ndarray, np.ndarray] | None
    disturbance: tuple[np.ndarray, np.ndarray] | None  # (times, (len, channels))
    channels: tuple[str, ...]


def _rows(n: int) -> np.ndarray:
    """The rows of an n-row trace grid kept for plotting (about ``POINTS`` of them)."""
    return np.arange(0, n, max(1, n // POINTS))


def _output(trace: Any, rows: np.ndarray) -> np.ndarray:
    """Output 0 of a trace at the given rows of the common grid; NaN past the trace's end
    (an escape stops the trace)."""
    out = np.full(len(rows), np.nan)
    inside = rows < len(trace.t)
    out[inside] = trace.y[rows[inside], 0]
    return out


def _traces(system: System, sim: Simulator, cases: CaseBatch, keep_nominal: bool
            ) -> tuple[list[Any], Any, np.ndarray]:
    """The traces of the cases (and the nominal one) and the grid's trace times."""
    settings = dataclasses.replace(sim.settings(),
                                   keep=tuple(str(k) for k in range(len(cases)))
                                   + (("nominal",) if keep_nominal else ()))
    result = simulate_batch(system, cases.batch, settings, x0=cases.x0,
                            engine=sim.options.engine)
    assert result.grid is not None
    return ([result.traces[str(k)] for k in range(len(cases))],
            result.traces.get("nominal"), result.grid.trace_times())


def envelope(system: System, options: MonteCarloOptions, seed: int,
             worst: KeptCase | None, trajectories: int = TRAJECTORIES) -> Envelope:
    """Re-simulate ``trajectories`` of the run's random draws (spread evenly over its
    random stage), the nominal loop and the stored ``worst`` case."""
    sim = Simulator(system, options)
    loop = system.loop
    n = max(1, min(trajectories, options.samples))
    # The run's own draws, spread over its families (draw k is SeedSequence([seed, k]) in
    # the family the run gave it); past DRAWN samples, n draws of the same families.
    total = options.samples if options.samples <= DRAWN else n
    drawn = random_cases(loop, options.families, total, seed, options.horizon)
    picked = np.unique(np.linspace(0, total - 1, n).round().astype(int))
    n = len(picked)
    samples: list[np.ndarray] = []
    t = rows = nominal = None
    for lo in range(0, n, _CHUNK):
        part = drawn.select(picked[lo:lo + _CHUNK])
        traces, nominal_trace, times = _traces(system, sim, part, keep_nominal=lo == 0)
        if rows is None:
            rows = _rows(len(times))
            t = times[rows]
        if nominal_trace is not None:
            nominal = _output(nominal_trace, rows)
        samples.extend(_output(trace, rows) for trace in traces)
    assert t is not None
    worst_trace = disturbance = None
    if worst is not None:
        case = from_records([worst.record()], len(loop.w))
        # a case judged on an extended run is re-run to that horizon, as replay does
        worst_sim = Simulator(system, options.model_copy(
            update={"horizon": worst.horizon or options.horizon}))
        (trace,), _, times = _traces(system, worst_sim, case, keep_nominal=False)
        kept = _rows(len(times))
        kept = kept[kept < len(trace.t)]
        worst_trace = (times[kept], trace.y[kept, 0])
        disturbance = (times[kept], np.array([case.evaluate(float(s))[0]
                                              for s in times[kept]]))
    return Envelope(system.output_names[0], t, np.vstack(samples), nominal, worst_trace,
                    disturbance, tuple(loop.w_names))
