"""The reference engine: scipy ``solve_ivp`` (adaptive), one trajectory at a time.

Continuous loops are integrated in one call; sampled loops are restarted at every sample
instant with the controller output held (the controller itself is advanced exactly as in
the fast engine: that is the algorithm being simulated, not an approximation of it).
A terminal event stops the integration where max |x_i| reaches the divergence threshold.
The right-hand side answers NaN for a trial state far beyond it (non-finite, or ten
times the threshold), so that the solver rejects that trial step and shrinks the step
(a wild trial stage of a too-long step is not an escape: only accepted states are); where
the model itself is undefined (1/0, log 0, overflow) and the solver gives up there, the
trajectory is non-finite, as the fixed-step engines report it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.integrate

from nlverify.errors import SolverError, UsageError
from nlverify.sim import vectorized
from nlverify.sim.compiled_model import SimModel
from nlverify.sim.disturbances import LEVEL_EPS, DisturbanceBatch
from nlverify.sim.scalar import scalar_functions
from nlverify.sim.stepping import Grid, Metrics
from nlverify.sim.vectorized import Trace

METHODS = ("RK45", "DOP853", "RK23", "Radau", "BDF", "LSODA")


class _Stalled(Exception):
    """Raised by the right-hand side when the evaluation budget is spent."""


def _path_metrics(m: Metrics, k: int, model: SimModel, grid: Grid, t: np.ndarray,
                  x: np.ndarray, sig: np.ndarray) -> None:
    """Reduce one trajectory's path (rows = instants) into row k of the metrics."""
    if len(t) == 0:
        return
    n_y, n_u = model.n_y, model.n_u
    m.sup_state[k] = np.max(np.abs(x), axis=0)
    m.sup_y[k] = np.max(np.abs(sig[:, :n_y]), axis=0)
    m.sup_u[k] = np.max(np.abs(sig[:, n_y:n_y + n_u]), axis=0)
    error = sig[:, -1] - sig[:, 0]
    late = t >= grid.transient - 1e-12
    m.sup_error[k] = np.max(np.abs(error[late])) if late.any() else 0.0
    m.final_error[k] = error[-1]
    m.final_state[k] = x[-1]


