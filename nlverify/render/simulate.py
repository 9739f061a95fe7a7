"""Simulations on the terminal: the trajectories of `simulate` and the timings of `bench`."""

from __future__ import annotations

import math
import sys
from typing import TYPE_CHECKING

from nlverify.render.base import console, print_json, rows_table

if TYPE_CHECKING:
    from nlverify.app.bench import BenchResult
    from nlverify.app.bench_campaign import CampaignBench
    from nlverify.app.simulate import SimulationRun


def metrics_rows(run: SimulationRun) -> list[dict[str, str]]:
    """One row per trajectory: escape time, sups of y, u, the error and the states."""
    r = run.result
    return [{
        "#": str(k),
        "escape": "-" if math.isnan(r.escape_time[k]) else f"{r.escape_time[k]:.6g}" + (
            " (left the domain)" if k in r.domain else ""),
        "sup |y|": ", ".join(f"{v:.4g}" for v in r.sup_y[k]),
        "sup |u|": ", ".join(f"{v:.4g}" for v in r.sup_u[k]),
        "sup |e| (t >= T/2)": f"{r.sup_error[k]:.4g}",
        "e(T)": f"{r.final_error[k]:.4g}",
        "max sup |x_i|": f"{r.sup_state[k].max() if r.sup_state.shape[1] else 0:.4g}",
    } for k in range(len(r))]


def show_simulation(run: SimulationRun, as_json: bool) -> None:
    """`nlverify simulate`: the step warnings (stderr), one row per trajectory, the time
    it took and the error estimate."""
    if as_json:
        print_json(run.to_json())
        return
    for warning in run.warnings:
        sys.stderr.write(f"warning: {warning}\n")
    r = run.result
    title = (f"{run.system.name}: {run.disturbance.family} disturbance, {r.engine} engine, "
             f"T = {r.grid.horizon if r.grid else run.settings.horizon:g}")
    con = console()
    con.print(rows_table(title, metrics_rows(run)))
    note = f"{r.elapsed_s:.2f} s simulating"
    if r.compile_s > 0.05:
        note += f", {r.compile_s:.2f} s compiling"
    if r.step_halving_error is not None:
        note += f"; step-halving error estimate {r.step_halving_error:.2g}"
    con.print(note + (f"; plot written to {run.plot}" if run.plot else ""))


def _times(ratio: float | None, spec: str) -> str:
    """A ratio as "12.3x", or "–" where its baseline was not measured (--plain-n 0)."""
    return "–" if ratio is None else f"{ratio:{spec}}x"


def show_bench(result: BenchResult, as_json: bool) -> None:
    """`nlverify bench`: each engine's throughput and its ratio to the fast engine, the
    scaling rows, the agreement of the results and how many tracked."""
    from nlverify.app.bench import CAMPAIGN

    if as_json:
        print_json(result.to_json())
        return
    con = console()
    labels = {"fast": "fast engine (generated kernel, SIMD lanes)",
              "scalar": "fast engine without lanes (one trajectory an iteration)",
              "handwritten": "hand-written numba kernel (benchmarks/)",
              "plain_solve_ivp": "plain solve_ivp per trajectory (benchmarks/)",
              "reference": "reference engine (solve_ivp)"}
    rows = [{"": labels[key], "trajectories": str(row.n), "horizon": f"{row.horizon:g}",
             "seconds": f"{row.seconds:.3g}", "trajectories/s": f"{row.per_second:.4g}",
             "fast engine ratio": _times(result.ratio(key), ".3g")}
            for key, row in result.rows.items()]
    con.print(rows_table(CAMPAIGN, rows))
    con.print(f"fast engine: {_times(result.ratio('plain_solve_ivp'), '.4g')} plain "
              f"solve_ivp, {_times(result.ratio('handwritten'), '.3g')} the hand-written "
              "kernel; compile "
              f"{result.compile_seconds:.2f} s")
    extra = [{"": "fast engine", "trajectories": str(r.n), "horizon": f"{r.horizon:g}",
              "seconds": f"{r.seconds:.3g}", "trajectories/s": f"{r.per_second:.4g}",
              "peak traced MiB": f"{r.peak_traced_mib or 0:.1f}",
              "peak RSS MiB": f"{r.peak_rss_mib or 0:.0f}"}
             for r in (*result.scaling, *result.horizons)]
    if extra:
        con.print(rows_table("scaling in N and in the horizon", extra))
    agreement = ", ".join(f"{k} {v:.3g}" for k, v in result.agreement.items())
    con.print(f"agreement: {agreement}")
    con.print(f"{result.tracking} of {result.rows['fast'].n} track (|y(20) - 1| < 0.05), "
              f"{result.diverged} diverged")


def show_campaign_bench(result: CampaignBench, as_json: bool) -> None:
    """`nlverify bench --campaign`: each run's wall time and load, then each executor's
    median and its speed-up over serial, and whether the stored results agree."""
    if as_json:
        print_json(result.to_json())
        return
    con = console()
    labels = {"serial": "serial", "local": "process pool", "dask": "Dask LocalCluster"}
    rows = [{"executor": labels[r.executor], "workers": str(r.workers),
             "wall s": f"{r.wall:.1f}", "CPU s": f"{r.cpu:.1f}",
             "campaign s": f"{r.campaign:.1f}",
             "units' compute s": f"{r.unit_seconds:.1f}",
             "load before, after": f"{r.load_before:.2f}, {r.load_after:.2f}"}
            for r in (result.warmup, *result.runs)]
    rows[0]["executor"] += " (warm-up, not counted)"
    con.print(rows_table(f"{result.file}: {result.units} units, {result.cores} cores", rows,
                         numeric=("workers", "wall s", "CPU s", "campaign s",
                                  "units' compute s")))
    con.print("; ".join(f"{labels[e]} {result.wall(e):.1f} s ({result.speedup(e):.2f}x)"
                        for e in ("serial", "local", "dask"))
              + " (median wall, speed-up over serial)")
    con.print("stored results identical on every executor" if result.identical else
              "stored results DIFFER between executors")

