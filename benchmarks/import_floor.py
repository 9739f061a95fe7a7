"""How much of a command's time is importing: each command run in fresh processes under
``python -X importtime``, with the time spent importing (the top-level imports'
cumulative microseconds, every module nlverify and its libraries load, lazily or not)
and the process's wall time, medians of ``--runs``, and the libraries that cost most.

``-X importtime`` itself slows imports a little, so both columns are somewhat above a
plain run's; the share of the wall time that is importing is what the table is for: a
latency target below the import time cannot be met by the code that runs after.

    python benchmarks/import_floor.py --runs 5
    python benchmarks/import_floor.py --runs 3 --json floor.json
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
ENTRY = "from nlverify.cli import main; main()"
# name: (arguments, whether each run starts from an empty cache directory)
COMMANDS = {
    "validate": (["validate", "specs/example11.yaml"], False),  # validated before
    "validate-new": (["validate", "specs/example11.yaml"], True),  # the first time
    "check": (["check", "specs/example11.yaml", "--no-store"], False),
    "montecarlo": (["check", "specs/example11.yaml", "--only", "montecarlo", "--no-store"],
                   False),
}


def imports(stderr: str) -> tuple[float, Counter[str]]:
    """Seconds spent importing (top-level imports' cumulative time) and each top-level
    package's own time, from ``-X importtime`` output."""
    total, by_package = 0, Counter[str]()
    for line in stderr.splitlines():
        if not line.startswith("import time:") or "|" not in line:
            continue
        own, cumulative, name = line[len("import time:"):].split("|", 2)
        if not own.strip().isdigit():
            continue  # the header
        if not name.startswith("  "):  # depth 0 (one space after the bar)
            total += int(cumulative)
        by_package[name.strip().split(".")[0]] += int(own)
    return total / 1e6, by_package


def run(args: Sequence[str], cache: Path) -> tuple[float, float, Counter[str]]:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get(
        "PYTHONPATH", "")]), "NLVERIFY_CACHE_DIR": str(cache)}
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # as installed: bytecode written and read
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-X", "importtime", "-c", ENTRY, *args], cwd=REPO,
                          env=env, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - start
    if not 0 <= done.returncode <= 3:
        raise SystemExit(f"{' '.join(args)} exited {done.returncode}:\n{done.stderr[-2000:]}")
    seconds, by_package = imports(done.stderr)
    return wall, seconds, by_package


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--json", dest="json_path")
    options = parser.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory(prefix="import-floor-") as folder:
        warm = Path(folder) / "warm"
        for name, (args, fresh) in COMMANDS.items():
            run(args, warm)  # kernels compiled, the spec validated
            timings = [run(args, Path(tempfile.mkdtemp(dir=folder)) if fresh else warm)
                       for _ in range(options.runs)]
            wall = statistics.median(t[0] for t in timings)
            seconds = statistics.median(t[1] for t in timings)
            packages = sum((t[2] for t in timings), Counter[str]())
            top = {p: round(v / 1e6 / options.runs, 3) for p, v in packages.most_common(8)}
            rows.append({"name": name, "command": "nlverify " + " ".join(args), "wall": wall,
                         "imports": seconds, "share": seconds / wall, "top": top,
                         "load": os.getloadavg()[0]})
            print(f"{name}: {rows[-1]['command']}: {wall:.2f} s, importing {seconds:.2f} s "
                  f"({seconds / wall:.0%}); {top}", flush=True)
    if options.json_path:
        Path(options.json_path).write_text(json.dumps(rows, indent=2) + "\n")


if __name__ == "__main__":
    main()
