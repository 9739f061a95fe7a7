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
spec is even prepared: it prepares the spec itself from its file and overrides
(:func:`nlverify.pipeline.prepare`, as the check run does), builds the model of the
check that simulates and compiles its kernel, if the same tests say it pays, while the
check run prepares the spec too (its imports and model build, some 2.5 s, then run on
two cores at once). The check run hands that child its model (:func:`start`) or stops
it when no check simulates. Its output goes nowhere, it writes only the kernel cache,
and whatever becomes of it the engine compiles the kernel itself if it finds none.
"""

from __future__ import annotations

import atexit
import os
import pickle
import subprocess
import sys
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # sympy and numba (a second and more): start_early runs before them
    from nlverify.model.system import System
    from nlverify.sim.compiled_model import SimModel
    from nlverify.spec.overrides import Value

_RUNNING: dict[str, subprocess.Popen[bytes]] = {}
_EARLY: list[subprocess.Popen[bytes]] = []  # at most one: started early, no model yet
STARTED: list[str] = []  # model keys handed to a child, in order (for tests and benchmarks)
EARLY: list[str] = []  # spec files whose child was started early (for tests and benchmarks)


def start(system: System) -> bool:
    """Start compiling the specialized kernel of the system's simulation model in a child
    process, when that can save time (or hand it the child started early); whether one
    was started."""
    from nlverify.sim import specialized
    from nlverify.sim.compiled_model import sim_model

    model = sim_model(system)
    key = model.key()
    if key in _RUNNING:
        return False
    if _EARLY:  # it prepares this spec: its model is this one, and it tests what follows
        from nlverify.sim import kernel

        if kernel.kernel_kind(model):  # compiled in this process already
            stop_early()
            return False
        _RUNNING[key] = _EARLY.pop()
        STARTED.append(key)
        return True
    try:
        if not _pays(model):
            return False
        data = pickle.dumps(model)
    except (specialized.Unprintable, pickle.PicklingError, TypeError, AttributeError):
        return False
    with tempfile.NamedTemporaryFile(suffix=".model", delete=False) as out:
        out.write(data)
    _RUNNING[key] = _spawn([out.name])
    STARTED.append(key)
    return True


def _pays(model: SimModel) -> bool:
    """Whether compiling the model's kernel ahead can save time: the engine would take
    the specialized kernel for the model's first batch and has to compile it.

    Raises
    ------
    Unprintable
        When the model cannot be written as numba source.
    """
    from nlverify.sim import kernel, specialized

    return (not kernel.kernel_kind(model) and kernel.worth_specializing(model, 0)
            and not specialized.is_cached(model))


def start_early(path: str, overrides: Sequence[tuple[str, Value]] = (),
                only: str | None = None, only_options: Mapping[str, Any] | None = None
                ) -> bool:
    """On a fresh installation, start a child that prepares the spec as the check run
    will and compiles the kernel of its simulating check; whether one was started."""
    if _EARLY or _RUNNING or _compiled_anything():
        return False
    child = _spawn(["--spec"], stdin=subprocess.PIPE)
    assert child.stdin is not None
    try:
        with child.stdin:
            child.stdin.write(pickle.dumps((path, tuple(overrides), only,
                                            None if only_options is None
                                            else dict(only_options))))
    except (OSError, pickle.PicklingError, TypeError):
        child.kill()
        child.wait()
        return False
    _EARLY.append(child)
    EARLY.append(path)
    return True


def started_early() -> bool:
    """Whether a child started early waits for its model (:func:`start`)."""
    return bool(_EARLY)


def stop_early() -> None:
    """Stop the child started early (no check of the run simulates)."""
    while _EARLY:
        _end(_EARLY.pop())


def _compiled_anything() -> bool:
    """Whether the kernel cache holds a generated module of any version, read as
    :func:`nlverify.sim.specialized.cache_dir` names it (importing that module would
    import numba and sympy first: a second)."""
    if os.environ.get("NLVERIFY_CACHE_DIR"):
        folder = Path(os.environ["NLVERIFY_CACHE_DIR"])
    else:
        folder = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "nlverify"
    try:
        return any((folder / "kernels").glob("*/*.py"))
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
    file = Path(path)
    try:
        model = pickle.loads(file.read_bytes())
    finally:
        file.unlink(missing_ok=True)
    _compile_model(model)


def _compile_model(model: SimModel) -> None:
    from nlverify.sim import kernel

    if kernel.compiled_runner(model, True) is None:
        sys.exit(1)


def _prepare_and_compile(job: bytes) -> None:
    """The child started early: prepare the spec, compile the kernel of the model of its
    first simulating check where that pays (the engine's own tests)."""
    from nlverify.pipeline import prepare
    from nlverify.sim.compiled_model import sim_model

    path, overrides, only, only_options = pickle.loads(job)
    prepared = prepare(path, overrides, only, only_options)
    if any(getattr(p.check, "simulates", False) for p in prepared.plan):
        model = sim_model(prepared.system)
        if _pays(model):
            _compile_model(model)


if __name__ == "__main__":
    if sys.argv[1:] == ["--spec"]:
        _prepare_and_compile(sys.stdin.buffer.read())
    else:
        _compile(sys.argv[1])
