"""The lane kernel: the specialized kernel advancing LANES trajectories at once.

The specialized kernel (:mod:`nlverify.sim.specialized`) runs one trajectory per loop
iteration; each RK4 step is a chain of dependent operations, so the core waits on the
latency of its floating-point units. Here LANES trajectories advance together: every
per-trajectory quantity (states, held values, w, p, sups, the escape time, whether the
trajectory is still alive) is a row of one local array ``S[row, lane]``
(structure of arrays), and each phase of a step is one loop over the lanes whose body is
the specialized kernel's own functions of tuples, read from and written back to ``S``.
LLVM vectorizes that loop across the lanes (4 doubles in an AVX2 register): the same
scalar operations in the same order per trajectory, so the metrics are bit-identical to
the specialized kernel's. A trajectory that escapes is masked, not branched on: its
lane goes on computing, but a select keeps its states and sups as they were at the
escape, as the scalar loop's ``break`` does; a block stops when all its lanes escaped.

It covers the batches that dominate the campaign's time: a disturbance constant in time
(zero, constant, vertex: no sines, decays or levels) and no trace recorded;
:func:`applies` says when and :func:`worth_compiling` when compiling it pays (the
engine asks both, :func:`nlverify.sim.kernel._lane_kernel`); the other batches run on
the specialized kernel. A block at the end of a range with fewer than LANES
trajectories fills its lanes with copies of its last one, whose results are not written.

The source is generated from the model's sympy expressions by the specialized kernel's
printer (the same group functions and RK4 steps) and cached on disk as its module is.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from sympy.printing.codeprinter import PrintMethodNotImplementedError

from nlverify.sim import specialized
from nlverify.sim.compiled_model import SimModel
from nlverify.sim.specialized import _each, _function, _indent

# Trajectories a block: the vector width of AVX2 (4 doubles). Measured on the bench
# campaign (docs/performance.md, "SIMD lanes"): 4 lanes ran faster than 8 or 16, whose
# loops keep more rows in flight than the registers hold.
LANES = 4
# The model's functions are inlined by numba into the lane loops: LLVM's inliner leaves a
# large one (a nine-state controller's RK4 step) a call, which returns its tuple through
# memory and keeps the loop from being vectorized.
_INLINED = "@numba.njit(error_model='numpy', inline='always')\n"  # cached in ``kernel``


class _Rows:
    """The rows of ``S`` that hold each per-trajectory quantity."""

    def __init__(self, sizes: dict[str, int]) -> None:
        self.start: dict[str, int] = {}
        self.size = sizes
        row = 0
        for name, n in sizes.items():
            self.start[name] = row
            row += n
        self.total = max(row, 1)

    def load(self, name: str) -> str:
        """``name = (S[r0, l], S[r1, l], ...)``."""
        start = self.start[name]
        return f"{name} = {_each(self.size[name], f'S[{start} + {{i}}, l]')}"

    def store(self, name: str, values: str | None = None) -> list[str]:
        """``S[r, l] = values[i]`` (values: the tuple ``name`` by default)."""
        start = self.start[name]
        return [f"S[{start + i}, l] = {values or name}[{i}]" for i in range(self.size[name])]

    def select(self, name: str, values: str, mask: str) -> str:
        """``name`` becomes ``values`` where ``mask`` holds and stays as it was elsewhere
        (a select per element, not a branch)."""
        return f"{name} = {_each(self.size[name], f'{values}[{{i}}] if {mask} else {name}[{{i}}]')}"

    def scalar(self, name: str) -> str:
        return f"S[{self.start[name]}, l]"


def _escapes(name: str, n: int) -> str:
    """``name(x, threshold)``: whether some |x_i| is beyond the threshold (or not finite),
    without the short-circuit of the scalar ``_beyond_*`` (no branch in the lane loop)."""
    test = " | ".join(f"(not abs(x[{i}]) <= threshold)" for i in range(n)) or "False"
    return _function(f"{name}(x, threshold)", [f"return {test}"])


def loop_source(model: SimModel) -> str:
    """``lanes(...)``: LANES trajectories lo.. of the specialized loop, constant w."""
    n_f, n_c, n_w = len(model.fast_index), len(model.control_index), len(model.w)
    n_held = len(model.rhs.a)
    n_meas = len(model.measure.exprs) if model.measure is not None else 0
    sampled = model.mode == "sampled"
    rows = _Rows({"xs": n_f, "xc": n_c, "xc_next": n_c, "held": n_held, "yh": n_meas,
                  "w1": n_w, "p": len(model.p), "sx": n_f, "sc": n_c, "sy": model.n_y,
                  "su": model.n_u, "serr": 1, "ferr": 1, "alive": 1, "escape": 1})
    fast = [int(i) for i in model.fast_index]
    ctrl = [int(i) for i in model.control_index]
    alive, escape = rows.scalar("alive"), rows.scalar("escape")

    def lane_loop(names: list[str], body: list[str]) -> list[str]:
        return ["for l in range(LANES):", *_indent([rows.load(n) for n in names] + body)]

    def fold(t: str) -> list[str]:
        """The scalar loop's fold into the sups at time t, kept where the lane is alive."""
        return [f"s = sig({t}, xs, held, w1, p)",
                f"nx, ny, nu, nerr, nferr = _fold({t}, xs, s, sx, sy, su, serr, transient)",
                rows.select("sx", "nx", "live"), rows.select("sy", "ny", "live"),
                rows.select("su", "nu", "live"), "serr = nerr if live else serr",
                "ferr = nferr if live else ferr",
                *(line for name in ("sx", "sy", "su") for line in rows.store(name)),
                f"{rows.scalar('serr')} = serr", f"{rows.scalar('ferr')} = ferr"]

    folded = ["sx", "sy", "su"]
    scalars = [f"serr = {rows.scalar('serr')}", f"ferr = {rows.scalar('ferr')}",
               f"live = {alive} != 0.0"]

    setup = ["for l in range(LANES):",
             *_indent(["k = min(lo + l, hi - 1)",
                       *(f"S[{rows.start['p']} + {i}, l] = P[k, {i}]"
                         for i in range(len(model.p))),
                       *(f"S[{rows.start['xs'] + i}, l] = x0[k, {c}]"
                         for i, c in enumerate(fast)),
                       *(f"S[{rows.start['xc'] + i}, l] = x0[k, {c}]"
                         for i, c in enumerate(ctrl)),
                       "_disturbance(k, 0.0, 0.0, offset, decay, rate, amplitude, frequency, "
                       "phase, levels, hold, w1b)",
                       *(f"S[{rows.start['w1'] + i}, l] = w1b[{i}]" for i in range(n_w)),
                       f"{rows.scalar('ferr')} = np.nan", f"{alive} = 1.0",
                       f"{escape} = np.nan"])]
    sample: list[str] = ["t_k = sample * substeps * h"]
    if sampled:
        control = {"map": ["xn = c_rhs(t_k, xc, yh, w1, p)"],
                   "euler": ["dc = c_rhs(t_k, xc, yh, w1, p)",
                             f"xn = {_each(n_c, 'xc[{i}] + period * dc[{i}]')}"],
                   "rk4": ["xn = _rk4_control(t_k, period, xc, yh, w1, w1, w1, p)"]}
        # the scalar loop: ŷ, the held output, the controller's next state, its escape
        sample += lane_loop(["xs", "xc", "held", "w1", "p", "sc"], [
            "yh = measure(t_k, xs, held, w1, p)", "held = c_out(t_k, xc, yh, w1, p)",
            *control[model.step], f"live = {alive} != 0.0",
            "out = live & _escapes_control(xn, threshold)",
            f"{escape} = t_k + substeps * h if out else {escape}",
            "live = live & (not out)", f"{alive} = 1.0 if live else 0.0",
            *rows.store("held"), *rows.store("yh"), *rows.store("xc_next", "xn"),
            "nc = _sup_control(sc, xc)", rows.select("sc", "nc", "live"),
            *rows.store("sc")])
    elif n_c:
        sample += lane_loop(["xc", "sc"], [
            f"live = {alive} != 0.0", "nc = _sup_control(sc, xc)",
            rows.select("sc", "nc", "live"), *rows.store("sc")])
    sample += ["if sample == 0:",
               *_indent(lane_loop(["xs", "held", "w1", "p", *folded], [*scalars,
                                                                        *fold("0.0")]))]
    step = lane_loop(["xs", "held", "w1", "p", *folded], [
        "xt = _rk4(t, h, xs, held, w1, w1, w1, p)", *scalars,
        "out = live & _escapes_fast(xt, threshold)",
        f"{escape} = t + h if out else {escape}",
        "live = live & (not out)", f"{alive} = 1.0 if live else 0.0",
        rows.select("xs", "xt", "live"), *rows.store("xs"), *fold("t + h")])
    # The scalar loop's controller state of the next sample, set once the sample's last
    # plant step stayed below the threshold: here after the plant steps, where the lane
    # is still alive (the plant steps do not read it).
    commit = lane_loop(["xc", "xc_next", "sc"], [
        f"live = {alive} != 0.0", rows.select("xc", "xc_next", "live"), *rows.store("xc"),
        "nc = _sup_control(sc, xc)", rows.select("sc", "nc", "live"), *rows.store("sc")])
    sample += ["for j in range(substeps):",
               *_indent(["t = (sample * substeps + j) * h", *step]),
               *(commit if sampled else []),
               "done = True", "for l in range(LANES):",
               f"    done = done and {alive} == 0.0",
               "if done:", "    break"]
    body = [f"S = np.zeros(({rows.total}, LANES))", f"w1b = np.zeros({n_w})", *setup,
            "for sample in range(samples):", *_indent(sample),
            "for l in range(hi - lo if hi - lo < LANES else LANES):",
            *_indent(["k = lo + l",
                      *specialized.output_stores(model, lambda name, i: (
                          f"S[{rows.start[name] + (i or 0)}, l]")),
                      f"if not np.isnan({escape}):", f"    escape[k] = {escape}"])]
    return _function("lanes(period, lo, hi, x0, P, offset, decay, rate, amplitude, "
                     "frequency, phase, levels, hold, h, samples, substeps, transient, "
                     "threshold, sup_state, sup_y, sup_u, sup_error, final_error, "
                     "final_state, escape)", body)


