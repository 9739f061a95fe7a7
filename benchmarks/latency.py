"""Latency of small commands: each row of issue 22's table timed in fresh processes.

Every timing is one new Python process running the command (``python -c "from
nlverify.cli import main; main()" ...``) from the checkout's root, with that checkout first
on ``PYTHONPATH``, so the code timed is the checkout's whatever is installed. A warm row
is run once untimed first (caches filled); the cold row starts each run with an empty
``NLVERIFY_CACHE_DIR`` and an empty numba cache (Python's bytecode is written and kept,
as an installed package has it). Each row reports the median wall time of
``--runs`` runs, the median CPU time of the process (user + system, all its threads: less
sensitive than the wall time to other processes on a shared machine, and above it when
the command computes on several threads), and the load average (1 min) before and after.

With ``--compare [NAME=]CHECKOUT`` (repeatable) the same rows are timed on other
checkouts too (e.g. the code before a change, ``git worktree add /tmp/before <commit>``),
interleaved run by run, so that all see the same load on a shared machine; this checkout's
column is then "after"::

    python benchmarks/latency.py --runs 5
    python benchmarks/latency.py --compare /tmp/before --json latency.json
    python benchmarks/latency.py --compare before=/tmp/a --compare mine=/tmp/b --rows validate
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
ENTRY = "from nlverify.cli import main; main()"


@dataclasses.dataclass(frozen=True)
class Row:
    """One line of the table: the command, and whether its caches start warm or empty."""

    name: str
    label: str  # as the table prints it
    args: Callable[[Path], list[str]]  # the command's arguments, given the run's scratch dir
    warm: bool = True
    needs_run: bool = False  # reads the store: one stored run is written first


def _check(extra: Sequence[str] = ()) -> Callable[[Path], list[str]]:
    return lambda scratch: ["check", "specs/example11.yaml", "--db",
                            str(scratch / "runs.db"), *extra]


ROWS = (
    Row("validate", "`nlverify validate specs/example11.yaml`, validated before",
        lambda scratch: ["validate", "specs/example11.yaml"]),
    Row("validate-new", "`nlverify validate specs/example11.yaml`, first time (empty caches)",
        lambda scratch: ["validate", "specs/example11.yaml"], warm=False),
    Row("check", "`nlverify check specs/example11.yaml`, warm", _check()),
    Row("montecarlo", "`nlverify check specs/example11.yaml --only montecarlo`, warm",
        _check(["--only", "montecarlo"])),
    Row("results", "`nlverify results list`",
        lambda scratch: ["results", "list", "--db", str(scratch / "runs.db")], needs_run=True),
    Row("certify", "`nlverify certify specs/example15.yaml`, warm",
        lambda scratch: ["certify", "specs/example15.yaml", "--db",
                         str(scratch / "runs.db")]),
    Row("cold", "`nlverify check specs/example11.yaml`, cold (empty caches)", _check(),
        warm=False),
)

# a quick check that leaves one run in the store, for the rows that read it
STORED_RUN = Row("stored", "", _check(["--only", "structure"]))


@dataclasses.dataclass
class Checkout:
    """A checkout timed, with its own warm caches and store for the whole session."""

    name: str
    root: Path
    scratch: Path

    def env(self, cache: Path) -> dict[str, str]:
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join([str(self.root), env.get("PYTHONPATH", "")])
        env["NLVERIFY_CACHE_DIR"] = str(cache / "nlverify")
        env["NUMBA_CACHE_DIR"] = str(cache / "numba")
        env.pop("NLVERIFY_DB", None)
        # An installed package has its bytecode (pip compiles it at install time): a shell
        # that forbids writing it would time compiling ~100 modules from source on every
        # run (about 0.5 s) instead of the command.
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        return env


Timing = tuple[float, float]  # wall seconds, CPU seconds


def run_once(checkout: Checkout, row: Row) -> Timing:
    """Wall and CPU seconds of one fresh process running the row's command (the exit code
    is the command's verdict: a crash, exit 3 or more or a signal, stops the bench)."""
    if row.warm:
        cache = checkout.scratch / "cache"
        return _timed(checkout, row, cache)
    return cold_run(checkout, row)


def cold_run(checkout: Checkout, row: Row) -> Timing:
    """A first run ever: empty nlverify and numba caches (a fresh directory each run)."""
    with tempfile.TemporaryDirectory(prefix="cold-", dir=checkout.scratch) as cache:
        return _timed(checkout, row, Path(cache))


