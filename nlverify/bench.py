"""`nlverify bench`: the Appendix A model-follower campaign, fast engine vs reference.

θ̂ is drawn uniformly in [1, 3] per trajectory (``SeedSequence([seed, k])``) and given to
the kernel as a per-trajectory parameter; the loop runs 20 s with the controller sampled
at 400 Hz (one RK4 step per sample) and 10 plant RK4 substeps per sample. The fast engine
runs N trajectories; the reference engine (solve_ivp, rtol 1e-6 / atol 1e-9, restarted at
every sample) runs the first K of the same trajectories, and the two are compared there.
"""

from __future__ import annotations

import dataclasses
import resource
import sys
import time
import tracemalloc
from pathlib import Path
from typing import Any

import numpy as np

from nlverify.model.build import build_system
from nlverify.progress import Progress, no_progress
from nlverify.sim.disturbances import draw
from nlverify.sim.engine import SimulationSettings, simulate_batch
from nlverify.spec.load import load_spec_file

SPEC = Path(__file__).resolve().parent.parent / "specs" / "appendixA-model-follower.yaml"
SAMPLING = (400.0, "rk4")


@dataclasses.dataclass(frozen=True)
class BenchResult:
    """Throughputs, their ratio, agreement on the shared prefix and peak memory."""

    n: int
    reference_n: int
    fast_seconds: float
    reference_seconds: float
    compile_seconds: float
    agreement: dict[str, float]
    diverged: int
    tracking: int
    peak_traced_mib: float
    peak_rss_mib: float

    @property
    def fast_per_second(self) -> float:
        return self.n / self.fast_seconds

    @property
    def reference_per_second(self) -> float:
        return self.reference_n / self.reference_seconds if self.reference_n else float("nan")

    @property
    def ratio(self) -> float:
        return self.fast_per_second / self.reference_per_second

    def to_json(self) -> dict[str, Any]:
        return {
            "campaign": "Appendix A model follower, theta_hat ~ U[1, 3], 20 s, 400 Hz rk4 "
                        "controller, 10 plant RK4 substeps",
            "n": self.n, "reference_n": self.reference_n,
            "fast_seconds": self.fast_seconds, "reference_seconds": self.reference_seconds,
            "fast_trajectories_per_second": self.fast_per_second,
            "reference_trajectories_per_second": self.reference_per_second,
            "ratio": self.ratio, "compile_seconds": self.compile_seconds,
            "agreement": self.agreement, "diverged": self.diverged, "tracking": self.tracking,
            "peak_traced_mib": self.peak_traced_mib, "peak_rss_mib": self.peak_rss_mib,
        }


def theta_hats(n: int, seed: int) -> np.ndarray:
    """θ̂_k ~ U[1, 3] from SeedSequence([seed, k]) (the same whatever N)."""
    return np.array([np.random.default_rng(np.random.SeedSequence([seed, k])).uniform(1, 3)
                     for k in range(n)])


def _rss_mib() -> float:
    # ru_maxrss is in KiB on Linux, bytes on macOS.
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / (1024 * 1024 if sys.platform == "darwin" else 1024)


def run_bench(n: int = 10_000, reference_n: int = 4, seed: int = 0,
              progress: Progress = no_progress) -> BenchResult:
    """Run the campaign on both engines and compare them.

    Parameters
    ----------
    n
        Trajectories on the fast engine.
    reference_n
        Trajectories (the first ones of the same campaign) on the reference engine.
    seed
        Seed of the θ̂ draws.
    progress
        Called with (message, fraction done).
    """
    system = build_system(load_spec_file(str(SPEC)), symbolic=["theta_hat"])
    values = theta_hats(max(n, reference_n), seed)
    zero = draw("zero", max(n, reference_n), system.loop.w_bound, seed=seed)
    settings = SimulationSettings(horizon=20.0, substeps=10, sampling=SAMPLING)
    # Compile outside the timed region (and outside the memory trace).
    started = time.perf_counter()
    simulate_batch(system, zero.select(slice(0, 1)),
                   dataclasses.replace(settings, horizon=0.01),
                   parameters={"theta_hat": values[:1]})
    compile_seconds = time.perf_counter() - started

    tracemalloc.start()
    fast = simulate_batch(system, zero.select(slice(0, n)), settings,
                          parameters={"theta_hat": values[:n]},
                          progress=lambda m, f: progress(m, 0.5 * f))
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    reference_settings = dataclasses.replace(settings, rtol=1e-6, atol=1e-9)
    started = time.perf_counter()
    ref = simulate_batch(system, zero.select(slice(0, reference_n)), reference_settings,
                         engine="reference", parameters={"theta_hat": values[:reference_n]},
                         progress=lambda m, f: progress(m, 0.5 + 0.5 * f))
    reference_seconds = time.perf_counter() - started
    k = min(n, reference_n)
    ok = ~fast.diverged[:k] & ~ref.diverged[:k]
    scale = np.maximum(1.0, np.abs(ref.final_state[:k][ok]))
    agreement = {
        "max_final_error_difference": float(np.max(np.abs(
            fast.final_error[:k][ok] - ref.final_error[:k][ok]), initial=0.0)),
        "max_final_state_difference_relative": float(np.max(np.abs(
            fast.final_state[:k][ok] - ref.final_state[:k][ok]) / scale, initial=0.0)),
        "max_sup_y_difference": float(np.max(np.abs(fast.sup_y[:k][ok] - ref.sup_y[:k][ok]),
                                             initial=0.0)),
        "diverged_flags_equal": float(np.array_equal(fast.diverged[:k], ref.diverged[:k])),
    }
    tracking = int(np.sum(~fast.diverged & (np.abs(fast.final_error) < 0.05)))
    return BenchResult(n, reference_n, fast.elapsed_s, reference_seconds, compile_seconds,
                       agreement, int(fast.diverged.sum()), tracking, peak / 2**20,
                       _rss_mib())
