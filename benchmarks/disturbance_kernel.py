"""The specialized kernel's cost a plant step per disturbance family, and where 2 threads pay.

    python benchmarks/disturbance_kernel.py [--spec specs/example11.yaml] [--threads]

Per family: N = 48 trajectories over 20 s (20,000 steps each) on the spec's specialized
kernel, one thread; CPU seconds of this process (``time.process_time``: on a shared
machine wall time measures the other sessions too) over the plant steps, the minimum of
``--rounds``. ``--threads``: wall time of batches of growing size on 1 and on 2 threads
(every batch allowed both: ``MIN_THREAD_WORK`` = 1), the minimum of interleaved rounds,
to read off the batch size from which 2 threads pay. Compiling or loading the kernel is
not timed. To compare two versions, run it from each checkout (``PYTHONPATH=<checkout>``).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from nlverify.model.build import build_system
from nlverify.sim import kernel
from nlverify.sim.compiled_model import sim_model
from nlverify.sim.disturbances import draw
from nlverify.sim.stepping import make_grid
from nlverify.spec.load import load_spec_file

FAMILIES = ("constant", "sinusoid", "multisine", "decaying", "piecewise", "noise")


def _setup(path: str) -> tuple:
    system = build_system(load_spec_file(path))
    model = sim_model(system)
    run = kernel.compiled_runner(model)
    if run is None or kernel.kernel_kind(model) != "specialized":
        raise SystemExit(f"{path}: no specialized kernel")
    return system, model, run


def per_family(path: str, rounds: int) -> None:
    system, model, run = _setup(path)
    grid = make_grid(model, 20.0, None, 4, None, 1e6)
    n = 48
    kernel.THREADS = 1
    x0, p = np.tile(model.x0, (n, 1)), np.tile(model.p_nominal, (n, 1))
    print("| family | ns a plant step (CPU, 1 thread) |\n|---|---|")
    for family in FAMILIES:
        batch = draw(family, n, system.loop.w_bound, seed=1)
        run(model, batch, x0, p, grid)
        best = np.inf
        for _ in range(rounds):
            started = time.process_time()
            run(model, batch, x0, p, grid)
            best = min(best, time.process_time() - started)
        print(f"| {family} | {best / (n * grid.steps) * 1e9:.1f} |", flush=True)


def threads(path: str, rounds: int) -> None:
    system, model, run = _setup(path)
    grid = make_grid(model, 2.0, None, 4, None, 1e6)
    kernel.MIN_THREAD_WORK = 1
    print("| family | plant steps | 1 thread (ms) | 2 threads (ms) | 1 / 2 |\n"
          "|---|---|---|---|---|")
    for family in ("constant", "sinusoid", "noise"):
        for n in (10, 20, 40, 80, 160, 320):
            batch = draw(family, n, system.loop.w_bound, seed=1)
            x0, p = np.tile(model.x0, (n, 1)), np.tile(model.p_nominal, (n, 1))
            best = {1: np.inf, 2: np.inf}
            for _ in range(rounds):
                for count in (1, 2):
                    kernel.THREADS = count
                    started = time.perf_counter()
                    run(model, batch, x0, p, grid)
                    best[count] = min(best[count], time.perf_counter() - started)
            print(f"| {family} | {n * grid.steps:,} | {best[1] * 1e3:.2f} | "
                  f"{best[2] * 1e3:.2f} | {best[1] / best[2]:.2f} |", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--spec", default="specs/example11.yaml")
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--threads", action="store_true",
                        help="1 against 2 threads by batch size instead")
    args = parser.parse_args()
    (threads if args.threads else per_family)(args.spec, args.rounds)


if __name__ == "__main__":
    main()