def _timed(checkout: Checkout, row: Row, cache: Path) -> Timing:
    command = [sys.executable, "-c", ENTRY, *row.args(checkout.scratch)]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run(command, cwd=checkout.root, env=checkout.env(cache),
                          capture_output=True, text=True, check=False)
    elapsed = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if not 0 <= done.returncode <= 2:  # a crash, or killed by a signal (negative)
        raise SystemExit(f"{checkout.name}: {' '.join(command[3:])} exited "
                         f"{done.returncode}:\n{done.stderr[-2000:]}")
    return elapsed, cpu


def machine() -> dict[str, object]:
    """What the numbers were measured on."""
    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
            "platform": platform.platform(),
            "time_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime())}


def bench(checkouts: list[Checkout], rows: Sequence[Row], runs: int) -> list[dict[str, object]]:
    """Each row's median per checkout, the runs interleaved across checkouts."""
    out = []
    for row in rows:
        if row.warm:
            for c in checkouts:
                if row.needs_run:
                    run_once(c, STORED_RUN)
                run_once(c, row)  # fills the caches (and the store for `results list`)
        load_before = os.getloadavg()[0]
        times: dict[str, list[Timing]] = {c.name: [] for c in checkouts}
        for _ in range(runs):
            for c in checkouts:
                times[c.name].append(run_once(c, row))
        load_after = os.getloadavg()[0]
        median = {n: statistics.median(w for w, _ in t) for n, t in times.items()}
        cpu = {n: statistics.median(c for _, c in t) for n, t in times.items()}
        out.append({"row": row.name, "command": row.label, "load_before": load_before,
                    "load_after": load_after, "runs": times, "median": median,
                    "median_cpu": cpu})
        print(f"  {row.name}: " + ", ".join(f"{n} {median[n]:.2f} s ({cpu[n]:.2f} s CPU)"
                                            for n in times)
              + f" (load {load_before:.1f} → {load_after:.1f})", file=sys.stderr)
    return out


def table(results: list[dict[str, object]], names: list[str]) -> str:
    """The markdown table: wall and CPU seconds per checkout, the load average of each row."""
    head = ("| command | " + " | ".join(f"{n} wall (s)" for n in names) + " | "
            + " | ".join(f"{n} CPU (s)" for n in names) + " | load avg (1 min) |")
    lines = [head, "|" + "---|" * (2 * len(names) + 2)]
    for r in results:
        median, cpu = r["median"], r["median_cpu"]
        assert isinstance(median, dict) and isinstance(cpu, dict)
        cells = " | ".join([*(f"{median[n]:.2f}" for n in names),
                            *(f"{cpu[n]:.2f}" for n in names)])
        lines.append(f"| {r['command']} | {cells} | {r['load_before']:.1f} → "
                     f"{r['load_after']:.1f} |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3, help="timed runs per row (median)")
    parser.add_argument("--compare", metavar="[NAME=]CHECKOUT", action="append", default=[],
                        help="another checkout to time side by side (repeatable; its column "
                             "is NAME, by default 'before')")
    parser.add_argument("--rows", default=",".join(r.name for r in ROWS),
                        help="rows to time, comma-separated: " + ", ".join(r.name for r in ROWS))
    parser.add_argument("--json", metavar="FILE", help="also write the results as JSON")
    args = parser.parse_args(argv)
    wanted = args.rows.split(",")
    unknown = sorted(set(wanted) - {r.name for r in ROWS})
    if unknown:
        parser.error(f"unknown rows: {', '.join(unknown)}")
    rows = [r for r in ROWS if r.name in wanted]
    with tempfile.TemporaryDirectory(prefix="nlverify-latency-") as tmp:
        checkouts: list[Checkout] = []
        for item in args.compare:
            name, _, path = item.rpartition("=")
            checkouts.append(Checkout(name or "before", Path(path).resolve(),
                                      Path(tmp) / f"c{len(checkouts)}"))
        checkouts.append(Checkout("after" if args.compare else "this", REPO, Path(tmp) / "this"))
        if len({c.name for c in checkouts}) < len(checkouts):
            parser.error("two checkouts with one name: name them, --compare NAME=PATH")
        for c in checkouts:
            c.scratch.mkdir()
        info = machine()
        print(f"{info['cpu']}, {info['cores']} cores, Python {info['python']}, "
              f"{info['time_utc']} UTC", file=sys.stderr)
        results = bench(checkouts, rows, args.runs)
    names = [c.name for c in checkouts]
    print(table(results, names))
    if args.json:
        Path(args.json).write_text(json.dumps(
            {"machine": info, "runs": args.runs,
             "checkouts": {c.name: str(c.root) for c in checkouts}, "rows": results},
            indent=2) + "\n")


if __name__ == "__main__":
    main()
