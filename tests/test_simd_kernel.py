"""The lane kernel (several trajectories a loop iteration, SIMD) against the specialized one.

The lane kernel runs each trajectory's arithmetic in the same order as the specialized
kernel, vectorized across trajectories, so the metrics must be equal bit for bit (NaNs
where NaNs are), whichever lanes escape and when. Independent of both kernels: the
escape times and final states of a finite-time blow-up, from scipy's solve_ivp.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from nlverify.app.bench import SAMPLING
from nlverify.model.build import build_system
from nlverify.sim import kernel, lanes, specialized
from nlverify.sim.compiled_model import SimModel, sim_model
from nlverify.sim.disturbances import DisturbanceBatch, draw
from nlverify.sim.stepping import Grid, Metrics, make_grid
from nlverify.spec.load import load_spec_file
from tests.conftest import ROOT, Cli

pytestmark = pytest.mark.usefixtures("kernel_cache")
FIELDS = ("sup_state", "sup_y", "sup_u", "sup_error", "final_error", "final_state",
          "escape_time")
# x' = c x² - x + tanh(u): from x0 large enough it escapes in finite time, below it
# settles; tanh is a call the vectorizer cannot widen without a vector library. (The
# per-trajectory parameters are the bench model's θ̂ in the slow test.)
BLOWUP = """
nlverify: 1
name: blowup
parameters: {c: 1.0}
plant:
  states: {x: 0.1}
  inputs: [u]
  outputs: {y: x}
  dynamics: {x: "c*x**2 - x + tanh(u)"}
controller: {gain: 0.5}
reference: {step: 0.2}
"""


def _runs(model: SimModel, batch: DisturbanceBatch, x0: np.ndarray, p: np.ndarray,
          grid: Grid) -> tuple[Metrics, Metrics]:
    """The chunk on the specialized kernel one trajectory at a time, then in lanes."""
    scalar = kernel.compiled_runner(model, lanes=False)
    simd = kernel.compiled_runner(model)
    assert scalar is not None and simd is not None
    assert kernel.kernel_kind(model) == "specialized"
    assert kernel.load_lanes(model) and kernel.has_lanes(model)
    assert lanes.applies(batch.full(), len(x0), False, min(kernel.THREADS, len(x0)))
    a, _ = scalar(model, batch, x0, p, grid)
    b, _ = simd(model, batch, x0, p, grid)
    return a, b


def _identical(a: Metrics, b: Metrics, what: str) -> None:
    for field in FIELDS:
        x, y = getattr(a, field), getattr(b, field)
        assert np.array_equal(x, y, equal_nan=True), (
            f"{what}: {field} differs at {np.flatnonzero(~np.isclose(x, y, equal_nan=True))}")
        assert np.array_equal(np.signbit(x), np.signbit(y)), f"{what}: {field} signs"


def _blowup(tmp_path: Path) -> SimModel:
    """The model as `nlverify simulate` builds it (c folded in): one compile for the
    tests of this module that are not slow."""
    path = tmp_path / "blowup.yaml"
    path.write_text(BLOWUP)
    return sim_model(build_system(load_spec_file(str(path))))


def test_lanes_are_bit_identical_with_mixed_escapes_and_a_partial_block(
        tmp_path: Path) -> None:
    """Eleven trajectories (two full blocks and one of three): some escape at different
    steps, some settle; each is what the specialized kernel computes, and the escape
    times are solve_ivp's (tight tolerances, an event at the threshold) to within the
    detection's step."""
    model = _blowup(tmp_path)
    n = 11
    x0 = np.linspace(0.2, 3.0, n)
    grid = make_grid(model, 3.0, 1e-3, 1, None, 1e6)
    batch = draw("constant", n, np.full(2, 0.05), seed=2)
    a, b = _runs(model, batch, x0[:, None], np.zeros((n, 0)), grid)
    _identical(a, b, "blowup")
    escaped = ~np.isnan(b.escape_time)
    assert 0 < escaped.sum() < n  # the lanes of a block diverge
    w = batch.full()["offset"]
    for k in range(n):
        # the closed loop: u = u1 + (r - (x + u2)) / 2 with r = 0.2 (the spec's gain)
        def rhs(t: float, x: np.ndarray, k: int = k) -> list[float]:
            return [x[0] ** 2 - x[0] + np.tanh(w[k, 0] + (0.2 - x[0] - w[k, 1]) / 2)]

        def beyond(t: float, x: np.ndarray) -> float:
            return abs(x[0]) - 1e6

        beyond.terminal = True  # type: ignore[attr-defined]
        truth = solve_ivp(rhs, (0.0, 3.0), [x0[k]], method="DOP853", rtol=1e-11,
                          atol=1e-12, events=beyond)
        if truth.t_events[0].size:
            assert escaped[k] and abs(b.escape_time[k] - truth.t_events[0][0]) <= 2 * grid.h
        else:
            assert not escaped[k]
            assert abs(b.final_state[k, 0] - truth.y[0, -1]) < 1e-9