class _Trajectory:
    """One trajectory's integration with the reference solver."""

    def __init__(self, model: SimModel, disturbance: DisturbanceBatch, p: np.ndarray,
                 grid: Grid, rtol: float, atol: float, method: str,
                 max_evaluations: int) -> None:
        self.model, self.grid, self.p = model, grid, p
        self.budget = max_evaluations
        self.undefined_at: float | None = None  # where the right-hand side was not finite
        self.w = disturbance
        self.options: dict[str, Any] = {"rtol": rtol, "atol": atol, "method": method}
        self.f = scalar_functions(model)["rhs"]
        limit = grid.threshold

        def crossing(t: float, x: np.ndarray, *args: Any) -> float:
            return float(limit - np.max(np.abs(x))) if len(x) else 1.0

        crossing.terminal = True  # type: ignore[attr-defined]
        self.event = crossing

    def rhs(self, held: np.ndarray, level_at: float
            ) -> Callable[[float, np.ndarray], np.ndarray]:
        """The guarded right-hand side on a segment whose levels are those at level_at."""
        f, p, w, limit = self.f, self.p, self.w, 10 * self.grid.threshold
        # Without sines or decays the signal is constant on a segment (segments end at
        # the jumps): evaluated once, not at every one of the solver's stages.
        params = w.params
        fixed = None if "amplitude" in params or np.any(params.get("decay", 0.0)) else \
            w.evaluate(level_at, level_at)[0]

        def guarded(t: float, x: np.ndarray) -> np.ndarray:
            self.budget -= 1
            if self.budget < 0:
                raise _Stalled
            # One reduction tests both: NaN fails the comparison.
            if len(x) and not np.max(np.abs(x)) <= limit:
                return np.full(len(x), np.nan)
            try:
                value = np.array(f(t, x, held, w.evaluate(t, level_at)[0] if fixed is None
                                   else fixed, p), dtype=float)
            except (ArithmeticError, ValueError):
                # 1/0, log(0), exp overflow in the math module: inf / nan in numpy.
                value = np.full(len(x), np.nan)
            if not np.all(np.isfinite(value)):
                self.undefined_at = t
            return value

        return guarded

    def solve(self, t0: float, t1: float, x: np.ndarray, held: np.ndarray,
              t_eval: np.ndarray) -> tuple[np.ndarray, np.ndarray, float | None]:
        """States at t_eval up to an escape, and the escape time (None if none).

        The interval is cut at the jumps of piecewise-constant disturbances: an adaptive
        solver stepping across a jump loses accuracy (or gives up), and each piece uses
        the level it lies in (the signal's value at the piece's end is the next level).
        """
        ts, xs = [t_eval[:0]], [np.zeros((0, len(x)))]
        lo = t0
        tol = LEVEL_EPS * float(self.w.params["hold"][0]) if self.w.has_jumps else 0.0
        while True:
            jump = float(self.w.next_jump(lo)[0])
            hi = jump if jump < t1 - tol else t1
            wanted = t_eval[((t_eval > lo) | (lo == t0)) & ((t_eval <= hi) | (hi == t1))]
            at = np.union1d(wanted, [hi])
            t, path, escape = self._segment(lo, hi, x, held, at)
            keep = np.isin(t, wanted)
            ts.append(t[keep])
            xs.append(path[keep])
            if escape is not None or hi == t1:
                return np.concatenate(ts), np.concatenate(xs), escape
            x, lo = path[-1], hi

    def _segment(self, t0: float, t1: float, x: np.ndarray, held: np.ndarray,
                 t_eval: np.ndarray) -> tuple[np.ndarray, np.ndarray, float | None]:
        """One solve_ivp call on [t0, t1] (no jump inside): the states at the instants
        t_eval up to an escape, and the escape time (None if none).

        The solver's dense output between its step ends is not error-controlled (on a
        loop with a fast mode, at steps its stability limits, it was 1500 times worse
        than the step ends). Each step's interpolant is checked by its defect at the
        step's midpoint, |p'(t_m) - f(t_m, p(t_m))| times the step, against the
        tolerance; the instants inside a step that fails are integrated to, one solve
        per instant, so that their values are the solver's own step ends.
        """
        self.undefined_at = None
        rhs = self.rhs(held, (t0 + t1) / 2)
        with np.errstate(all="ignore"):
            if not np.all(np.isfinite(rhs(t0, x))):
                # Not finite where it starts: no step can be taken (solve_ivp would
                # retry until the budget is spent).
                return t_eval[:0], np.zeros((0, len(x))), t0
            sol = scipy.integrate.solve_ivp(rhs, (t0, t1), x, dense_output=True,
                                            events=self.event, **self.options)
            escape: float | None = None
            if sol.status == 1 and len(sol.t_events[0]):
                escape = float(sol.t_events[0][0])
            elif sol.status < 0 and self.undefined_at is not None:
                # The solver gave up where the model is not finite: a non-finite
                # trajectory.
                escape = float(self.undefined_at)
            elif sol.status < 0:
                # Not an escape (the event catches those): say so, do not guess.
                raise SolverError(
                    f"reference engine: solve_ivp ({self.options['method']}) gave up at "
                    f"t = {sol.t[-1] if len(sol.t) else t0:.6g} with max |x| "
                    f"{np.max(np.abs(sol.y[:, -1])) if sol.y.size else 0:.3g}: {sol.message}")
            end = float(sol.t[-1])
            instants = t_eval[t_eval <= end]
            return instants, self._at(rhs, sol, instants), escape

    def _at(self, rhs: Callable[[float, np.ndarray], np.ndarray], sol: Any,
            instants: np.ndarray, refine: bool = True) -> np.ndarray:
        """The states at the instants: the step ends where they are ones, the checked
        interpolant inside a step; a step whose check fails is integrated again with
        steps no longer than the instants' spacing (checked the same way), and where
        that fails too, to each instant, so that its value is a step end."""
        n = sol.y.shape[0]
        out = np.empty((len(instants), n))
        ends = sol.t
        if len(ends) < 2:
            out[:] = sol.y[:, -1]
            return out
        step = np.clip(np.searchsorted(ends, instants, side="left") - 1, 0, len(ends) - 2)
        rtol, atol = self.options["rtol"], self.options["atol"]
        for i in np.unique(step):
            rows = np.flatnonzero(step == i)
            a, b = float(ends[i]), float(ends[i + 1])
            at_end = np.isclose(instants[rows], b, rtol=0.0, atol=1e-13 * max(1.0, abs(b)))
            out[rows[at_end]] = sol.y[:, i + 1]
            inner = rows[~at_end]
            if not inner.size:
                continue
            if self._trusted(rhs, sol.sol, a, b, rtol, atol):
                out[inner] = sol.sol(instants[inner]).T
            elif refine:
                spacing = float(np.min(np.diff(instants[inner]))) if inner.size > 1 else b - a
                again = scipy.integrate.solve_ivp(rhs, (a, b), sol.y[:, i], dense_output=True,
                                                  max_step=spacing, **self.options)
                out[inner] = (self._at(rhs, again, instants[inner], refine=False)
                              if again.status == 0 else np.nan)
            else:
                y, t = sol.y[:, i], a
                for row in inner:  # one solve per instant: each value is a step end
                    part = scipy.integrate.solve_ivp(rhs, (t, float(instants[row])), y,
                                                     **self.options)
                    if part.status < 0:
                        out[row:] = np.nan
                        break
                    y, t = part.y[:, -1], float(instants[row])
                    out[row] = y
        return out

    @staticmethod
    def _trusted(rhs: Callable[[float, np.ndarray], np.ndarray], dense: Any, a: float,
                 b: float, rtol: float, atol: float) -> bool:
        """Whether the interpolant on [a, b] meets the tolerance by its midpoint defect."""
        h = b - a
        m, eps = (a + b) / 2, 1e-4 * h
        p = dense(m)
        slope = (dense(m + eps) - dense(m - eps)) / (2 * eps)
        defect = h * np.abs(slope - rhs(m, p))
        return bool(np.all(defect <= atol + rtol * np.abs(p)))


