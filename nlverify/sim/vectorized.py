"""The pure-numpy fast engine: fixed-step RK4 on (N, n) arrays of trajectories.

The fallback when numba cannot compile a model's expressions, and the reference for the
compiled kernel's bookkeeping (both walk the same :class:`~nlverify.sim.stepping.Grid`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from nlverify.expr.compile import compile_vector
from nlverify.memo import ByIdentity
from nlverify.model.system import T
from nlverify.sim.compiled_model import Group, SimModel
from nlverify.sim.disturbances import LEVEL_EPS, DisturbanceBatch
from nlverify.sim.stepping import Grid, Metrics, record

GroupFunction = Callable[[float | np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
                         np.ndarray]


@dataclasses.dataclass
class Trace:
    """One trajectory in full: times, loop states, outputs and applied inputs."""

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    u: np.ndarray


def _compile(group: Group, model: SimModel) -> GroupFunction:
    raw = compile_vector(group.exprs, [T, *group.x, *group.a, *model.w, *model.p],
                         simplify=False)

    def evaluate(t: float | np.ndarray, x: np.ndarray, a: np.ndarray, w: np.ndarray,
                 p: np.ndarray) -> np.ndarray:
        n = len(x)
        tt = np.broadcast_to(np.asarray(t, dtype=float), (n,))
        return raw(tt, *x.T, *a.T, *w.T, *p.T).T.reshape(n, len(group.exprs))

    return evaluate


_CACHE: dict[str, dict[str, GroupFunction]] = {}


# found by identity first: model.key() prints every expression (sympy's str, milliseconds),
# and a check asks for one model's functions hundreds of times (a replay per escape)
@ByIdentity
def functions(model: SimModel) -> dict[str, GroupFunction]:
    """The compiled numpy functions of a model's groups (cached by structure)."""
    key = model.key()
    if key not in _CACHE:
        _CACHE[key] = {name: _compile(g, model) for name, g in model.groups().items()}
    return _CACHE[key]


class _Run:
    """State of one chunk: the trajectories alive, the metrics, optional traces."""

    def __init__(self, model: SimModel, grid: Grid, n: int, traces: bool) -> None:
        self.model, self.grid = model, grid
        self.metrics = Metrics.empty(n, model)
        self.alive = np.ones(n, dtype=bool)
        self.rows: list[tuple[float, np.ndarray, np.ndarray]] | None = [] if traces else None

    def check(self, t: float, *parts: np.ndarray) -> None:
        """Freeze trajectories whose new state is non-finite or above the threshold."""
        bad = np.zeros_like(self.alive)
        for x in parts:
            if x.shape[1]:
                with np.errstate(invalid="ignore"):
                    bad |= ~np.all(np.isfinite(x), axis=1) | (np.max(np.abs(x), axis=1)
                                                               > self.grid.threshold)
        bad &= self.alive
        self.metrics.escape_time[bad] = t
        self.alive &= ~bad

    def observe(self, step: int, x_full: np.ndarray, sig: np.ndarray) -> None:
        rows = np.flatnonzero(self.alive)
        t = step * self.grid.h
        record(self.metrics, rows, t, x_full[rows], sig[rows], self.model, self.grid)
        self.metrics.final_state[rows] = x_full[rows]
        if self.rows is not None and step % self.grid.stride == 0:
            self.rows.append((t, x_full.copy(), sig.copy()))

    def traces(self) -> list[Trace]:
        assert self.rows is not None
        t = np.array([r[0] for r in self.rows])
        x = np.stack([r[1] for r in self.rows], axis=1)
        sig = np.stack([r[2] for r in self.rows], axis=1)
        n_y, n_u = self.model.n_y, self.model.n_u
        return [Trace(t, x[k], sig[k, :, :n_y], sig[k, :, n_y:n_y + n_u])
                for k in range(len(x))]