_KERNEL = specialized.KERNEL_HEAD + """    for start in range(lo, hi, LANES):
        lanes(period, start, min(hi, start + LANES), x0, P, offset, decay, rate, amplitude,
              frequency, phase, levels, hold, h, samples, substeps, transient, threshold,
              sup_state, sup_y, sup_u, sup_error, final_error, final_state, escape)
"""


def module_source(model: SimModel) -> str:
    """The generated module of the model's lane kernel.

    Raises
    ------
    specialized.Unprintable
        When an expression holds a function the printer does not know.
    """
    n_f, n_c = len(model.fast_index), len(model.control_index)
    try:
        parts = specialized.model_parts(model, _INLINED)
    except PrintMethodNotImplementedError as error:
        raise specialized.Unprintable(str(error)) from None
    return "\n\n".join([*parts, f"LANES = {LANES}", _escapes("_escapes_fast", n_f),
                        _escapes("_escapes_control", n_c), loop_source(model), _KERNEL])


def load(model: SimModel) -> Any:
    """The model's lane ``kernel``, the specialized kernel's signature (compiled lazily
    by numba, or loaded from its cache)."""
    return specialized.load_source(module_source(model)).kernel


def worth_compiling(model: SimModel, work: int) -> bool:
    """Whether a chunk of ``work`` plant steps should compile the model's lane kernel
    (once per model and machine: it is cached on disk as the specialized one). It pays
    where it is on disk already, or for LANES_WORK plant steps: compiling costs about as
    much CPU as the specialized kernel (5-10 s), and the lanes save some 2/3 of its
    7e-8 s a step (docs/performance.md, "SIMD lanes")."""
    key = model.key()
    if key not in _ON_DISK:
        _ON_DISK[key] = specialized.source_on_disk(module_source(model))
    return work >= LANES_WORK or _ON_DISK[key]


LANES_WORK = 100_000_000
_ON_DISK: dict[str, bool] = {}


def applies(disturbance: dict[str, np.ndarray], n: int, traces: bool, workers: int) -> bool:
    """Whether a chunk of ``n`` trajectories on ``workers`` threads runs on the lane
    kernel rather than the specialized one (the engine's one place for the choice).

    It does when the disturbance is constant in time for every trajectory (no sines,
    decays or levels: the lane loop evaluates w once, as the scalar loop's constant
    path does), when no trace is recorded (traces are of a few trajectories), and when
    every thread has at least one full block of LANES trajectories: a smaller chunk
    would fill most lanes with copies and gain nothing.
    """
    return (not traces and n >= LANES * max(workers, 1)
            and disturbance["amplitude"].shape[1] == 0 and disturbance["levels"].shape[1] == 0
            and not np.any(disturbance["decay"]))