def _run_continuous(tr: _Trajectory, x0: np.ndarray, times: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, float | None]:
    return tr.solve(0.0, float(times[-1]), x0, np.zeros(0), times)


def _run_sampled(tr: _Trajectory, x0: np.ndarray, times: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float | None]:
    model, grid, p = tr.model, tr.grid, tr.p
    fns = vectorized.functions(model)
    fast, ctrl = model.fast_index, model.control_index
    xs, xc = x0[fast].copy(), x0[ctrl].copy()
    held = np.zeros(model.n_u)
    rows_t, rows_x, rows_held = [], [], []
    full = x0.copy()
    for k in range(grid.samples):
        lo = k * grid.substeps
        t_k = float(times[lo])
        w_k = tr.w.evaluate(t_k)
        yh = fns["measure"](t_k, xs[None], held[None], w_k, p[None])
        held = fns["control_out"](t_k, xc[None], yh, w_k, p[None])[0]
        xc_next = vectorized.control_step(fns, model, t_k, xc[None], yh, w_k, p[None])[0]
        if k == 0:
            rows_t.append(times[:1])
            rows_x.append(x0[None])
            rows_held.append(held[None])
        if len(xc_next) and (not np.all(np.isfinite(xc_next))
                             or np.max(np.abs(xc_next)) > grid.threshold):
            return (np.concatenate(rows_t), np.concatenate(rows_x),
                    np.concatenate(rows_held), float(times[lo + grid.substeps]))
        t_eval = times[lo + 1:lo + grid.substeps + 1]
        t, xs_path, escape = tr.solve(t_k, float(t_eval[-1]), xs, held, t_eval)
        block = np.tile(full, (len(t), 1))
        block[:, fast] = xs_path
        block[:, ctrl] = xc
        if escape is None:
            block[-1, ctrl] = xc_next
        rows_t.append(t)
        rows_x.append(block)
        rows_held.append(np.tile(held, (len(t), 1)))
        if escape is not None:
            return (np.concatenate(rows_t), np.concatenate(rows_x),
                    np.concatenate(rows_held), escape)
        xs, xc = xs_path[-1], xc_next
        full = block[-1]
    return np.concatenate(rows_t), np.concatenate(rows_x), np.concatenate(rows_held), None