def _rk4(f: GroupFunction, t: float | np.ndarray, h: float | np.ndarray, x: np.ndarray,
         a: np.ndarray, w0: np.ndarray, wm: np.ndarray, w1: np.ndarray, p: np.ndarray
         ) -> np.ndarray:
    """One RK4 step; t and h may be one value per trajectory, shape (N,)."""
    hh = np.asarray(h)[..., None] if np.ndim(h) else h
    k1 = f(t, x, a, w0, p)
    k2 = f(t + h / 2, x + hh / 2 * k1, a, wm, p)
    k3 = f(t + h / 2, x + hh / 2 * k2, a, wm, p)
    k4 = f(t + h, x + hh * k3, a, w1, p)
    return x + hh / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def plant_step(f: GroupFunction, disturbance: DisturbanceBatch, t: float, h: float,
               x: np.ndarray, a: np.ndarray, p: np.ndarray) -> np.ndarray:
    """One RK4 plant step over [t, t + h], piecewise-constant levels handled exactly.

    Each stage takes the level of the step's midpoint, and a step with a jump inside is
    split there: RK4 across a jump is only first-order accurate.
    """
    w = disturbance.evaluate
    if not disturbance.has_jumps:
        return _rk4(f, t, h, x, a, w(t), w(t + h / 2), w(t + h), p)
    n, end = len(x), t + h
    tol = LEVEL_EPS * np.broadcast_to(disturbance.params["hold"], (n,))
    jump = disturbance.next_jump(t)
    mid = t + h / 2
    if np.all(jump >= end - tol):  # no jump inside the step (the common case)
        return _rk4(f, t, h, x, a, w(t, mid), w(mid), w(end, mid), p)
    lo = np.full(n, float(t))
    while True:
        hi = np.where(jump < end - tol, jump, end)
        if not np.any(hi > lo):
            return x
        mids = (lo + hi) / 2
        x = _rk4(f, lo, hi - lo, x, a, w(lo, mids), w(mids), w(hi, mids), p)
        lo = hi
        jump = disturbance.next_jump(lo)


def control_step(fns: dict[str, GroupFunction], model: SimModel, t: float, xc: np.ndarray,
                 yh: np.ndarray, w: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Advance a sampled controller by one period with ŷ held (rk4, euler or map)."""
    g, ts = fns["control_rhs"], model.period
    if model.step == "map":
        return g(t, xc, yh, w, p)
    if model.step == "euler":
        return xc + ts * g(t, xc, yh, w, p)
    return _rk4(g, t, ts, xc, yh, w, w, w, p)


def run_chunk(model: SimModel, disturbance: DisturbanceBatch, x0: np.ndarray,
              p: np.ndarray, grid: Grid, traces: bool = False
              ) -> tuple[Metrics, list[Trace] | None]:
    """Simulate one chunk of trajectories; metrics streamed, traces only on request."""
    fns = functions(model)
    n = len(x0)
    run = _Run(model, grid, n, traces)
    h = grid.h
    x_full = np.array(x0, dtype=float)
    fast, ctrl = model.fast_index, model.control_index
    xs = x_full[:, fast].copy()
    xc = x_full[:, ctrl].copy()
    held = np.zeros((n, model.n_u if model.mode == "sampled" else 0))
    with np.errstate(all="ignore"):
        w_next = disturbance.evaluate(0.0)
        for k in range(grid.samples):
            t_k = k * grid.substeps * h
            if model.mode == "sampled":
                yh = fns["measure"](t_k, xs, held, w_next, p)
                held = np.where(run.alive[:, None], fns["control_out"](t_k, xc, yh, w_next, p),
                                held)
                xc_next = control_step(fns, model, t_k, xc, yh, w_next, p)
                run.check(t_k + grid.substeps * h, xc_next)
            if k == 0:
                run.observe(0, x_full, fns["signals"](0.0, xs, held, w_next, p))
            for j in range(grid.substeps):
                step = k * grid.substeps + j
                t = step * h
                w_next = disturbance.evaluate(t + h)
                new = plant_step(fns["rhs"], disturbance, t, h, xs, held, p)
                run.check(t + h, new)
                xs = np.where(run.alive[:, None], new, xs)
                if model.mode == "sampled" and j == grid.substeps - 1:
                    xc = np.where(run.alive[:, None], xc_next, xc)
                x_full[:, fast] = xs
                x_full[:, ctrl] = xc
                run.observe(step + 1, x_full, fns["signals"](t + h, xs, held, w_next, p))
    run.metrics.finish()
    return run.metrics, run.traces() if traces else None
