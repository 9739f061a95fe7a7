"""`nlverify bench --campaign FILE`: a campaign file timed on each executor, serial, a
process pool and a Dask LocalCluster, each run as a user runs it.

Every run is its own ``nlverify campaign FILE --executor E --workers W --db NEW --json``
process (start-up, imports, planning, worker start and judging included: what a user
waits for), with a new results database, so no run reuses another's processes or stored
units. One untimed serial run first fills the kernel cache (the first run of a model
compiles it; every run after loads it); then ``rounds`` rounds, each running the three
executors one after the other, so that a machine whose load drifts loads them alike.
The load average is read before and after every run, and each run's CPU seconds (its
workers' included): on a loaded machine the wall times say little about scaling, the CPU
seconds say what the extra processes cost. The stored results of every run are compared
with the serial one's, unit by unit, digit for digit.
"""

from __future__ import annotations

import dataclasses
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from nlverify.progress import Progress, no_progress

EXECUTORS = ("serial", "local", "dask")


@dataclasses.dataclass(frozen=True)
class CampaignTiming:
    """One run of the campaign: its executor, wall time, and the machine's load."""

    executor: str
    workers: int
    wall: float            # seconds of the whole `nlverify campaign` process
    cpu: float             # its CPU seconds (user and system, its workers included)
    campaign: float        # the campaign's own seconds (plan, run, judge)
    unit_seconds: float    # the units' compute seconds, summed
    load_before: float     # 1-minute load average
    load_after: float
    exit_code: int

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class CampaignBench:
    """The runs of every executor and whether their stored results agree."""

    file: str
    units: int
    cores: int
    warmup: CampaignTiming
    runs: tuple[CampaignTiming, ...]
    identical: bool  # every run stored the serial run's results, digit for digit

    def wall(self, executor: str) -> float:
        """The median wall time of an executor's runs."""
        return statistics.median(r.wall for r in self.runs if r.executor == executor)

    def speedup(self, executor: str) -> float:
        """Serial wall time over the executor's (medians)."""
        return self.wall("serial") / self.wall(executor)

    def to_json(self) -> dict[str, Any]:
        return {"file": self.file, "units": self.units, "cores": self.cores,
                "warmup": self.warmup.to_json(), "runs": [r.to_json() for r in self.runs],
                "wall": {e: self.wall(e) for e in EXECUTORS},
                "speedup": {e: self.speedup(e) for e in EXECUTORS},
                "identical": self.identical}


def _results(db: Path) -> dict[str, list[tuple[str, str, str]]]:
    """Per unit key, each result as (target, verdict, metrics as JSON text), the
    wall-clock metrics left out (they differ between any two runs)."""
    from nlverify.checks.metric_names import design_metrics
    from nlverify.store.campaigns import unit_rows
    from nlverify.store.db import Store

    store = Store.open(str(db), readonly=True)
    try:
        (campaign,) = store.db.execute("select id from campaigns").fetchall()
        return {row.key: [(r.target, str(r.verdict), json.dumps(design_metrics(r.metrics),
                                                                 sort_keys=True))
                          for r in store.results(row.run_id)]
                for row in unit_rows(store, campaign[0]) if row.run_id is not None}
    finally:
        store.close()


def _run(file: str, executor: str, workers: int, db: Path
         ) -> tuple[CampaignTiming, dict[str, Any]]:
    # the JUnit file next to the database: not where the campaign file says (the cwd)
    package_root = str(Path(__file__).resolve().parents[2])
    path = os.environ.get("PYTHONPATH")
    env = {**os.environ, "PYTHONPATH": package_root + (os.pathsep + path if path else "")}
    command = [sys.executable, "-c", "from nlverify.cli import main; main()", "campaign",
               file, "--executor", executor, "--workers", str(workers), "--db", str(db),
               "--junit", str(db.with_suffix(".xml")), "--json"]
    before, used = os.getloadavg()[0], _children_cpu()
    started = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True, env=env, check=False)
    wall = time.perf_counter() - started
    after, cpu = os.getloadavg()[0], _children_cpu() - used
    if done.returncode not in (0, 1):  # 1: an expectation failed, the timing still holds
        last = (done.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise RuntimeError(f"nlverify campaign {file} --executor {executor} exited "
                           f"{done.returncode}: {last}")
    data = json.loads(done.stdout)
    from nlverify.store.campaigns import unit_rows
    from nlverify.store.db import Store

    store = Store.open(str(db), readonly=True)
    try:
        units = sum(r.seconds or 0.0 for r in unit_rows(store, data["campaign_id"]))
    finally:
        store.close()
    return CampaignTiming(executor, workers, wall, cpu, float(data["seconds"]), units,
                          before, after, done.returncode), data


def _children_cpu() -> float:
    # the finished children's, and theirs (a pool's and a cluster's workers are waited for)
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run_campaign_bench(file: str, workers: int = 2, rounds: int = 1,
                       progress: Progress = no_progress) -> CampaignBench:
    """Time ``file`` serial, on a pool of ``workers`` processes and on a LocalCluster of
    as many, ``rounds`` times each, interleaved, after one untimed serial run.

    Raises
    ------
    SpecError
        For a campaign that does not plan (before anything runs).
    RuntimeError
        When a run ends other than passed or failed (an interrupt, a crash).
    """
    from nlverify.campaign.model import load_campaign_file
    from nlverify.campaign.plan import plan_campaign
    from nlverify.campaign.threads import cores

    plan_campaign(load_campaign_file(file))

    runs: list[CampaignTiming] = []
    identical = True
    with tempfile.TemporaryDirectory(prefix="nlverify-bench-") as folder:
        progress("serial warm-up run (fills the kernel cache)", 0.0)
        warmup, data = _run(file, "serial", 1, Path(folder) / "warmup.db")
        reference = _results(Path(folder) / "warmup.db")
        total = rounds * len(EXECUTORS)
        for r in range(rounds):
            for i, executor in enumerate(EXECUTORS):
                count = 1 if executor == "serial" else workers
                progress(f"round {r + 1} of {rounds}: {executor}, {count} worker(s)",
                         (r * len(EXECUTORS) + i) / total)
                db = Path(folder) / f"{executor}-{r}.db"
                runs.append(_run(file, executor, count, db)[0])
                identical = identical and _results(db) == reference
    progress("done", 1.0)
    return CampaignBench(file, int(data["units"]), cores(), warmup, tuple(runs), identical)


__all__ = ["CampaignBench", "CampaignTiming", "run_campaign_bench"]