def runner(rtol: float = 1e-9, atol: float = 1e-12, method: str = "DOP853",
           max_evaluations: int = 5_000_000
           ) -> Callable[..., tuple[Metrics, list[Trace] | None]]:
    """A chunk runner (the engine interface) that integrates with solve_ivp.

    Raises
    ------
    SolverError
        When one trajectory needs more than ``max_evaluations`` right-hand-side
        evaluations (adaptive steps collapse on a discontinuous right-hand side).
    """
    if method not in METHODS:
        raise UsageError(f"unknown solve_ivp method '{method}' (methods: {', '.join(METHODS)})")
    if not (rtol > 0 and atol > 0):
        raise UsageError("the reference engine's rtol and atol must be positive")

    def run_chunk(model: SimModel, disturbance: DisturbanceBatch, x0: np.ndarray,
                  p: np.ndarray, grid: Grid, traces: bool = False
                  ) -> tuple[Metrics, list[Trace] | None]:
        n = len(x0)
        metrics = Metrics.empty(n, model)
        kept: list[Trace] = []
        fns = vectorized.functions(model)
        times = grid.times()
        for k in range(n):
            one = disturbance.select([k])
            tr = _Trajectory(model, one, p[k], grid, rtol, atol, method, max_evaluations)
            try:
                if model.mode == "sampled":
                    t, x, held, escape = _run_sampled(tr, np.asarray(x0[k], dtype=float),
                                                      times)
                else:
                    t, x, escape = _run_continuous(tr, np.asarray(x0[k], dtype=float), times)
                    held = np.zeros((len(t), 0))
            except _Stalled:
                raise SolverError(
                    f"reference engine: solve_ivp ({method}, rtol {rtol:g}) spent its "
                    f"{max_evaluations} right-hand-side evaluations on one trajectory; a "
                    "discontinuous right-hand side (sign, abs, min/max), or a stiff one, "
                    "makes adaptive steps collapse. Use the fast engine, or loosen rtol/atol"
                    ) from None
            if escape is not None:
                # Like the fast engine: the sups stop at the last instant below the bound.
                inside = (np.max(np.abs(x), axis=1) <= grid.threshold) if x.shape[1] else \
                    np.ones(len(t), bool)
                t, x, held = t[inside], x[inside], held[inside]
                metrics.escape_time[k] = escape
            w = one.select(np.zeros(len(t), dtype=int)).evaluate(t)
            sig = fns["signals"](t, x[:, model.fast_index], held, w,
                                 np.tile(p[k], (len(t), 1)))
            _path_metrics(metrics, k, model, grid, t, x, sig)
            if traces:
                s = slice(None, None, grid.stride)
                kept.append(Trace(t[s], x[s], sig[s, :model.n_y],
                                  sig[s, model.n_y:model.n_y + model.n_u]))
        metrics.finish()
        return metrics, kept if traces else None

    return run_chunk
