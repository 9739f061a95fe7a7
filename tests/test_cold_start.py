"""The cold first run: cfuncs cached on disk, the specialized kernel compiled ahead in a
child process, one thread for small batches. Every faster path gives the results of the
path it replaces (bit for bit where the arithmetic is the same, to the engines' stated
tolerances against the numpy engine)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from nlverify.sim import background, kernel, vectorized
from nlverify.sim.compiled_model import sim_model
from nlverify.sim.disturbances import draw
from nlverify.sim.stepping import make_grid
from tests.conftest import ROOT, Cli, system_of

pytestmark = pytest.mark.usefixtures("kernel_cache")
FIELDS = ("sup_state", "sup_y", "sup_u", "sup_error", "final_error", "final_state",
          "escape_time")
RTOL_NUMPY = 1e-8  # as tests/test_specialized_kernel.py: numpy's round-off differs

# x' = -x - a x^3 + tanh(u) + u1, y = x + u2: a math function in the expressions
SPEC = ("nlverify: 1\nname: cold\nplant: {{states: {{x: 0}}, outputs: {{y: x}}, "
        "dynamics: {{x: '-x - {a}*x**3 + tanh(u)'}}}}\ncontroller: {{gain: 1.5}}\n"
        "reference: {{step: 1.0}}\ndisturbances: {{u1: {{bound: 0.2}}, u2: {{bound: 0.1}}}}\n")

# In a fresh process: the model's cfuncs from the generated module, and how many of them
# numba loaded from its cache.
_CHILD = """
import json, sys
from nlverify.sim import cfunc_cache
from nlverify.sim.compiled_model import sim_model
from tests.conftest import system_of
functions = cfunc_cache.functions(sim_model(system_of(sys.argv[1])))
print(json.dumps([f.cache_hits for f in functions]))
"""


def _spec(tmp_path: Path, a: str) -> Path:
    path = tmp_path / f"cold-{a}.yaml"
    path.write_text(SPEC.format(a=a))
    return path


@pytest.mark.slow
def test_the_cfuncs_are_loaded_from_the_disk_cache_in_a_second_process(
        tmp_path: Path) -> None:
    """The first process compiles the model's five cfuncs and numba writes them to the
    cache; a second process loads all five (numba's own counter of cache hits). The
    generic kernel on the cfuncs from the cache gives, bit for bit, the metrics of the
    cfuncs compiled in memory (the same lambdified code, the same options)."""
    path = _spec(tmp_path, "0.3917")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    hits = [json.loads(subprocess.run([sys.executable, "-c", _CHILD, str(path)], env=env,
                                      cwd=ROOT, capture_output=True, text=True,
                                      check=True).stdout) for _ in range(2)]
    assert hits == [[0] * 5, [1] * 5]  # compiled, then every one loaded from the cache
    model = sim_model(system_of(path))
    from_disk = kernel._compile(model, False)
    assert [f.cache_hits for f in from_disk.functions] == [1] * 5
    in_memory = kernel._Compiled(
        tuple(kernel._cfunc(g, model) for g in (model.rhs, model.signals, model.measure,
                                                 model.control_rhs, model.control_out)),
        None, from_disk.layout, from_disk.fast_index, from_disk.ctrl_index)
    grid = make_grid(model, 2.0, None, 4, None, 1e6)
    d = draw("noise", 4, np.full(len(model.w), 0.2), seed=3)
    x0, p = np.tile(model.x0, (4, 1)), np.tile(model.p_nominal, (4, 1))
    a, _ = kernel._call(from_disk, model, d, x0, p, grid, False)
    b, _ = kernel._call(in_memory, model, d, x0, p, grid, False)
    for field in FIELDS:
        assert np.array_equal(getattr(a, field), getattr(b, field), equal_nan=True), field


def test_a_fresh_installation_goes_straight_to_the_specialized_kernel(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """With the generic kernel compiled, a short batch of a new model stays on it (the
    ski-rental rule); with nothing compiled, compiling the generic kernel would cost
    more than the model's specialized one, which is chosen, up to GENERIC_COMPILE
    seconds of such compiles in the process."""
    model = sim_model(system_of(_spec(tmp_path, "0.2213")))
    monkeypatch.setattr(kernel, "generic_compiled", lambda: True)
    assert not kernel.worth_specializing(model, 1)
    monkeypatch.setattr(kernel, "generic_compiled", lambda: False)
    monkeypatch.setattr(kernel, "COMPILE_SECONDS", {})
    assert kernel.worth_specializing(model, 1)
    # once this process has compiled specialized kernels for as long as the generic
    # kernel takes, a new model gets the generic one (compiled once for all models)
    monkeypatch.setattr(kernel, "COMPILE_SECONDS", {"earlier": kernel.GENERIC_COMPILE})
    assert not kernel.worth_specializing(model, 1)


def test_a_small_batch_runs_on_one_thread(monkeypatch: pytest.MonkeyPatch) -> None:
    """Below MIN_THREAD_WORK plant steps a thread, the kernel runs the whole batch on the
    calling thread; above, the batch is shared out in blocks covering every trajectory."""
    monkeypatch.setattr(kernel, "THREADS", 2)
    calls: list[tuple[int, int]] = []

    def fake(lo: int, hi: int) -> None:
        calls.append((lo, hi))

    kernel._threads(fake, (), (), 29, work=kernel.MIN_THREAD_WORK - 1)
    assert calls == [(0, 29)]
    calls.clear()
    kernel._threads(fake, (), (), 29, work=2 * kernel.MIN_THREAD_WORK)
    assert len(calls) > 1
    assert sorted(k for lo, hi in calls for k in range(lo, hi)) == list(range(29))


@pytest.mark.slow
def test_the_kernel_compiled_ahead_in_a_child_gives_the_same_results(
        run_cli: Cli, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A check run whose montecarlo check comes after another, on an installation where
    nothing is compiled: a child process compiles the model's specialized kernel while
    the structure check runs, the engine loads it from the cache, and the verdicts and
    stored metrics are those of the same check run again (the kernel now on disk, no
    child) and, to the numpy engine's tolerance, of the numpy engine."""
    path = tmp_path / "ahead.yaml"
    path.write_text(SPEC.format(a="0.1771") + "checks:\n  structure: {}\n  montecarlo: "
                    "{samples: 6, horizon: 2.0}\n")
    model = sim_model(system_of(path))
    monkeypatch.setattr(kernel, "generic_compiled", lambda: False)
    monkeypatch.setattr(kernel, "COMPILE_SECONDS", {})
    # the child started once the model is built (a first run ever starts it earlier:
    # test_a_first_run_compiles_the_kernel_in_a_child_started_before_the_spec_is_prepared)
    monkeypatch.setattr(background, "start_early", lambda: False)
    before = len(background.STARTED)
    code, cold, err = run_cli("check", str(path), "--no-store", "--json")
    assert code in (0, 1), err
    assert background.STARTED[before:] == [model.key()]  # compiled ahead, in a child
    assert kernel.kernel_kind(model) == "specialized"
    code, warm, err = run_cli("check", str(path), "--no-store", "--json")
    assert code in (0, 1), err
    assert len(background.STARTED) == before + 1  # on disk now: no second child
    montecarlo = [next(c for c in json.loads(out)["checks"] if c["check"] == "montecarlo")
                  for out in (cold, warm)]
    assert montecarlo[0]["verdict"] == montecarlo[1]["verdict"]
    assert montecarlo[0]["metrics"] == montecarlo[1]["metrics"]
    # the kernel against the numpy engine on the grid the check used
    system = system_of(path)
    grid = make_grid(model, 2.0, None, 10, None, 1e6)
    d = draw("noise", 3, np.full(len(model.w), 0.2), seed=5)
    x0, p = np.tile(model.x0, (3, 1)), np.tile(model.p_nominal, (3, 1))
    runner = kernel.compiled_runner(model, True)
    assert runner is not None and system is not None
    fast, _ = runner(model, d, x0, p, grid)
    slow, _ = vectorized.run_chunk(model, d, x0, p, grid)
    for field in FIELDS:
        np.testing.assert_allclose(getattr(fast, field), getattr(slow, field),
                                   rtol=RTOL_NUMPY, atol=RTOL_NUMPY, err_msg=field)


# A first run ever in a fresh process (empty kernel and numba caches): `nlverify check`,
# then what the process knows of its kernel. With "failing", the child started early
# reads the model's path, removes the file and exits 1 without compiling anything.
_FIRST_RUN = """
import contextlib, io, json, subprocess, sys
from nlverify.cli import main
from nlverify.sim import background, kernel
from nlverify.sim.compiled_model import sim_model
from tests.conftest import system_of

def failing(args, stdin=subprocess.DEVNULL):
    return subprocess.Popen([sys.executable, "-c", "import os, sys; "
                             "os.unlink(sys.stdin.readline().strip()); sys.exit(1)"],
                            stdin=stdin, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

if sys.argv[2] == "failing":
    background._spawn = failing
out = io.StringIO()
with contextlib.redirect_stdout(out):
    try:
        main(["check", sys.argv[1], "--no-store", "--json"])
    except SystemExit as exc:
        code = exc.code
model = sim_model(system_of(sys.argv[1]))
stats = kernel._KERNELS[(model.key(), True)].specialized.stats
# where this process compiled the kernel: does the early child's warm-up of kernel.py's
# helpers compile any types the generated loop did not (it should compile none)?
helpers = (kernel._level, kernel._disturbance, kernel._sines, kernel._rotate)
typed = [len(f.signatures) for f in helpers]
background._compile_helpers()
print(json.dumps({"code": code, "early": len(background.EARLY),
                  "helper_types": typed, "more": [len(f.signatures) for f in helpers],
                  "handed": background.STARTED == [model.key()],
                  "kind": kernel.kernel_kind(model), "hits": sum(stats.cache_hits.values()),
                  "misses": sum(stats.cache_misses.values()),
                  "checks": json.loads(out.getvalue())["checks"]}))
"""


def _first_run(tmp_path: Path, spec: Path, child: str) -> dict[str, object]:
    cache = tmp_path / child
    env = {**os.environ, "PYTHONPATH": str(ROOT), "NLVERIFY_CACHE_DIR": str(cache / "nl"),
           "NUMBA_CACHE_DIR": str(cache / "numba")}
    done = subprocess.run([sys.executable, "-c", _FIRST_RUN, str(spec), child], env=env,
                          cwd=ROOT, capture_output=True, text=True, check=True)
    out: dict[str, object] = json.loads(done.stdout)
    return out


@pytest.mark.slow
def test_a_first_run_compiles_the_kernel_in_a_child_started_before_the_spec_is_prepared(
        tmp_path: Path) -> None:
    """On a fresh installation (empty kernel and numba caches, fresh processes) the check
    run starts a child before preparing the spec; handed the model once it is built, the
    child compiles the montecarlo model's specialized kernel into the cache, and the
    engine loads that kernel (numba's counters: a cache hit, no compile). A child that
    fails leaves the run to compile the kernel itself (a miss, no hit), and both runs
    give the same verdicts and metrics, bit for bit (the same generated source and
    options). Where the run compiled the kernel itself, the child's early compile of
    kernel.py's helpers adds no signature to the one each got from the generated loop."""
    spec = tmp_path / "first.yaml"
    spec.write_text(SPEC.format(a="0.1313") + "checks:\n  structure: {}\n  montecarlo: "
                    "{samples: 6, horizon: 2.0}\n")
    early = _first_run(tmp_path, spec, "working")
    alone = _first_run(tmp_path, spec, "failing")
    for run in (early, alone):
        assert run["code"] in (0, 1) and run["early"] == 1 and run["handed"]
        assert run["kind"] == "specialized"
    assert (early["hits"], early["misses"]) == (1, 0)  # loaded: the child compiled it
    assert (alone["hits"], alone["misses"]) == (0, 1)  # compiled by the run itself
    # the child's early compile of kernel.py's helpers is of the loop's own types
    assert alone["helper_types"] == alone["more"] == [1, 1, 1, 1]
    assert early["checks"] == alone["checks"]


def test_the_fresh_installation_test_reads_the_kernel_cache_of_specialized(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The check run's test for a first run ever (no generated module in the kernel
    cache, read without importing numba) looks where the kernels are written, with
    NLVERIFY_CACHE_DIR, with XDG_CACHE_HOME and with neither."""
    from nlverify.sim import specialized

    for env in ({"NLVERIFY_CACHE_DIR": str(tmp_path / "a")},
                {"NLVERIFY_CACHE_DIR": "", "XDG_CACHE_HOME": str(tmp_path / "b")},
                {"NLVERIFY_CACHE_DIR": "", "XDG_CACHE_HOME": "", "HOME": str(tmp_path / "c")}):
        for name, value in env.items():
            monkeypatch.setenv(name, value)
        assert not background._compiled_anything()
        module = specialized.cache_dir() / "kernels" / "version" / "m0.py"
        module.parent.mkdir(parents=True)
        module.write_text("")
        assert background._compiled_anything()


def _sleeping_children(monkeypatch: pytest.MonkeyPatch, tmp_path: Path
                       ) -> list[subprocess.Popen[bytes]]:
    """Stand-ins for the compiling child (each would sleep for a minute), on a fresh
    installation's empty kernel cache: the list of those started."""
    children: list[subprocess.Popen[bytes]] = []

    def sleeping(argv: list[str], stdin: int = subprocess.DEVNULL) -> subprocess.Popen[bytes]:
        children.append(subprocess.Popen(
            [sys.executable, "-c", "import sys, time; sys.stdin.read(); time.sleep(60)"],
            stdin=stdin))
        return children[-1]

    monkeypatch.setattr(background, "_spawn", sleeping)
    monkeypatch.setenv("NLVERIFY_CACHE_DIR", str(tmp_path / "fresh"))
    return children


@pytest.mark.parametrize(("checks", "args"), [("structure", ("--no-store",)),
                                              ("montecarlo", ("--db", "/proc/no/runs.db"))])
def test_a_child_started_early_is_stopped_when_the_run_does_not_simulate(
        run_cli: Cli, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, checks: str,
        args: tuple[str, ...]) -> None:
    """On a fresh installation a run whose checks simulate nothing (the spec asks for the
    structure check only), or that stops before its checks (a --db that cannot be
    written), stops the child started early and leaves no child behind."""
    path = _spec(tmp_path, "0.3301")
    path.write_text(path.read_text() + f"checks:\n  {checks}: {{}}\n")
    children = _sleeping_children(monkeypatch, tmp_path)
    code, _, err = run_cli("check", str(path), *args)
    assert len(children) == 1 and children[0].poll() is not None  # stopped, reaped
    assert not background.started_early() and not background._RUNNING
    assert code in (0, 1) if checks == "structure" else code >= 2, err


@pytest.mark.parametrize("command", [("check", "--only", "structure"), ("certify",)])
def test_one_check_that_does_not_simulate_starts_no_child(
        run_cli: Cli, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        command: tuple[str, ...]) -> None:
    """A command that runs one check which never simulates (--only structure, certify:
    the lyapunov check) costs no compiling child even on a fresh installation."""
    path = _spec(tmp_path, "0.3301")
    path.write_text(path.read_text() + "checks:\n  structure: {}\n  montecarlo: {}\n")
    children = _sleeping_children(monkeypatch, tmp_path)
    code, _, err = run_cli(*command, str(path), "--no-store")
    assert not children and code in (0, 1), err
