"""A numeric inverse of M compiled into the generic kernel (nlverify/sim/inverse.py),
against the numpy damped Newton it transcribes (nlverify/model/newton.py).

Tolerances. The two run the same algorithm in the same order and stop on the same test
(|M(y) − z| ≤ 1e-12 (1 + |z|)); they differ only in round-off (LAPACK against the kernel's
elimination, numpy's against the math module's functions), so a solve agrees to 1e-12
relative to max(1, |y|), and a trajectory of a stable loop, whose every step solves
M(y) = C x_p, to 1e-10 relative to max(1, |value|) (round-off compounded over the steps;
measured: 2e-16).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import scipy.optimize
import sympy as sp

from nlverify.model.newton import FAILURE, NumericInverse, newton_solver
from nlverify.sim import kernel, vectorized
from nlverify.sim.compiled_model import sim_model
from nlverify.sim.disturbances import draw
from nlverify.sim.inverse import compiled_solver
from nlverify.sim.stepping import Metrics, make_grid
from tests.conftest import ROOT, Cli, system_of

SPEC = ROOT / "tests" / "audit_specs" / "model" / "m-newton-montecarlo.yaml"
FIELDS = ("sup_state", "sup_y", "sup_u", "sup_error", "final_error", "final_state",
          "escape_time")
pytestmark = pytest.mark.usefixtures("kernel_cache")
y1, y2 = sp.symbols("y1 y2", real=True)




def _compiled(M: tuple[sp.Expr, ...], y: tuple[sp.Symbol, ...], z: np.ndarray
              ) -> np.ndarray:
    solve = compiled_solver(NumericInverse(M, y, ()))
    out, Y = np.empty_like(z), np.empty(len(y))
    for k in range(z.shape[1]):
        solve(tuple(z[:, k]), Y, 0)
        out[:, k] = Y
    return out


@pytest.mark.parametrize(("M", "y", "spread"), [
    ((y1 + sp.sin(y1) / 2, y2 + y1**3), (y1, y2), 50.0),  # a 2x2 Jacobian to eliminate
    ((sp.sinh(y1),), (y1,), 1e4),  # solved by the continuation from y = 0 beyond |z| ~ 60
], ids=["triangular-sin", "sinh"])
def test_the_compiled_solve_is_the_numpy_newton(M: tuple[sp.Expr, ...],
                                                y: tuple[sp.Symbol, ...],
                                                spread: float) -> None:
    z = np.random.default_rng(5).uniform(-spread, spread, (len(y), 200))
    got = _compiled(M, y, z)
    want = newton_solver(M, y)(*z)
    assert np.isfinite(want).all()
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    residual = np.abs(np.array([[float(m.subs(dict(zip(y, got[:, k], strict=True))))
                                 for k in range(0, 200, 20)] for m in M]) - z[:, ::20])
    assert (residual <= FAILURE * (1 + np.abs(z[:, ::20]).max(axis=0))).all()


def test_a_point_without_preimage_is_nan_in_both() -> None:
    # y^2 + e^y has its minimum m at 2y + e^y = 0: every z < m has no preimage
    low = scipy.optimize.minimize_scalar(lambda v: v**2 + np.exp(v), bracket=(-1, 0),
                                         tol=1e-12).fun
    z = np.concatenate([np.linspace(-5, low - 1e-3, 40), np.linspace(low + 1e-3, 6, 40)])
    M = (y1**2 + sp.exp(y1),)
    got = _compiled(M, (y1,), z[None])[0]
    want = newton_solver(M, (y1,))(z)[0]
    assert np.isnan(got[:40]).all() and np.isnan(want[:40]).all()
    assert np.isfinite(got[40:]).all()
    np.testing.assert_allclose(got[40:], want[40:], rtol=1e-12, atol=1e-12)


def _agree(a: Metrics, b: Metrics) -> None:
    for field in FIELDS:
        x, y = getattr(a, field), getattr(b, field)
        assert np.array_equal(np.isnan(x), np.isnan(y)), field
        ok = ~np.isnan(y)
        np.testing.assert_allclose(x[ok], y[ok], rtol=1e-10,
                                   atol=1e-10, err_msg=field)


@pytest.mark.slow
def test_the_generic_kernel_runs_the_numeric_inverse_as_the_numpy_engine() -> None:
    system = system_of(SPEC)
    model = sim_model(system)
    run = kernel.compiled_runner(model)
    assert run is not None and kernel.kernel_kind(model) == "generic"
    n = 3
    grid = make_grid(model, 0.5, None, 4, None, 1e6)
    batch = draw("noise", n, system.loop.w_bound, seed=3)
    x0 = model.x0 + np.linspace(-1, 1, n)[:, None]
    p = np.tile(model.p_nominal, (n, 1))
    compiled, _ = run(model, batch, x0, p, grid)
    numpy, _ = vectorized.run_chunk(model, batch, x0, p, grid)
    assert np.isnan(compiled.escape_time).all()
    _agree(compiled, numpy)


@pytest.mark.slow
def test_a_loop_reaching_a_value_without_preimage_fails_in_both(tmp_path: Path) -> None:
    # x' = -x + u, u = -y/100, y = M^-1(x) with M = y^2 + e^y, from x(0) = 0.9: x decays
    # and the solve has no answer once x < min M = m, about t* = ln(0.9/m) (y ~ -1/3 there,
    # so u moves t* by some 1e-3); both engines stop the trajectory at the same step (a
    # coarse one: near the fold the numpy Newton takes some 0.1 s a solve).
    path = tmp_path / "fold.yaml"
    path.write_text("nlverify: 1\nname: fold\nplant:\n  class: L\n  M: {map: ['y**2 + exp(y)']}"
                    "\n  P: {tf: {num: [1], den: [1, 1]}}\n  F: ['0']\n  x0: [0.9]\n"
                    "controller: {gain: 0.01}\n")
    system = system_of(path)
    model = sim_model(system)
    run = kernel.compiled_runner(model)
    assert run is not None
    grid = make_grid(model, 0.2, 0.01, 1, None, 1e6)
    batch = draw("zero", 1, system.loop.w_bound, seed=0)
    x0, p = model.x0[None], model.p_nominal[None]
    compiled, _ = run(model, batch, x0, p, grid)
    numpy, _ = vectorized.run_chunk(model, batch, x0, p, grid)
    low = scipy.optimize.minimize_scalar(lambda v: v**2 + np.exp(v), bracket=(-1, 0),
                                         tol=1e-12).fun
    assert compiled.escape_time[0] == numpy.escape_time[0]
    assert abs(compiled.escape_time[0] - np.log(0.9 / low)) <= grid.h


@pytest.mark.slow
def test_check_runs_the_numeric_inverse_compiled(run_cli: Cli, tmp_path: Path) -> None:
    path = tmp_path / "newton.yaml"
    path.write_text(SPEC.read_text().replace(
        "checks: [montecarlo]",
        "checks:\n  montecarlo: {samples: 6, adversarial: false, horizon: 2}"))
    code, out, err = run_cli("check", str(path), "--json", "--db", str(tmp_path / "runs.db"))
    assert code == 0, err
    (result,) = json.loads(out)["checks"]
    assert result["verdict"] == "no_counterexample" and result["metrics"]["samples"] == 6
    # the model the check simulated (equal expressions, equal key) ran on the kernel
    model = sim_model(system_of(path))
    assert kernel.kernel_kind(model) == "generic"
