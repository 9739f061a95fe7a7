"""`nlverify bench`: the Appendix A model-follower campaign on four implementations.

θ̂ is drawn uniformly in [1, 3] per trajectory (``SeedSequence([seed, k])``) and given to
the kernel as a per-trajectory parameter; the loop runs 20 s with the controller sampled
at 400 Hz (one RK4 step per sample) and 10 plant RK4 substeps per sample. Measured in
one process:

- the fast engine (the model's generated kernel, its trajectories in SIMD lanes:
  :mod:`nlverify.sim.lanes`), N trajectories;
- the same generated kernel one trajectory per loop iteration (the engine without
  lanes), the same N, interleaved with the others;
- the same loop hand-written as one numba kernel (``benchmarks/handwritten.py``, kept
  outside the package as the yardstick), the same N trajectories, interleaved with the
  fast engine (``rounds`` times each, medians reported);
- plain ``solve_ivp`` per trajectory, restarted at every sample, as a user writes it
  (``benchmarks/plain.py``), on the first few trajectories: the headline ratio;
- the reference engine (solve_ivp, rtol 1e-6 / atol 1e-9, restarted at every sample).

Optional rows: throughput and memory at N = 10³, 10⁴, 10⁵ and the cost at horizons 10,
20 and 40 s. The benchmarks folder is found next to the package (a source checkout);
without it the hand-written and plain rows are absent.
"""

from __future__ import annotations

import dataclasses
import importlib
import resource
import statistics
import sys
import time
import tracemalloc
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from nlverify.model.build import build_system
from nlverify.model.system import System
from nlverify.progress import Progress, no_progress
from nlverify.sim import kernel
from nlverify.sim.compiled_model import sim_model
from nlverify.sim.disturbances import draw
from nlverify.sim.engine import BatchResult, SimulationSettings, simulate_batch
from nlverify.sim.stepping import Metrics, make_grid
from nlverify.spec.load import load_spec_file
from nlverify.spec.package_data import BENCH_SPEC

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"
SAMPLING = (400.0, "rk4")
CAMPAIGN = ("Appendix A model follower, theta_hat ~ U[1, 3], 400 Hz rk4 controller, 10 "
            "plant RK4 substeps")
SCALING_N = (1_000, 10_000, 100_000)
HORIZONS = (10.0, 20.0, 40.0)


@dataclasses.dataclass(frozen=True)
class Row:
    """One measured implementation: trajectories, seconds (median over rounds)."""

    name: str
    n: int
    seconds: float
    horizon: float = 20.0
    peak_traced_mib: float | None = None
    peak_rss_mib: float | None = None

    @property
    def per_second(self) -> float:
        return self.n / self.seconds if self.n and self.seconds > 0 else float("nan")

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "n": self.n, "seconds": self.seconds,
                "horizon": self.horizon, "trajectories_per_second": self.per_second,
                "peak_traced_mib": self.peak_traced_mib, "peak_rss_mib": self.peak_rss_mib}


@dataclasses.dataclass(frozen=True)
class BenchResult:
    """The rows, the ratios between them and the agreement of their results."""

    rows: dict[str, Row]              # fast, scalar, handwritten, plain_solve_ivp, reference
    compile_seconds: float
    agreement: dict[str, float]
    diverged: int
    tracking: int
    scaling: list[Row]
    horizons: list[Row]

    def ratio(self, baseline: str) -> float | None:
        """Fast-engine throughput over that of ``baseline`` (None when not measured)."""
        row = self.rows.get(baseline)
        return self.rows["fast"].per_second / row.per_second if row else None

    def to_json(self) -> dict[str, Any]:
        return {
            "campaign": CAMPAIGN, "rows": {k: r.to_json() for k, r in self.rows.items()},
            "ratio_to_plain_solve_ivp": self.ratio("plain_solve_ivp"),
            "ratio_to_handwritten": self.ratio("handwritten"),
            "ratio_to_reference": self.ratio("reference"),
            "ratio_to_scalar": self.ratio("scalar"),
            "compile_seconds": self.compile_seconds, "agreement": self.agreement,
            "diverged": self.diverged, "tracking": self.tracking,
            "scaling": [r.to_json() for r in self.scaling],
            "horizons": [r.to_json() for r in self.horizons],
        }


