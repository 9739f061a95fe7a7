"""The three fixed-step engines against each other on the same grid.

The specialized and the generic numba kernels do the same arithmetic in the same order:
their metrics agree to 1e-12 relative to max(1, |value|). The numpy engine evaluates the
expressions through numpy (other groupings, x**2 as a power), so its round-off differs at
1e-16 per step, and a loop that grows amplifies that (a state at 1e4 over the horizon;
the unstable zero dynamics of example1-nmp reach 1.7e-9): against it the tolerance is 1e-8.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from nlverify.model.build import build_system
from nlverify.sim import kernel, specialized, vectorized
from nlverify.sim.compiled_model import sim_model
from nlverify.sim.disturbances import DisturbanceBatch, draw, from_cases
from nlverify.sim.stepping import Metrics, make_grid
from nlverify.spec.load import load_spec_file
from tests.conftest import ROOT, Cli, system_of

# The adaptive and Appendix C testbed designs (36 to 40 states with their frozen twin or
# identifier) are left out: numba fails to compile their specialized kernel (the engine
# falls back to the generic one), each costs a minute of compiling, and their fast engine
# is checked against solve_ivp at their own step in tests/test_adaptive.py and
# tests/test_identifier.py.
LARGE = ("appendixA-adaptive-", "appendixC-testbed")
CATALOG = sorted(p for p in (ROOT / "specs").glob("*.yaml") if not p.stem.startswith(LARGE))
# Each model compiles its own kernel (tens of seconds): the audit specs that exercise what
# the catalog does not (a Newton inverse, realizations of every LTI form, a generated
# disturbance, a sampled LTI controller), so that the matrix fits the CI budget.
AUDIT = [ROOT / "tests" / "audit_specs" / p for p in (
    "model/m-newton.yaml", "model/ss-ss.yaml", "model/zpk-zpk.yaml", "model/undo-dynamic.yaml",
    "campaign/decaying_sensor_error.yaml", "campaign/sampled_gain_sweep.yaml")]
RTOL = 1e-12
RTOL_NUMPY = 1e-8
pytestmark = pytest.mark.usefixtures("kernel_cache")
FIELDS = ("sup_state", "sup_y", "sup_u", "sup_error", "final_error", "final_state",
          "escape_time")




def _agree(a: Metrics, b: Metrics, what: str, rtol: float = RTOL) -> None:
    for field in FIELDS:
        x, y = getattr(a, field), getattr(b, field)
        assert np.array_equal(np.isnan(x), np.isnan(y)), f"{what}: {field} NaN pattern"
        ok = ~np.isnan(y)
        scale = np.maximum(1.0, np.abs(np.where(np.isfinite(y), y, 1.0)))[ok]
        with np.errstate(invalid="ignore"):  # inf - inf where both are inf
            diff = np.where(x[ok] == y[ok], 0.0, np.abs(x[ok] - y[ok]))
        assert np.all(diff <= rtol * scale), (
            f"{what}: {field} differs by {np.max(diff / scale):.3g} (relative)")


def _identical(a: Metrics, b: Metrics, what: str) -> None:
    for field in FIELDS:
        x, y = getattr(a, field), getattr(b, field)
        assert np.array_equal(x.view(np.uint64), y.view(np.uint64)), (
            f"{what}: {field} differs in its bits")


# A batch of every family's trajectories merged into the common form (from_cases): sines,
# decays and levels in one batch, the levels' jumps split with sines evaluated exactly.
MIXED = ("sinusoid", "piecewise", "decaying", "noise", "constant")


def _batch(family: str, n: int, bounds: np.ndarray, horizon: float) -> DisturbanceBatch:
    def one(name: str) -> DisturbanceBatch:
        # a hold off the step grid: jumps inside steps split them
        options = {"horizon": horizon, "hold": 0.2937} if name == "piecewise" else {}
        return draw(name, n, bounds, seed=3, **options)

    if family != "mixed":
        return one(family)
    return from_cases([one(MIXED[k % len(MIXED)]).case(k) for k in range(n)])


def _three_engines(path: Path, family: str, horizon: float = 2.0,
                   exact: bool = False) -> None:
    """``exact``: the specialized kernel's metrics equal the generic kernel's bit for bit
    (the same operations in the same order), else within RTOL."""
    spec = load_spec_file(str(path))
    system = build_system(spec)
    model = sim_model(system)
    n = 5
    grid = make_grid(model, horizon, None, 4, None, 1e6)
    batch = _batch(family, n, system.loop.w_bound, horizon)
    rng = np.random.default_rng(1)
    x0 = np.tile(model.x0, (n, 1)) + 0.05 * rng.standard_normal((n, model.n_states))
    p = np.tile(model.p_nominal, (n, 1))
    fast = kernel.compiled_runner(model)
    generic = kernel.compiled_runner(model, specialized=False)
    assert fast is not None and generic is not None
    if kernel.kernel_kind(model) == "generic":
        # a numeric inverse of M: the generic kernel calls its compiled Newton (against
        # the numpy engine in tests/test_compiled_inverse.py, whose Python Newton at every
        # step is too slow for this matrix); the specialized one cannot print it
        with pytest.raises(specialized.Unprintable):
            specialized.module_source(model)
        return
    assert kernel.kernel_kind(model) == "specialized"
    a, _ = fast(model, batch, x0, p, grid)
    b, _ = generic(model, batch, x0, p, grid)
    c, _ = vectorized.run_chunk(model, batch, x0, p, grid)
    (_identical if exact else _agree)(a, b, f"{path.name} specialized vs generic")
    _agree(a, c, f"{path.name} specialized vs numpy", RTOL_NUMPY)


# The specialized loop has two paths: w the same at every step (zero, constant, vertex)
# and w evaluated per step, whose evaluation depends on what the trajectory's w holds
# (sines or not, a decay or not, levels alone: a segment's three stages share one w);
# each family takes its own, the mixed batch all of them in one batch.
@pytest.mark.parametrize("name", ["appendixA-model-follower.yaml", "example11.yaml"])
@pytest.mark.parametrize("family", ["constant", "sinusoid", "multisine", "decaying",
                                    "piecewise", "noise", "mixed"])
def test_specialized_generic_and_numpy_agree(name: str, family: str) -> None:
    _three_engines(ROOT / "specs" / name, family, exact=True)


@pytest.mark.slow
@pytest.mark.parametrize("path", CATALOG + AUDIT, ids=lambda p: p.stem)
@pytest.mark.parametrize("family", ["constant", "noise", "piecewise"])
def test_every_catalog_and_audit_spec_agrees_on_the_three_engines(path: Path,
                                                                  family: str) -> None:
    _three_engines(path, family)


def test_generated_source_holds_no_spec_text(tmp_path: Path) -> None:
    """Names from the spec never reach the source: symbols become array elements."""
    spec = tmp_path / "names.yaml"
    spec.write_text("""
