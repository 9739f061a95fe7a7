"""The compiled fast engine: one generic numba kernel, model functions as pointers.

Each expression group of the model becomes a numba ``cfunc`` with one C signature,
``void f(t, x, a, w, p, out)`` (the expressions are ``sympy.lambdify``'d with the
``math`` module and CSE, see :mod:`nlverify.sim.scalar`, then ``njit``-compiled). The
integration loop (:func:`_kernel`) does not depend on the model: it takes the five
functions as first-class function arguments, so it is compiled once and cached on disk
(``cache=True``); a new model costs only its five small functions (about a second).

The kernel runs a range of trajectories; threads share the batch (it releases the GIL).
Each trajectory is integrated with fixed-step RK4 on the shared
:class:`~nlverify.sim.stepping.Grid` and folded into the streamed metrics, so memory is
O(N n) whatever the number of steps. The disturbance families are evaluated in the
kernel from their common form (:mod:`nlverify.sim.disturbances`). When numba cannot
compile a model, :func:`compiled_runner` returns None and the engine uses numpy.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import functools
import math
import os
import pickle
import time
import warnings
from collections.abc import Callable
from typing import Any

import numba
import numpy as np
from numba.core.errors import NumbaError, NumbaExperimentalFeatureWarning

from nlverify.sim import background as _background
from nlverify.sim import cfunc_cache as _cfunc_cache
from nlverify.sim import lanes as _lanes
from nlverify.sim import specialized as _specialized
from nlverify.sim.compiled_model import Group, SimModel
from nlverify.sim.disturbances import LEVEL_EPS, DisturbanceBatch
from nlverify.sim.scalar import scalar_function
from nlverify.sim.stepping import Grid, Metrics
from nlverify.sim.vectorized import Trace

COMPILE_SECONDS: dict[str, float] = {}
THREADS = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (
    os.cpu_count() or 1)
# A campaign worker's share of the cores as its campaign changes it (follow_share): read
# before every batch, so a unit left running alone takes the cores of finished workers.
_SHARE: Callable[[], int] | None = None
_KERNELS: dict[tuple[str, bool], _Compiled | None] = {}
_STEP_CODE = {"rk4": 0, "euler": 1, "map": 2}
RESYNC = 64  # steps between exact evaluations of the sines
# When compiling a model's specialized kernel pays (it runs 5-7x faster than the generic
# one and costs 4-6 s of CPU more to compile): for a batch of SPECIALIZE_WORK plant steps
# (some 4e-7 s saved a step at 2e6 steps a second on two cores), and once the generic
# kernel has run the model for SPECIALIZE_AFTER seconds in this process, as long as the
# compile would take (ski rental: never more than twice the cost of the better choice,
# whatever the batches still to come).
SPECIALIZE_WORK = 30_000_000
SPECIALIZE_AFTER = 5.0
_GENERIC_SECONDS: dict[str, float] = {}
# Plant steps (trajectories x steps) a thread must have to pay for starting it. Measured
# on the 2-core machine (benchmarks/disturbance_kernel.py --threads, example11, wall time,
# 1 thread / 2 threads), a constant w (27 ns a step): at load 2.9 1.25 at 8e4 steps, 1.49
# at 1.6e5, 1.63 at 3.2e5; at load 1.4 0.86 at 1.6e5, 1.18 at 3.2e5, 1.25 at 6.4e5 (a
# sinusoid, 50 ns, and noise, 250 ns, pay from 4e4-8e4). So 2 threads from 3e5 steps; a
# busier machine loses (at load 5, 0.85-0.9x at 3e5-6e5: others held the second core).
MIN_THREAD_WORK = 150_000
# The same for the lane kernel (some 3x cheaper a step): at load 3.3, 2 threads ran its
# constant-w chunks 0.84x at 1.3e6 plant steps and 0.94x at 5.1e6 (example11), so it
# keeps the threshold set before under heavy load.
MIN_LANE_THREAD_WORK = 1_000_000
# Seconds the generic kernel's own compile takes on a fresh installation (8-15 s of CPU):
# while it is not compiled, new models go to their specialized kernels until this
# process has spent as long compiling them (ski rental again).
GENERIC_COMPILE = 10.0


@numba.njit(cache=True)
def _level(k: int, t: float, levels: np.ndarray, hold: np.ndarray
           ) -> int:  # pragma: no cover - compiled
    """Index of the level in force at t (as disturbances.level_index)."""
    return min(max(int(math.floor(t / hold[k] + LEVEL_EPS)), 0), levels.shape[1] - 1)


@numba.njit(cache=True)
def _disturbance(k: int, t: float, t_level: float, offset: np.ndarray, decay: np.ndarray,
                 rate: np.ndarray, amplitude: np.ndarray, frequency: np.ndarray,
                 phase: np.ndarray, levels: np.ndarray, hold: np.ndarray,
                 out: np.ndarray) -> None:  # pragma: no cover - compiled
    """w_k(t) of the common form into out, with the level in force at t_level."""
    m = out.shape[0]
    e = math.exp(-rate[k] * t)
    n_levels = levels.shape[1]
    index = 0
    if n_levels:
        index = _level(k, t_level, levels, hold)
    for j in range(m):
        value = offset[k, j] + decay[k, j] * e
        for i in range(amplitude.shape[1]):
            value += amplitude[k, i, j] * math.sin(2 * math.pi * frequency[k, i, j] * t
                                                   + phase[k, i, j])
        if n_levels:
            value += levels[k, index, j]
        out[j] = value


@numba.njit(cache=True)
def _sines(k: int, t: float, frequency: np.ndarray, phase: np.ndarray, sn: np.ndarray,
           cs: np.ndarray) -> None:  # pragma: no cover - compiled
    """sin and cos of every component's angle at time t."""
    for i in range(sn.shape[0]):
        for j in range(sn.shape[1]):
            angle = 2 * math.pi * frequency[k, i, j] * t + phase[k, i, j]
            sn[i, j] = math.sin(angle)
            cs[i, j] = math.cos(angle)


