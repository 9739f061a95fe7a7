"""Compiling a model's specialized kernel in a second process while other checks run.

On a fresh installation nothing is compiled: the first simulation of a model pays for
its specialized kernel (4-6 s of CPU, more on the first model of all). A check run whose
simulating checks come after others (the structure, incremental and Lyapunov checks of
``nlverify check``) starts that compile in a child process as soon as the model is built
(:func:`start`); the child compiles exactly what the engine would (the model is handed
over pickled, and :func:`nlverify.sim.kernel.compiled_runner` runs there), numba writes
its machine code to the kernel cache, and the engine, when it first needs the kernel,
waits for the child (:func:`wait`) and loads the kernel from the cache. The results are
those of a kernel compiled in the process itself: the same source, options and cache.

Started only when it can save time: the engine would take the specialized kernel for
the model's first batch (:func:`nlverify.sim.kernel.worth_specializing`: on a fresh
installation, where the generic kernel is not compiled), the kernel is not on disk, and
the model can be printed. A child still compiling when the process ends is stopped.

On the very first run (:func:`start_early`: the kernel cache holds no generated module
yet, which is read without importing numba or sympy) the child is started before the
spec is even prepared: while the check run prepares the spec and runs its first checks,
it imports the engine and compiles what every model's specialized kernel calls (the
disturbance helpers of :mod:`nlverify.sim.kernel`, which numba then caches once for the
installation, 1-3 s of CPU), then waits on its stdin for the model. The check run hands
it the model when it is built (:func:`start`, with the tests above) or stops it when no
check simulates or the model's kernel need not be compiled. Its output goes nowhere, it
writes only numba's cache, and whatever becomes of it the engine compiles the kernel
itself if it finds none.
"""

from __future__ import annotations

import atexit
import os
import pickle
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

from nlverify.sim.cache_location import cache_dir

if TYPE_CHECKING:  # sympy and numba (a second and more): start_early runs before them
    from nlverify.model.system import System
    from nlverify.sim.compiled_model import SimModel

_RUNNING: dict[str, subprocess.Popen[bytes]] = {}
_EARLY: list[subprocess.Popen[bytes]] = []  # at most one: started early, no model yet
STARTED: list[str] = []  # model keys handed to a child, in order (for tests and benchmarks)
EARLY: list[int] = []  # process ids of the children started early (for tests and benchmarks)


def start(system: System) -> bool:
    """Start compiling the specialized kernel of the system's simulation model in a child
    process (the one started early, if one waits), when that can save time; whether one
    was started."""
    from nlverify.sim import kernel, specialized
    from nlverify.sim.compiled_model import sim_model

    model = sim_model(system)
    key = model.key()
    if key in _RUNNING or kernel.kernel_kind(model):
        stop_early()
        return False
    try:
        # the engine's choice for its first batch, and only where it has to compile
        if not kernel.worth_specializing(model, 0) or specialized.is_cached(model):
            stop_early()
            return False
        data = pickle.dumps(model)
    except (specialized.Unprintable, pickle.PicklingError, TypeError, AttributeError):
        stop_early()
        return False
    with tempfile.NamedTemporaryFile(suffix=".model", delete=False) as out:
        out.write(data)
    _RUNNING[key] = _hand(out.name)
    STARTED.append(key)
    return True


def _hand(path: str) -> subprocess.Popen[bytes]:
    """The child that compiles the model pickled at ``path``: the one started early, told
    the path on its stdin, else a new one."""
    while _EARLY:
        child = _EARLY.pop()
        assert child.stdin is not None
        try:
            with child.stdin:
                child.stdin.write(path.encode() + b"\n")
            return child
        except OSError:  # it has ended: start another
            child.wait()
    return _spawn([path])


def start_early() -> bool:
    """On a fresh installation, start the compiling child now, before the spec is
    prepared (it waits for its model: :func:`start`); whether one was started."""
    if _EARLY or _RUNNING or _compiled_anything():
        return False
    child = _spawn(["--early"], stdin=subprocess.PIPE)
    _EARLY.append(child)
    EARLY.append(child.pid)
    return True


def started_early() -> bool:
    """Whether a child started early waits for its model (:func:`start`)."""
    return bool(_EARLY)


def stop_early() -> None:
    """Stop the child started early (no check of the run simulates, or its kernel need
    not be compiled)."""
    while _EARLY:
        _end(_EARLY.pop())


def _compiled_anything() -> bool:
    """Whether the kernel cache holds a generated module of any version (a directory
    listing: importing the kernel modules would import numba and sympy first)."""
    try:
        return any((cache_dir() / "kernels").glob("*/*.py"))
    except OSError:
        return True


def _spawn(args: list[str], stdin: int = subprocess.DEVNULL) -> subprocess.Popen[bytes]:
    """This Python and this package (wherever it was imported from) running the child,
    its output kept off the terminal of the check run."""
    package = str(Path(__file__).resolve().parents[2])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [package, *filter(None, [os.environ.get("PYTHONPATH")])])}
    return subprocess.Popen([sys.executable, "-m", "nlverify.sim.background", *args],
                            stdin=stdin, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, env=env)


def wait(model: SimModel) -> None:
    """Wait for the child compiling this model's kernel, if one is; the engine then loads
    the kernel from the cache (or compiles it itself, if the child failed)."""
    child = _RUNNING.pop(model.key(), None)
    if child is not None:
        child.wait()


def _end(child: subprocess.Popen[bytes]) -> None:
    if child.stdin is not None:
        child.stdin.close()
    if child.poll() is None:
        child.terminate()
    child.wait()


@atexit.register
def _stop() -> None:
    for child in [*_RUNNING.values(), *_EARLY]:
        _end(child)
    _RUNNING.clear()
    _EARLY.clear()


def _compile(path: str) -> None:
    """The child: unpickle the model, compile its kernel as the engine does."""
    from nlverify.sim import kernel

    file = Path(path)
    try:
        model = pickle.loads(file.read_bytes())
    finally:
        file.unlink(missing_ok=True)
    if kernel.compiled_runner(model, True) is None:
        sys.exit(1)


def _compile_helpers() -> None:
    """What every generated kernel calls from :mod:`nlverify.sim.kernel` (the disturbance
    helpers), compiled for the argument types the generated loop passes (the engine's
    disturbance arrays, float64 scratch arrays): numba caches them for the installation,
    and the model's kernel, compiled next, loads them from that cache."""
    import numpy as np

    from nlverify.sim import kernel
    from nlverify.sim.disturbances import draw

    d = draw("noise", 1, np.ones(1), seed=0).full()
    scratch = [np.zeros((d["amplitude"].shape[1], 1)) for _ in range(4)]
    kernel._level(0, 0.0, d["levels"], d["hold"])
    kernel._disturbance(0, 0.0, 0.0, d["offset"], d["decay"], d["rate"], d["amplitude"],
                        d["frequency"], d["phase"], d["levels"], d["hold"], np.zeros(1))
    kernel._sines(0, 0.0, d["frequency"], d["phase"], scratch[0], scratch[1])
    kernel._rotate(*scratch)


def _early() -> None:
    """The child started early: the helpers, then the model whose path the check run
    writes on stdin (nothing: it ends)."""
    _compile_helpers()
    path = sys.stdin.readline().strip()
    if path:
        _compile(path)


if __name__ == "__main__":
    if sys.argv[1:] == ["--early"]:
        _early()
    else:
        _compile(sys.argv[1])
