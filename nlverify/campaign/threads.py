"""How many compute threads each unit of a campaign may use: the cores shared out among
the units that run at once.

A unit's simulations run on the engine's threads (:data:`nlverify.sim.kernel.THREADS`,
every core by default), and numpy's OpenBLAS, OpenMP code, numba's parallel regions and
the solvers' Rust thread pool start their own pools, one thread a core each. Two pool
workers on two cores would run four compute threads (more with BLAS), so each unit would
take longer than it would alone. Units that run one at a time (serial, one worker) keep
every core; units that run side by side get the cores divided among them, at least one
each. As units finish and workers run out of units, the units still running take the
freed cores (:class:`CoreShare`: the campaign process sets the share, the workers read it
before every kernel batch). The results do not depend on the thread count: every
trajectory is integrated on its own.
"""

from __future__ import annotations

import contextlib
import mmap
import os
import struct
import tempfile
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


def running_share(workers: int, unfinished: int) -> int:
    """The engine threads of each unit when ``unfinished`` units are left on ``workers``
    workers of this machine: they all run once fewer are left than workers."""
    return max(1, cores() // max(1, min(workers, unfinished)))


class CoreShare:
    """The engine threads each running unit of a campaign may use now: eight bytes in a
    file that the campaign process writes and its workers on this machine map read-only
    and read before every kernel batch (:func:`nlverify.sim.kernel.follow_share`), so
    that a unit left running alone at the end of a campaign runs on every core."""

    _FORMAT = "<q"

    def __init__(self, path: str, view: mmap.mmap, owner: bool) -> None:
        self.path = path
        self._view = view
        self._owner = owner

    @classmethod
    def create(cls, threads: int) -> CoreShare | None:
        """A new share holding ``threads`` (the campaign process's side); None where no
        temporary file can be made (the workers then keep ``threads`` throughout)."""
        try:
            fd, path = tempfile.mkstemp(prefix="nlverify-cores-")
        except OSError:
            return None
        try:
            os.write(fd, struct.pack(cls._FORMAT, threads))
            view = mmap.mmap(fd, struct.calcsize(cls._FORMAT))
        except OSError:
            os.unlink(path)
            return None
        finally:
            os.close(fd)
        return cls(path, view, owner=True)

    @classmethod
    def open(cls, path: str) -> CoreShare:
        """The share at ``path``, read-only (a worker's side)."""
        with open(path, "rb") as fh:
            view = mmap.mmap(fh.fileno(), struct.calcsize(cls._FORMAT),
                             access=mmap.ACCESS_READ)
        return cls(path, view, owner=False)

    def set(self, threads: int) -> None:
        struct.pack_into(self._FORMAT, self._view, 0, threads)

    def read(self) -> int:
        return int(struct.unpack_from(self._FORMAT, self._view)[0])

    def close(self) -> None:
        """Unmap it; the campaign process also removes the file (workers keep their
        mapping)."""
        self._view.close()
        if self._owner:
            with contextlib.suppress(OSError):
                os.unlink(self.path)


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


_FOLLOWED: list[CoreShare] = []  # the share a worker's kernels read (one at most)


def use_threads(threads: int | None, share: str | None = None) -> None:
    """In a worker, before a unit runs: the engine's kernels use ``threads`` threads
    (None: unchanged), or follow the campaign's :class:`CoreShare` at ``share``."""
    if threads is None and share is None:
        return
    from nlverify.sim import kernel

    while _FOLLOWED:
        _FOLLOWED.pop().close()
    kernel.follow_share(None)
    if share is not None:
        with contextlib.suppress(OSError):  # unreadable: the fixed count below
            _FOLLOWED.append(CoreShare.open(share))
            kernel.follow_share(_FOLLOWED[-1].read)
            return
    if threads is not None:
        kernel.THREADS = threads


__all__ = ["LIBRARY_THREADS", "CoreShare", "cores", "library_environment", "running_share",
           "unit_threads", "use_threads", "worker_environment"]