@numba.njit(cache=True)
def _rotate(sn: np.ndarray, cs: np.ndarray, rc: np.ndarray, rs: np.ndarray
            ) -> None:  # pragma: no cover - compiled
    """Rotate every component's (sin, cos) by the angle whose (cos, sin) are (rc, rs)."""
    for i in range(sn.shape[0]):
        for j in range(sn.shape[1]):
            s_new = sn[i, j] * rc[i, j] + cs[i, j] * rs[i, j]
            cs[i, j] = cs[i, j] * rc[i, j] - sn[i, j] * rs[i, j]
            sn[i, j] = s_new


@numba.njit(cache=True)
def _advance(k: int, t: float, offset: np.ndarray, decay: np.ndarray, rate: np.ndarray,
             amplitude: np.ndarray, levels: np.ndarray, hold: np.ndarray, sn: np.ndarray,
             cs: np.ndarray, rc: np.ndarray, rs: np.ndarray,
             out: np.ndarray) -> None:  # pragma: no cover - compiled
    """Rotate the components by half a step to time t and write w_k(t) into out.

    A rotation is four products where sin and cos of the angle cost some fifty
    nanoseconds each: sums of many sines (the noise family) dominate a step otherwise.
    """
    _rotate(sn, cs, rc, rs)
    e = math.exp(-rate[k] * t)
    n_levels = levels.shape[1]
    index = 0
    if n_levels:
        index = _level(k, t, levels, hold)
    for j in range(out.shape[0]):
        value = offset[k, j] + decay[k, j] * e
        for i in range(sn.shape[0]):
            value += amplitude[k, i, j] * sn[i, j]
        if n_levels:
            value += levels[k, index, j]
        out[j] = value