def theta_hats(n: int, seed: int) -> np.ndarray:
    """θ̂_k ~ U[1, 3] from SeedSequence([seed, k]) (the same whatever N)."""
    return np.array([np.random.default_rng(np.random.SeedSequence([seed, k])).uniform(1, 3)
                     for k in range(n)])


def _rss_mib() -> float:
    # ru_maxrss is in KiB on Linux, bytes on macOS.
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / (1024 * 1024 if sys.platform == "darwin" else 1024)


def _benchmarks(name: str) -> ModuleType | None:
    """A yardstick module of the source checkout's benchmarks folder, if there is one."""
    if not (BENCHMARKS / f"{name}.py").is_file():
        return None
    if str(BENCHMARKS) not in sys.path:
        sys.path.insert(0, str(BENCHMARKS))
    return importlib.import_module(name)


class _Campaign:
    """The built system and the draws, shared by every row."""

    def __init__(self, n: int, seed: int) -> None:
        self.system: System = build_system(load_spec_file(str(BENCH_SPEC)), symbolic=["theta_hat"])
        self.theta = theta_hats(n, seed)
        self.zero = draw("zero", n, self.system.loop.w_bound, seed=seed)

    def fast(self, n: int, horizon: float = 20.0, engine: str = "fast", rtol: float = 1e-9,
             atol: float = 1e-12) -> BatchResult:
        settings = SimulationSettings(horizon=horizon, substeps=10, sampling=SAMPLING,
                                      rtol=rtol, atol=atol)
        return simulate_batch(self.system, self.zero.select(slice(0, n)), settings,
                              engine=engine, parameters={"theta_hat": self.theta[:n]})

    def scalar(self, n: int) -> Metrics:
        """The fast engine's chunk runner with the lanes off: the specialized kernel one
        trajectory per loop iteration (one chunk of n, the engine's grid)."""
        model = sim_model(self.system, SAMPLING)
        runner = kernel.compiled_runner(model, lanes=False)
        assert runner is not None
        grid = make_grid(model, 20.0, None, 10, None, 1e6)
        metrics, _ = runner(model, self.zero.select(slice(0, n)), np.tile(model.x0, (n, 1)),
                            self.theta[:n, None], grid)
        return metrics


def _timed(run: Callable[[], Any]) -> tuple[float, Any]:
    started = time.perf_counter()
    value = run()
    return time.perf_counter() - started, value


def _memory_row(campaign: _Campaign, n: int, horizon: float) -> Row:
    tracemalloc.start()
    seconds, _ = _timed(lambda: campaign.fast(n, horizon))
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return Row("fast", n, seconds, horizon, peak / 2**20, _rss_mib())