nlverify: 1
name: names
parameters: {zz_gain_q: 3.0}
plant:
  states: {zz_state_q: 0.5}
  inputs: [u]
  outputs: {y: zz_state_q}
  dynamics: {zz_state_q: "-zz_gain_q*zz_state_q + sin(u)"}
controller: {gain: 2}
""")
    model = sim_model(build_system(load_spec_file(str(spec)), symbolic=["zz_gain_q"]))
    source = specialized.module_source(model)
    assert "zz_" not in source
    assert "math.sin(" in source


def test_a_second_process_loads_the_kernel_from_the_disk_cache(kernel_cache: Path,
                                                              tmp_path: Path) -> None:
    """The generated module and numba's machine code stay in the cache directory."""
    # a model no other test compiles: one already loaded in this process (by a test of
    # another module, with another cache directory) would write nothing here
    path = tmp_path / "cached.yaml"
    path.write_text("nlverify: 1\nname: cached\nplant: {states: {x: 0}, outputs: {y: x}, "
                    "dynamics: {x: '-x - 0.5119*x**3 + u'}}\ncontroller: {gain: 1.5}\n")
    model = sim_model(system_of(path))
    assert kernel.compiled_runner(model) is not None
    (module,) = [p for p in kernel_cache.rglob("m*.py")
                 if p.read_text() == specialized.module_source(model)]
    cached = list((module.parent / "__pycache__").glob(f"{module.stem}.kernel-*.nbi"))
    assert cached, "numba wrote no cache index for the kernel"


def test_the_engine_compiles_the_specialized_kernel_only_where_it_pays(
        run_cli: Cli, kernel_cache: Path, tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A short batch of a new model runs on the generic kernel (compiling the specialized
    one would cost more than it saves); once the specialized kernel is on disk, every
    batch uses it. Both answer the same."""
    # the generic kernel compiled (on disk, or by an earlier test): its cfuncs are cheap
    monkeypatch.setattr(kernel, "generic_compiled", lambda: True)
    # a model no other test compiles, so that no kernel of it is on disk or in memory yet
    path = tmp_path / "fresh.yaml"
    path.write_text("nlverify: 1\nname: fresh\nplant: {states: {x: 0}, outputs: {y: x}, "
                    "dynamics: {x: '-x - 0.3173*x**3 + u'}}\ncontroller: {gain: 1.5}\n"
                    "reference: {step: 1.0}\n")
    model = sim_model(system_of(path))
    small = model.n_states  # any work far below the threshold
    assert small < kernel.SPECIALIZE_WORK
    assert not kernel.worth_specializing(model, small)
    assert kernel.worth_specializing(model, kernel.SPECIALIZE_WORK)
    code, before, err = run_cli("simulate", str(path), "--horizon", "1", "--json")
    assert code == 0, before + err
    assert kernel.kernel_kind(model) == "generic"  # the specialized one was not compiled
    assert kernel.compiled_runner(model) is not None
    assert kernel.worth_specializing(model, small)
    code, after, err = run_cli("simulate", str(path), "--horizon", "1", "--json")
    assert code == 0, err
    assert json.loads(after)["trajectories"] == json.loads(before)["trajectories"]


def test_the_engine_specializes_a_model_once_the_generic_kernel_ran_it_long_enough(
        run_cli: Cli, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Many small batches of one model (a check's) add up: once the generic kernel has
    spent SPECIALIZE_AFTER seconds on the model, its next batches run specialized."""
    path = tmp_path / "many.yaml"
    path.write_text("nlverify: 1\nname: many\nplant: {states: {x: 0}, outputs: {y: x}, "
                    "dynamics: {x: '-x - 0.2741*x**3 + u'}}\ncontroller: {gain: 1.5}\n"
                    "reference: {step: 1.0}\n")
    model = sim_model(system_of(path))
    monkeypatch.setattr(kernel, "SPECIALIZE_AFTER", 1e-9)  # any time spent is enough
    monkeypatch.setattr(kernel, "generic_compiled", lambda: True)
    assert not kernel.worth_specializing(model, 1)  # the generic kernel has not run it
    code, before, err = run_cli("simulate", str(path), "--horizon", "1", "--json")
    assert code == 0, before + err
    assert kernel.kernel_kind(model) == "generic"  # the first batch ran on it
    assert kernel.worth_specializing(model, 1)
    code, after, err = run_cli("simulate", str(path), "--horizon", "1", "--json")
    assert code == 0, err
    assert kernel.kernel_kind(model) == "specialized"
    assert json.loads(after)["trajectories"] == json.loads(before)["trajectories"]
