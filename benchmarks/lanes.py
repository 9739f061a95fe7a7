"""The lane kernel against the specialized kernel's loop, per model, in one process.

    python benchmarks/lanes.py specs/example11.yaml specs/appendixA-observer-xi.yaml

For each spec: N trajectories under a constant disturbance (the chunks the engine runs in
lanes, see nlverify/sim/lanes.py), 20 s, the engine's grid; three interleaved rounds of
the specialized kernel one trajectory an iteration and in lanes (medians), and whether
both give the same doubles. Compiling (or loading) both kernels is not timed.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

from nlverify.model.build import build_system
from nlverify.sim import kernel
from nlverify.sim.compiled_model import sim_model
from nlverify.sim.disturbances import draw
from nlverify.sim.stepping import make_grid
from nlverify.spec.load import load_spec_file

FIELDS = ("sup_state", "sup_y", "sup_u", "sup_error", "final_error", "final_state",
          "escape_time")


def measure(path: str, n: int, rounds: int) -> str:
    system = build_system(load_spec_file(path))
    model = sim_model(system)
    scalar = kernel.compiled_runner(model, lanes=False)
    if scalar is None or kernel.kernel_kind(model) != "specialized" or not kernel.load_lanes(
            model):
        return f"{path}: no lane kernel (the model runs on the generic kernel or numpy)"
    simd = kernel.compiled_runner(model)
    assert simd is not None
    grid = make_grid(model, 20.0, None, 10, None, 1e6)
    batch = draw("constant", n, system.loop.w_bound, seed=0)
    x0, p = np.tile(model.x0, (n, 1)), np.tile(model.p_nominal, (n, 1))
    times: dict[str, list[float]] = {"scalar": [], "lanes": []}
    for _ in range(rounds):
        for name, runner in (("scalar", scalar), ("lanes", simd)):
            started = time.perf_counter()
            result, _ = runner(model, batch, x0, p, grid)
            times[name].append(time.perf_counter() - started)
            if name == "scalar":
                first = result
    same = all(np.array_equal(getattr(first, f), getattr(result, f), equal_nan=True)
               for f in FIELDS)
    a, b = statistics.median(times["scalar"]), statistics.median(times["lanes"])
    return (f"{path}: {model.mode}, {model.n_states} states, {grid.steps} plant steps, "
            f"N = {n}: scalar {a:.2f} s, lanes {b:.2f} s, {a / b:.2f}x, "
            f"{'bit-identical' if same else 'DIFFERENT'}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("specs", nargs="+")
    parser.add_argument("--n", type=int, default=400)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    print(f"load average {os.getloadavg()[0]:.1f}", flush=True)
    for path in args.specs:
        print(measure(path, args.n, args.rounds), flush=True)
    print(f"load average {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