def run_bench(n: int = 2_000, reference_n: int = 2, seed: int = 0,
              progress: Progress = no_progress, plain_n: int = 2, rounds: int = 3,
              scaling: bool = False, horizons: bool = False) -> BenchResult:
    """Run the campaign on the four implementations and compare them.

    Parameters
    ----------
    n
        Trajectories on the fast engine and the hand-written kernel.
    reference_n, plain_n
        Trajectories (the first ones of the same campaign) on the reference engine and
        on the plain solve_ivp loop.
    seed
        Seed of the θ̂ draws.
    progress
        Called with (message, fraction done).
    rounds
        Interleaved rounds of the fast engine and the hand-written kernel.
    scaling, horizons
        Also measure N = 10³, 10⁴, 10⁵ (throughput and peak memory) and horizons 10,
        20, 40 s at N = n.
    """
    size = max(n, reference_n, plain_n, *(SCALING_N if scaling else ()))
    campaign = _Campaign(size, seed)
    progress("compiling", 0.0)
    # The campaign runs on the specialized kernel, in lanes, whatever N (below
    # SPECIALIZE_WORK the engine would choose the generic one to save compiling, below
    # lanes.LANES_WORK the specialized kernel's loop without lanes).
    model = sim_model(campaign.system, SAMPLING)
    compile_seconds, _ = _timed(lambda: (kernel.compiled_runner(model),
                                         kernel.load_lanes(model)))
    handwritten = _benchmarks("handwritten")
    if handwritten is not None:
        handwritten.run(campaign.theta[:1], horizon=0.01)
    fast_times, hand_times, scalar_times = [], [], []
    for r in range(rounds):
        progress(f"round {r + 1} of {rounds}: fast engine, without lanes and hand-written "
                 "kernel", 0.6 * r / rounds)
        seconds, fast = _timed(lambda: campaign.fast(n))
        fast_times.append(seconds)
        seconds, scalar = _timed(lambda: campaign.scalar(n))
        scalar_times.append(seconds)
        if handwritten is not None:
            seconds, hand = _timed(lambda: handwritten.run(campaign.theta[:n]))
            hand_times.append(seconds)
    rows = {"fast": Row("fast", n, statistics.median(fast_times)),
            "scalar": Row("scalar", n, statistics.median(scalar_times))}
    # 1.0 where every metric of every trajectory is the same double in both (NaN for NaN)
    agreement: dict[str, float] = {"scalar_bit_identical": float(all(
        np.array_equal(getattr(fast, name), getattr(scalar, name), equal_nan=True)
        for name in ("sup_state", "sup_y", "sup_u", "sup_error", "final_error",
                     "final_state", "escape_time")))}
    ok = ~fast.diverged
    if handwritten is not None:
        rows["handwritten"] = Row("handwritten", n, statistics.median(hand_times))
        agreement["handwritten_max_final_state_difference"] = float(np.max(np.abs(
            fast.final_state[ok] - hand["final_state"][ok]), initial=0.0))
        agreement["handwritten_max_sup_y_difference"] = float(np.max(np.abs(
            fast.sup_y[ok, 0] - hand["sup_y"][ok]), initial=0.0))
    plain = _benchmarks("plain")
    if plain is not None and plain_n:
        progress("plain solve_ivp", 0.6)
        seconds, finals = _timed(lambda: np.array([plain.trajectory(th)
                                                   for th in campaign.theta[:plain_n]]))
        rows["plain_solve_ivp"] = Row("plain_solve_ivp", plain_n, seconds)
        k = min(n, plain_n)
        agreement["plain_max_final_state_difference"] = float(np.max(np.abs(
            fast.final_state[:k] - finals[:k]), initial=0.0))
    if reference_n:
        progress("reference engine", 0.7)
        seconds, ref = _timed(lambda: campaign.fast(reference_n, engine="reference",
                                                    rtol=1e-6, atol=1e-9))
        rows["reference"] = Row("reference", reference_n, seconds)
        k = min(n, reference_n)
        both = ~fast.diverged[:k] & ~ref.diverged[:k]
        agreement["reference_max_final_state_difference"] = float(np.max(np.abs(
            fast.final_state[:k][both] - ref.final_state[:k][both]), initial=0.0))
        agreement["reference_diverged_flags_equal"] = float(np.array_equal(
            fast.diverged[:k], ref.diverged[:k]))
    progress("scaling rows", 0.8)
    scaled = [_memory_row(campaign, m, 20.0) for m in (SCALING_N if scaling else ())]
    timed = [_memory_row(campaign, n, h) for h in (HORIZONS if horizons else ())]
    tracking = int(np.sum(~fast.diverged & (np.abs(fast.final_error) < 0.05)))
    progress("done", 1.0)
    return BenchResult(rows, compile_seconds, agreement, int(fast.diverged.sum()), tracking,
                       scaled, timed)