@numba.njit(cache=True, inline="always")
def _rk4(rhs: Any, t: float, h: float, x: np.ndarray, held: np.ndarray, w0: np.ndarray,
         wm: np.ndarray, w1: np.ndarray, p: np.ndarray, xt: np.ndarray, acc: np.ndarray,
         dx: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover - compiled
    """One RK4 step of the plant from x over [t, t + h] into out (out may be x)."""
    n = x.shape[0]
    for i in range(n):
        xt[i] = x[i]
        acc[i] = 0.0
    for stage in range(4):
        if stage == 0:
            rhs(t, xt, held, w0, p, dx)
        elif stage == 3:
            rhs(t + h, xt, held, w1, p, dx)
        else:
            rhs(t + h / 2, xt, held, wm, p, dx)
        weight = 1.0 / 6.0 if stage == 0 or stage == 3 else 1.0 / 3.0
        node = 1.0 if stage == 2 else 0.5
        for i in range(n):
            acc[i] += weight * dx[i]
            if stage < 3:
                xt[i] = x[i] + node * h * dx[i]
    for i in range(n):
        out[i] = x[i] + h * acc[i]


SIGNATURE = numba.types.void(numba.types.float64, *([numba.types.float64[::1]] * 5))


def _cfunc(group: Group | None, model: SimModel) -> Any:
    """The group as a cfunc ``f(t, x, a, w, p, out)``; absent groups write nothing."""
    if group is None or not group.exprs:
        def nothing(t: float, x: np.ndarray, a: np.ndarray, w: np.ndarray, p: np.ndarray,
                    out: np.ndarray) -> None:  # pragma: no cover - compiled
            return None

        return numba.cfunc(SIGNATURE)(nothing)
    # error_model="numpy": 1/0 is inf and the trajectory is flagged non-finite, as in the
    # numpy engine; numba's default raises inside a cfunc, which cannot propagate, and
    # the step went on with whatever the output buffer held.
    inner = numba.njit(scalar_function(group, model), error_model="numpy")
    count = len(group.exprs)

    def write(t: float, x: np.ndarray, a: np.ndarray, w: np.ndarray, p: np.ndarray,
              out: np.ndarray) -> None:  # pragma: no cover - compiled
        r = inner(t, x, a, w, p)
        for i in range(count):
            out[i] = r[i]

    return numba.cfunc(SIGNATURE)(write)


@dataclasses.dataclass(frozen=True)
class _Compiled:
    """A model's compiled code and the layout the kernel needs."""

    functions: tuple[Any, ...]  # generic: rhs, signals, measure, control_rhs, control_out
    specialized: Any            # the generated kernel (:mod:`~nlverify.sim.specialized`)
    layout: np.ndarray          # int64 [sampled, step code, n_y, n_u, n_sig, n_held, n_meas]
    fast_index: np.ndarray
    ctrl_index: np.ndarray


def _compile(model: SimModel, specialized: bool) -> _Compiled:
    layout = np.array([model.mode == "sampled", _STEP_CODE[model.step], model.n_y,
                       model.n_u, len(model.signals.exprs), len(model.rhs.a),
                       len(model.measure.exprs) if model.measure is not None else 0],
                      dtype=np.int64)
    if specialized:
        functions: tuple[Any, ...] = ()
        kernel = _specialized.load(model)
    else:
        groups = (model.rhs, model.signals, model.measure, model.control_rhs,
                  model.control_out)
        # from the generated module on disk (compiled once), else compiled in memory
        functions = _cfunc_cache.functions(model) or tuple(_cfunc(g, model) for g in groups)
        kernel = None
    return _Compiled(functions, kernel, layout, model.fast_index.astype(np.int64),
                     model.control_index.astype(np.int64))


@numba.njit(cache=True, nogil=True)
def _kernel(rhs: Any, sig: Any, measure: Any, c_rhs: Any, c_out: Any, layout: np.ndarray,
            period: float, fast_index: np.ndarray, ctrl_index: np.ndarray, lo: int, hi: int,
            x0: np.ndarray, P: np.ndarray, offset: np.ndarray, decay: np.ndarray,
            rate: np.ndarray, amplitude: np.ndarray, frequency: np.ndarray,
            phase: np.ndarray, levels: np.ndarray, hold: np.ndarray, h: float, samples: int,
            substeps: int, transient: float, threshold: float, sup_state: np.ndarray,
            sup_y: np.ndarray, sup_u: np.ndarray, sup_error: np.ndarray,
            final_error: np.ndarray, final_state: np.ndarray, escape: np.ndarray,
            trace: np.ndarray, stride: int) -> None:  # pragma: no cover - compiled
    """Integrate trajectories lo..hi-1 with the model's functions given as pointers,
    folding each into its metrics (and trace)."""
    sampled = layout[0] == 1
    step_code, n_y, n_u, n_sig = layout[1], layout[2], layout[3], layout[4]
    n_held, n_meas = layout[5], layout[6]
    n_fast, n_ctrl, n_w = fast_index.shape[0], ctrl_index.shape[0], offset.shape[1]
    recording = trace.shape[0] > 0
    for k in range(lo, hi):
        p = np.ascontiguousarray(P[k])
        xs = np.empty(n_fast)
        for i in range(n_fast):
            xs[i] = x0[k, fast_index[i]]
        xc = np.empty(n_ctrl)
        for i in range(n_ctrl):
            xc[i] = x0[k, ctrl_index[i]]
        xc_next = xc.copy()
        held = np.zeros(n_held)
        yh = np.zeros(n_meas)
        w0 = np.zeros(n_w)  # w at t, t + h/2 and t + h
        wm = np.zeros(n_w)
        w1 = np.zeros(n_w)
        wa = np.zeros(n_w)  # the same within one segment of a step split at a jump
        wb = np.zeros(n_w)
        wc = np.zeros(n_w)
        acc = np.empty(n_fast)
        xt = np.empty(n_fast)
        dx = np.empty(max(n_fast, 1))
        c_acc = np.empty(n_ctrl)
        ct = np.empty(n_ctrl)
        dc = np.empty(max(n_ctrl, 1))
        s = np.empty(n_sig)
        sx = np.zeros(n_fast)
        sc = np.zeros(n_ctrl)
        sy = np.zeros(n_y)
        su = np.zeros(n_u)
        serr = 0.0
        ferr = np.nan
        alive = True
        # A signal without time dependence is evaluated once, not twice a step.
        varying = amplitude.shape[1] > 0 or levels.shape[1] > 0
        for i in range(n_w):
            varying = varying or decay[k, i] != 0.0
        _disturbance(k, 0.0, 0.0, offset, decay, rate, amplitude, frequency, phase, levels,
                     hold, w1)
        # Piecewise-constant levels: each step uses the level it lies in, split at jumps.
        jumps = levels.shape[1] > 1
        tol = LEVEL_EPS * hold[k]
        xa = np.empty(n_fast)
        n_sines = amplitude.shape[1]
        sn = np.empty((n_sines, n_w))
        cs = np.empty((n_sines, n_w))
        rc = np.empty((n_sines, n_w))
        rs = np.empty((n_sines, n_w))
        for i in range(n_sines):
            for j in range(n_w):
                rc[i, j] = math.cos(math.pi * frequency[k, i, j] * h)  # half a step
                rs[i, j] = math.sin(math.pi * frequency[k, i, j] * h)
        w0[:] = w1
        wm[:] = w1
        for sample in range(samples):
            t_k = sample * substeps * h
            if sampled:
                measure(t_k, xs, held, w1, p, yh)
                c_out(t_k, xc, yh, w1, p, held)
                # The controller advances one period with ŷ held.
                if step_code == 2:
                    c_rhs(t_k, xc, yh, w1, p, xc_next)
                elif step_code == 1:
                    c_rhs(t_k, xc, yh, w1, p, dc)
                    for i in range(n_ctrl):
                        xc_next[i] = xc[i] + period * dc[i]
                else:
                    _rk4(c_rhs, t_k, period, xc, yh, w1, w1, w1, p, ct, c_acc, dc, xc_next)
                for i in range(n_ctrl):
                    if not abs(xc_next[i]) <= threshold:
                        alive = False
                if not alive:
                    escape[k] = t_k + substeps * h
                    break
            for i in range(n_ctrl):
                sc[i] = max(sc[i], abs(xc[i]))
            if sample == 0:
                sig(0.0, xs, held, w1, p, s)
                serr, ferr = _fold(0.0, xs, s, sx, sy, su, serr, transient)
                if recording:
                    _record(trace, k, 0, xs, xc, s, fast_index, ctrl_index)
            for j in range(substeps):
                step = sample * substeps + j
                t = step * h
                if varying:
                    w0[:] = w1
                    if n_sines and step % RESYNC == 0:
                        # Exact angles now and then: rounding in the rotations stays
                        # below 1e-13 whatever the horizon.
                        _sines(k, t, frequency, phase, sn, cs)
                    _advance(k, t + h / 2, offset, decay, rate, amplitude, levels, hold, sn,
                             cs, rc, rs, wm)
                    _advance(k, t + h, offset, decay, rate, amplitude, levels, hold, sn, cs,
                             rc, rs, w1)
                if jumps:
                    lo_t, end = t, t + h
                    for i in range(n_fast):
                        xa[i] = xs[i]
                    while True:
                        hi_t = end
                        j_next = _level(k, lo_t, levels, hold) + 1
                        if j_next < levels.shape[1] and j_next * hold[k] < end - tol:
                            hi_t = j_next * hold[k]
                        if not hi_t > lo_t:
                            break
                        mid = (lo_t + hi_t) / 2
                        _disturbance(k, lo_t, mid, offset, decay, rate, amplitude,
                                     frequency, phase, levels, hold, wa)
                        _disturbance(k, mid, mid, offset, decay, rate, amplitude,
                                     frequency, phase, levels, hold, wb)
                        _disturbance(k, hi_t, mid, offset, decay, rate, amplitude,
                                     frequency, phase, levels, hold, wc)
                        _rk4(rhs, lo_t, hi_t - lo_t, xa, held, wa, wb, wc, p, xt, acc, dx,
                             xa)
                        lo_t = hi_t
                    for i in range(n_fast):
                        xt[i] = xa[i]
                else:
                    _rk4(rhs, t, h, xs, held, w0, wm, w1, p, xt, acc, dx, xt)
                for i in range(n_fast):
                    if not abs(xt[i]) <= threshold:
                        alive = False
                if not alive:
                    escape[k] = t + h
                    break
                for i in range(n_fast):
                    xs[i] = xt[i]
                if sampled and j == substeps - 1:
                    for i in range(n_ctrl):
                        xc[i] = xc_next[i]
                        sc[i] = max(sc[i], abs(xc[i]))
                sig(t + h, xs, held, w1, p, s)
                serr, ferr = _fold(t + h, xs, s, sx, sy, su, serr, transient)
                if recording and (step + 1) % stride == 0:
                    _record(trace, k, (step + 1) // stride, xs, xc, s, fast_index,
                            ctrl_index)
            if not alive:
                break
        for i in range(n_fast):
            sup_state[k, fast_index[i]] = sx[i]
            final_state[k, fast_index[i]] = xs[i]
        for i in range(n_ctrl):
            sup_state[k, ctrl_index[i]] = sc[i]
            final_state[k, ctrl_index[i]] = xc[i]
        for i in range(n_y):
            sup_y[k, i] = sy[i]
        for i in range(n_u):
            sup_u[k, i] = su[i]
        sup_error[k] = serr
        final_error[k] = ferr


@numba.njit(cache=True, inline="always")
def _fold(t: float, xs: np.ndarray, s: np.ndarray, sx: np.ndarray, sy: np.ndarray,
          su: np.ndarray, serr: float, transient: float
          ) -> tuple[float, float]:  # pragma: no cover - compiled
    """Fold the values at time t into the running sups; returns (sup error, error)."""
    for i in range(xs.shape[0]):
        sx[i] = max(sx[i], abs(xs[i]))
    n_y = sy.shape[0]
    for i in range(n_y):
        sy[i] = max(sy[i], abs(s[i]))
    for i in range(su.shape[0]):
        su[i] = max(su[i], abs(s[n_y + i]))
    error = s[s.shape[0] - 1] - s[0]
    if t >= transient - 1e-12:
        serr = max(serr, abs(error))
    return serr, error


@numba.njit(cache=True)
def _record(trace: np.ndarray, k: int, row: int, xs: np.ndarray, xc: np.ndarray,
            s: np.ndarray, fast_index: np.ndarray, ctrl_index: np.ndarray
            ) -> None:  # pragma: no cover - compiled
    """Row ``row`` of trajectory k's trace: loop states, then the signals."""
    if row >= trace.shape[1]:
        return
    n = fast_index.shape[0] + ctrl_index.shape[0]
    for i in range(xs.shape[0]):
        trace[k, row, fast_index[i]] = xs[i]
    for i in range(xc.shape[0]):
        trace[k, row, ctrl_index[i]] = xc[i]
    for i in range(s.shape[0]):
        trace[k, row, n + i] = s[i]


def engine_threads() -> int:
    """The threads a batch may run on now: :data:`THREADS`, or in a campaign's worker
    the share of the cores its campaign gives each running unit at this moment."""
    return THREADS if _SHARE is None else max(1, _SHARE())


def follow_share(read: Callable[[], int] | None) -> None:
    """Take the thread count of every later batch from ``read`` (a campaign's share of
    the cores, :class:`nlverify.campaign.threads.CoreShare`); None: :data:`THREADS`.
    The results do not depend on it: every trajectory is integrated on its own."""
    global _SHARE
    _SHARE = read


def _threads(kernel: Any, head: tuple[Any, ...], args: tuple[Any, ...], n: int, work: int,
             granule: int = 1, per_thread: int | None = None) -> None:
    """A kernel over threads: it releases the GIL, and threads share the trajectories in
    blocks (a multiple of ``granule``: the lane kernel's block) so that a thread whose
    trajectories escape early takes more of them. ``work`` (plant steps, trajectories x
    steps) gives each thread at least ``per_thread`` (default MIN_THREAD_WORK): a small
    batch runs on this one."""
    per_thread = MIN_THREAD_WORK if per_thread is None else per_thread
    workers = min(engine_threads(), n, max(1, work // per_thread))
    if workers <= 1:
        kernel(*head, 0, n, *args)
        return
    block = -(-max(1, n // (4 * workers)) // granule) * granule
    with concurrent.futures.ThreadPoolExecutor(workers) as pool:
        futures = [pool.submit(functools.partial(kernel, *head, lo, min(n, lo + block), *args))
                   for lo in range(0, n, block)]
        for future in futures:
            future.result()


def _call(compiled: _Compiled, model: SimModel, disturbance: DisturbanceBatch,
          x0: np.ndarray, p: np.ndarray, grid: Grid, traces: bool, lanes: bool = True
          ) -> tuple[Metrics, list[Trace] | None]:
    n = len(x0)
    metrics = Metrics.empty(n, model)
    d = disturbance.full()
    n_rows = grid.steps // grid.stride + 1
    cols = model.n_states + len(model.signals.exprs)
    trace = np.full((n, n_rows, cols) if traces else (0, 0, 0), np.nan)
    head = (*compiled.functions, compiled.layout, float(model.period), compiled.fast_index,
            compiled.ctrl_index)
    args = (np.ascontiguousarray(x0, dtype=float), np.ascontiguousarray(p, dtype=float),
            d["offset"], d["decay"], d["rate"], d["amplitude"], d["frequency"], d["phase"],
            d["levels"], d["hold"], grid.h, grid.samples, grid.substeps, grid.transient,
            grid.threshold, metrics.sup_state, metrics.sup_y, metrics.sup_u,
            metrics.sup_error, metrics.final_error, metrics.final_state,
            metrics.escape_time, trace, grid.stride)
    run, granule = (_kernel if compiled.specialized is None else compiled.specialized), 1
    per_thread = MIN_THREAD_WORK
    lane_kernel = _lane_kernel(compiled, model, n * grid.steps) if (
        lanes and compiled.specialized is not None
        and _lanes.applies(d, n, traces, min(engine_threads(), n))) else None
    if lane_kernel is not None:
        run, granule, per_thread = lane_kernel, _lanes.LANES, MIN_LANE_THREAD_WORK
    _threads(run, head, args, n, n * grid.steps, granule, per_thread)
    metrics.finish()
    if not traces:
        return metrics, None
    t = np.arange(n_rows) * grid.stride * grid.h
    n_s, n_y, n_u = model.n_states, model.n_y, model.n_u
    kept = []
    for k in range(n):
        rows = ~np.isnan(trace[k, :, 0]) if n_s else np.ones(n_rows, bool)
        kept.append(Trace(t[rows], trace[k, rows, :n_s], trace[k, rows, n_s:n_s + n_y],
                          trace[k, rows, n_s + n_y:n_s + n_y + n_u]))
    return metrics, kept


def compiled_runner(model: SimModel, specialized: bool = True, lanes: bool = True
                    ) -> Callable[..., tuple[Metrics, list[Trace] | None]] | None:
    """The chunk runner of the compiled kernel, or None when numba cannot compile it.

    ``specialized``: try the model's generated kernel first, then the generic one;
    False: the generic kernel only. ``lanes``: the specialized kernel's chunks run on its
    lane kernel where :func:`nlverify.sim.lanes.applies` (False: one trajectory per
    iteration always, as the bench's scalar row measures it).
    """
    key = (model.key(), specialized)
    if key not in _KERNELS:
        started = time.perf_counter()
        _KERNELS[key] = None
        for kind in ((True, False) if specialized else (False,)):
            try:
                with warnings.catch_warnings():
                    # The generic kernel takes its functions as first-class function
                    # values on purpose (one compiled loop for every model).
                    warnings.simplefilter("ignore", NumbaExperimentalFeatureWarning)
                    if kind:
                        _background.wait(model)  # a child compiling it: load its work
                    compiled = _compile(model, kind)
                    _warm_up(compiled, model)
            except (NumbaError, TypeError, ValueError, NameError, AttributeError,
                    AssertionError, _specialized.Unprintable, OSError):
                # numba rejects this model (an unsupported function or type; an internal
                # assertion of its bytecode passes on some generated modules), or the
                # cache cannot be written: the next kind, at last numpy.
                continue
            _KERNELS[key] = compiled
            break
        COMPILE_SECONDS[model.key()] = time.perf_counter() - started
    ready = _KERNELS[key]
    if ready is None:
        return None

    def run_chunk(model: SimModel, disturbance: DisturbanceBatch, x0: np.ndarray,
                  p: np.ndarray, grid: Grid, traces: bool = False
                  ) -> tuple[Metrics, list[Trace] | None]:
        started = time.perf_counter()
        result = _call(ready, model, disturbance, x0, p, grid, traces, lanes)
        if ready.specialized is None:
            spent = _GENERIC_SECONDS.get(model.key(), 0.0)
            _GENERIC_SECONDS[model.key()] = spent + time.perf_counter() - started
        return result

    return run_chunk


def worth_specializing(model: SimModel, work: int) -> bool:
    """Whether a batch of ``work`` plant steps should run on the model's specialized
    kernel: when it is loaded or on disk already (nothing to compile), when the batch is
    large enough to pay for compiling it, or when the generic kernel has spent as long on
    the model in this process as compiling would take; otherwise the generic kernel runs
    it."""
    key = model.key()
    if ((key, True) in _KERNELS or work >= SPECIALIZE_WORK
            or _GENERIC_SECONDS.get(key, 0.0) >= SPECIALIZE_AFTER):
        return True
    if not generic_compiled() and sum(COMPILE_SECONDS.values()) < GENERIC_COMPILE:
        # On a fresh installation the generic kernel itself is not compiled: 8-15 s of
        # CPU, more than a model's specialized kernel (4-6 s), so the first models go
        # straight to their specialized ones (a model that cannot be printed falls back).
        return True
    try:
        return _specialized.is_cached(model)
    except _specialized.Unprintable:
        return False


def generic_compiled() -> bool:
    """Whether the generic kernel is compiled: in this process, or in numba's cache on
    disk (an index written for this source; asked once per process)."""
    return bool(_kernel.signatures) or _generic_on_disk()


@functools.cache
def _generic_on_disk() -> bool:
    try:
        dispatcher: Any = _kernel  # numba's on-disk cache of it, read-only
        return bool(dispatcher._cache._cache_file._load_index())
    except (AttributeError, OSError, EOFError, pickle.UnpicklingError):
        return False


def kernel_kind(model: SimModel) -> str | None:
    """Which compiled kernel this process has run the model on: "specialized" (asked for
    and compiled), "generic" (asked for, or the fallback of the specialized one), or None
    (numpy, or not compiled yet)."""
    for specialized in (True, False):
        ready = _KERNELS.get((model.key(), specialized))
        if ready is not None:
            return "generic" if ready.specialized is None else "specialized"
    return None


def _warm_up(compiled: _Compiled, model: SimModel) -> None:
    """Compile now (numba compiles lazily) on a one-step, one-trajectory problem."""
    from nlverify.sim.disturbances import draw

    zero = draw("zero", 1, np.zeros(len(model.w)), seed=0)
    grid = Grid(1e-3, 1, 1, 0.0, 1e6, 1)
    _call(compiled, model, zero, model.x0[None], model.p_nominal[None], grid, True)


def _lane_kernel(compiled: _Compiled, model: SimModel, work: int,
                 compile_anyway: bool = False) -> Any | None:
    """The model's lane kernel (:mod:`nlverify.sim.lanes`) for a chunk of ``work`` plant
    steps where it applies: loaded once per process where it pays
    (:func:`nlverify.sim.lanes.worth_compiling`) or where asked to; None where it does
    not pay yet or numba cannot compile it (the specialized kernel's loop runs it)."""
    key = model.key()
    if key not in _LANE_KERNELS:
        if not (compile_anyway or _lanes.worth_compiling(model, work)):
            return None
        _LANE_KERNELS[key] = None
        try:
            _LANE_KERNELS[key] = _lanes.load(model)
            # numba compiles on the first call: here, on a one-step chunk of full blocks
            from nlverify.sim.disturbances import draw

            n = _lanes.LANES * engine_threads()
            zeros = draw("zero", n, np.zeros(len(model.w)), seed=0)
            _call(compiled, model, zeros, np.tile(model.x0, (n, 1)),
                  np.tile(model.p_nominal, (n, 1)), Grid(1e-3, 1, 1, 0.0, 1e6, 1), False)
        except (NumbaError, TypeError, ValueError, NameError, AttributeError, AssertionError,
                _specialized.Unprintable, OSError):
            _LANE_KERNELS[key] = None
    return _LANE_KERNELS[key]


def load_lanes(model: SimModel) -> bool:
    """Compile (or load) the model's lane kernel now, whatever the work (the bench's
    campaign); whether the model's constant-w chunks will run in lanes."""
    ready = _KERNELS.get((model.key(), True))
    if ready is None or ready.specialized is None:
        return False
    return _lane_kernel(ready, model, 0, compile_anyway=True) is not None


def has_lanes(model: SimModel) -> bool:
    """Whether this process runs the model's chunks in lanes where they apply."""
    return _LANE_KERNELS.get(model.key()) is not None


_LANE_KERNELS: dict[str, Any | None] = {}