def test_the_engine_takes_lanes_only_where_they_apply(tmp_path: Path) -> None:
    """Constant w, no trace, a full block per thread: lanes; otherwise the scalar loop."""
    model = _blowup(tmp_path)
    n = lanes.LANES * kernel.THREADS
    constant = draw("constant", n, np.full(2, 0.05), seed=0).full()
    assert lanes.applies(constant, n, False, kernel.THREADS)
    assert not lanes.applies(constant, n, True, kernel.THREADS)  # traces
    assert not lanes.applies(constant, n - 1, False, kernel.THREADS)  # a block short
    for family in ("noise", "piecewise", "decaying", "sinusoid"):
        varying = draw(family, n, np.full(2, 0.05), seed=0).full()
        assert not lanes.applies(varying, n, False, kernel.THREADS), family
    # a model whose lane kernel is not on disk compiles it for a large chunk only
    fresh = tmp_path / "fresh.yaml"
    fresh.write_text(BLOWUP.replace("- x +", "- 0.9173*x +"))
    other = sim_model(build_system(load_spec_file(str(fresh))))
    assert not lanes.worth_compiling(other, lanes.LANES_WORK - 1)
    assert lanes.worth_compiling(other, lanes.LANES_WORK)
    # the noise chunk runs on the specialized kernel and agrees with itself
    grid = make_grid(model, 1.0, 1e-3, 1, None, 1e6)
    runner = kernel.compiled_runner(model)
    assert runner is not None
    x0, p = np.full((n, 1), 0.3), np.zeros((n, 0))
    noise = draw("noise", n, np.full(2, 0.05), seed=0)
    a, _ = runner(model, noise, x0, p, grid)
    b, _ = kernel.compiled_runner(model, lanes=False)(model, noise, x0, p, grid)  # type: ignore[misc]
    _identical(a, b, "noise")


def test_simulate_gives_the_same_metrics_with_and_without_lanes(
        run_cli: Cli, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Through the CLI: the batch runs in lanes (the specialized kernel is loaded), and
    its JSON is that of the scalar loop."""
    model = _blowup(tmp_path)
    assert kernel.compiled_runner(model) is not None  # loaded: the engine specializes
    assert kernel.load_lanes(model)
    path = tmp_path / "blowup.yaml"
    taken: list[bool] = []
    applies = lanes.applies

    def spy(*args: object) -> bool:
        taken.append(applies(*args))  # type: ignore[arg-type]
        return taken[-1]

    monkeypatch.setattr(lanes, "applies", spy)
    args = ("simulate", str(path), "--disturbance", "constant", "-n", "12", "--horizon",
            "2", "--json")
    code, simd, err = run_cli(*args)
    assert code == 0, err
    assert any(taken)  # some chunk ran in lanes
    monkeypatch.setattr(lanes, "applies", lambda *args: False)
    code, scalar, err = run_cli(*args)
    assert code == 0, err
    assert json.loads(simd)["trajectories"] == json.loads(scalar)["trajectories"]


def _catalog(name: str, sampling: object, symbolic: tuple[str, ...], edit: tuple[str, str],
             tmp_path: Path) -> SimModel:
    """A catalog model, its spec text with ``edit`` (old, new) replaced."""
    path = tmp_path / name
    path.write_text((ROOT / "specs" / name).read_text().replace(*edit))
    spec = load_spec_file(str(path))
    return sim_model(build_system(spec, symbolic=list(symbolic)), sampling)  # type: ignore[arg-type]


@pytest.mark.slow
@pytest.mark.parametrize("case", [
    # the bench: rk4 at 400 Hz, θ̂ per trajectory
    ("appendixA-model-follower.yaml", SAMPLING, ("theta_hat",), ("", "")),
    ("appendixC-discrete-model-follower.yaml", "spec", (), ("", "")),  # a sampled map
    # the report's f = -tanh(4 s): a call in the lane loop
    ("appendixA-observer-xi.yaml", "spec", (), ('{f: "-s**2"}', '{f: "-tanh(4*s)"}')),
    ("example11.yaml", "spec", (), ("", "")),
], ids=lambda c: c[0].removesuffix(".yaml"))
def test_catalog_models_are_bit_identical_in_lanes(
        case: tuple[str, object, tuple[str, ...], tuple[str, str]], tmp_path: Path) -> None:
    """The threshold is the median sup of a first run: about half the trajectories
    escape, at different times and through the plant or the controller's states."""
    name, sampling, symbolic, edit = case
    model = _catalog(name, sampling, symbolic, edit, tmp_path)
    assert edit[1] == "" or "math.tanh(" in lanes.module_source(model)
    n = 4 * lanes.LANES + 1
    rng = np.random.default_rng(5)
    x0 = np.tile(model.x0, (n, 1)) + 0.5 * rng.standard_normal((n, model.n_states))
    p = np.tile(model.p_nominal, (n, 1)) * rng.uniform(0.5, 1.5, (n, len(model.p)))
    batch = draw("vertex", n, np.full(len(model.w), 0.05), seed=1)
    free = make_grid(model, 3.0, None, 4, None, 1e6)
    a, b = _runs(model, batch, x0, p, free)
    _identical(a, b, f"{name} below the threshold")
    threshold = float(np.median(np.max(a.sup_state, axis=1)))
    grid = make_grid(model, 3.0, None, 4, None, threshold)
    a, b = _runs(model, batch, x0, p, grid)
    _identical(a, b, f"{name} with escapes")
    assert 0 < np.sum(~np.isnan(b.escape_time)) < n
    if name == "appendixA-model-follower.yaml" and _avx2():
        # the point of the lanes: the bench model's arithmetic in 4-double vectors
        module = specialized.load_source(lanes.module_source(model))
        asm = "\n".join(module.lanes.inspect_asm().values())
        assert len(re.findall(r"vmulpd\s+%ymm", asm)) >= 50


def _avx2() -> bool:
    """Whether this is an x86-64 machine with AVX2 (the lanes' vector width)."""
    try:
        return " avx2" in Path("/proc/cpuinfo").read_text()
    except OSError:
        return False
