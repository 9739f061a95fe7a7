"""How many compute threads each unit of a campaign may use: the cores shared out among
the units that run at once.

A unit's simulations run on the engine's threads (:data:`nlverify.sim.kernel.THREADS`,
every core by default), and numpy's OpenBLAS, OpenMP code, numba's parallel regions and
the solvers' Rust thread pool start their own pools, one thread a core each. Two pool
workers on two cores would run four compute threads (more with BLAS), so each unit would
take longer than it would alone. Units that run one at a time (serial, one worker) keep
every core; units that run side by side get the cores divided among them, at least one
each. The results do not depend on the thread count: every trajectory is integrated on
its own.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from typing import Literal

LIBRARY_THREADS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                   "NUMBA_NUM_THREADS", "RAYON_NUM_THREADS")
"""What the libraries a worker loads read once, when they load (OpenMP, numpy's OpenBLAS,
MKL, numba's parallel regions, Rust's rayon pool as Clarabel's faer solver may use it):
set before it starts."""


def cores() -> int:
    """The cores this process may run on."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def unit_threads(kind: Literal["serial", "local", "dask"], workers: int,
                 remote: bool = False) -> int | None:
    """The compute threads of each unit, or None for the engine's default (every core).

    ``remote``: Dask workers on other machines, whose cores this process does not know;
    they are meant to run one process per core (``dask worker --nthreads 1``), so one
    thread each.
    """
    if remote:
        return 1
    if kind == "serial" or workers <= 1:
        return None
    return max(1, cores() // workers)


def library_environment(threads: int) -> dict[str, str]:
    """The environment that holds BLAS, OpenMP and numba to ``threads`` threads."""
    return dict.fromkeys(LIBRARY_THREADS, str(threads))


@contextlib.contextmanager
def worker_environment(threads: int | None) -> Iterator[None]:
    """Within the block, ``os.environ`` holds the libraries of the worker processes
    started in it to ``threads`` threads (spawned workers copy the environment when they
    start); restored afterwards. None: unchanged."""
    if threads is None:
        yield
        return
    saved = {name: os.environ.get(name) for name in LIBRARY_THREADS}
    os.environ.update(library_environment(threads))
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def use_threads(threads: int | None) -> None:
    """In a worker, before a unit runs: the engine's kernels use ``threads`` threads
    (None: unchanged)."""
    if threads is None:
        return
    from nlverify.sim import kernel

    kernel.THREADS = threads


__all__ = ["LIBRARY_THREADS", "cores", "library_environment", "unit_threads", "use_threads",
           "worker_environment"]
