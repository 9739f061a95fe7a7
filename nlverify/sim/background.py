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
"""

from __future__ import annotations

import atexit
import os
import pickle
import subprocess
import sys
import tempfile
from pathlib import Path

from nlverify.model.system import System
from nlverify.sim.compiled_model import SimModel, sim_model

_RUNNING: dict[str, subprocess.Popen[bytes]] = {}
STARTED: list[str] = []  # model keys handed to a child, in order (for tests and benchmarks)


def start(system: System) -> bool:
    """Start compiling the specialized kernel of the system's simulation model in a child
    process, when that can save time; whether one was started."""
    from nlverify.sim import kernel, specialized

    model = sim_model(system)
    key = model.key()
    if key in _RUNNING or kernel.kernel_kind(model):
        return False
    try:
        # the engine's choice for its first batch, and only where it has to compile
        if not kernel.worth_specializing(model, 0) or specialized.is_cached(model):
            return False
        data = pickle.dumps(model)
    except (specialized.Unprintable, pickle.PicklingError, TypeError, AttributeError):
        return False
    with tempfile.NamedTemporaryFile(suffix=".model", delete=False) as out:
        out.write(data)
    # This Python and this package (wherever it was imported from), its output kept off
    # the terminal of the check run.
    package = str(Path(__file__).resolve().parents[2])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [package, *filter(None, [os.environ.get("PYTHONPATH")])])}
    child = subprocess.Popen([sys.executable, "-m", "nlverify.sim.background", out.name],
                             stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL, env=env)
    _RUNNING[key] = child
    STARTED.append(key)
    return True


def wait(model: SimModel) -> None:
    """Wait for the child compiling this model's kernel, if one is; the engine then loads
    the kernel from the cache (or compiles it itself, if the child failed)."""
    child = _RUNNING.pop(model.key(), None)
    if child is not None:
        child.wait()


@atexit.register
def _stop() -> None:
    for child in _RUNNING.values():
        if child.poll() is None:
            child.terminate()
            child.wait()
    _RUNNING.clear()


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


if __name__ == "__main__":
    _compile(sys.argv[1])
