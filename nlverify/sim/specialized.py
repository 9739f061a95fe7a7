"""The specialized kernel: one numba module generated per model, cached on disk.

The generic kernel (:mod:`nlverify.sim.kernel`) calls the model's functions through
pointers, which numba cannot inline, and keeps the states, signals and sups in arrays,
which every store may alias. Here the whole trajectory loop is written out for one
model: its expression groups are printed by sympy's Python code printer (after CSE) as
functions of tuples returning tuples, and the loop of the generic kernel
(:func:`nlverify.sim.kernel._kernel`) with the model's sizes, mode and controller step
filled in, the states, held values, signals and running sups as tuples of scalars (LLVM
keeps them in registers and inlines the small functions). The operations and their order
are the generic kernel's, so both give the same metrics.

The source is written only from the sympy expressions the model holds, never from spec
text: symbols become tuple elements (``_X[0]``), numbers are printed by sympy. The
module lives in a user cache directory (``$NLVERIFY_CACHE_DIR``, else
``$XDG_CACHE_HOME/nlverify``, else ``~/.cache/nlverify``), named by a hash of its source
under a folder named by numba's version and this package's kernel sources, and numba
caches the machine code of its entry point ``kernel`` next to it (``cache=True``; the
cached code holds every function it calls, so those are not cached on their own): a
second run of the same model compiles nothing.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

import numba
import sympy as sp
from numba.core.caching import UserProvidedCacheLocator
from sympy.printing.codeprinter import PrintMethodNotImplementedError
from sympy.printing.pycode import PythonCodePrinter

from nlverify.model.system import T
from nlverify.sim.cache_location import cache_dir
from nlverify.sim.compiled_model import Group, SimModel
from nlverify.sim.scalar import _as_float

GROUPS = ("rhs", "signals", "measure", "control_rhs", "control_out")
_ARGS = ("_X", "_A", "_W", "_P")
_MODULES: dict[str, ModuleType] = {}
_ON_DISK: dict[str, bool] = {}


class Unprintable(Exception):
    """A model expression the Python code printer cannot write for numba."""


def _printer() -> PythonCodePrinter:
    return PythonCodePrinter({"fully_qualified_modules": True, "inline": True,
                              "allow_unknown_functions": False})


# The model's functions are compiled only into ``kernel`` (whose cache holds them): a
# cache entry of their own is never read, and writing it costs ~0.4 s of a cold compile.
_JIT = "@numba.njit(error_model='numpy')\n"
_INLINE = "@numba.njit(error_model='numpy', inline='always')\n"


def _float(code: str, expr: sp.Expr) -> str:
    """The code of an entry, made a float where the printer may write an integer (a
    branch of a Piecewise, floor, ceiling): the tuple stays homogeneous. Elsewhere
    float() would only cost numba a call to type."""
    return f"float({code})" if expr.has(sp.Piecewise, sp.floor, sp.ceiling) else code


def group_source(name: str, group: Group | None, model: SimModel, jit: str = _JIT) -> str:
    """``def name(t, _X, _A, _W, _P)`` returning the group's values as a tuple.

    The arguments are tuples (the states, the held values, w and p): numba keeps tuples
    in registers, where arrays are memory that every store may alias.

    Raises
    ------
    Unprintable
        When an expression holds a function the printer does not know.
    """
    printer = _printer()
    head = jit + f"def {name}({printer.doprint(T)}, _X, _A, _W, _P):\n"
    if group is None or not group.exprs:
        return head + "    return ()\n"
    bases = [sp.IndexedBase(a) for a in _ARGS]
    index = {s: base[i] for base, symbols in zip(bases, (group.x, group.a, model.w, model.p),
                                                 strict=True) for i, s in enumerate(symbols)}
    exprs = [_as_float(e).xreplace(index) for e in group.exprs]
    replacements, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("_c"))
    lines = [f"    {printer.doprint(s)} = {printer.doprint(e)}" for s, e in replacements]
    lines.append(f"    return {_tuple([_float(printer.doprint(e), e) for e in reduced])}")
    if printer._not_supported or any(m != "math" for m in printer.module_imports):
        raise Unprintable(f"{name}: {sorted(map(str, printer._not_supported))}")
    return head + "\n".join(lines) + "\n"


def _tuple(items: list[str] | range | tuple[str, ...]) -> str:
    return "(" + "".join(f"{i}, " for i in items) + ")"


def _each(n: int, template: str) -> str:
    """The tuple of ``template`` with {i} = 0..n-1."""
    return _tuple([template.format(i=i) for i in range(n)])


def step_source(name: str, derivative: str, n: int, jit: str = _JIT) -> str:
    """One RK4 step ``name(t, h, x, a, w0, wm, w1, p)`` of ``derivative``: the new state.

    The arithmetic of :func:`nlverify.sim.kernel._rk4`, in the same order (the engines
    agree to the last bit), on tuples.
    """
    lines = [jit + f"def {name}(t, h, x, a, w0, wm, w1, p):",
             f"    k = {derivative}(t, x, a, w0, p)"]
    lines += [f"    acc{i} = 1.0 / 6.0 * k[{i}]" for i in range(n)]
    for weight, node, t, w in (("1.0 / 3.0", "0.5", "t + h / 2", "wm"),
                               ("1.0 / 3.0", "0.5", "t + h / 2", "wm"),
                               ("1.0 / 6.0", "1.0", "t + h", "w1")):
        lines.append(f"    k = {derivative}({t}, {_each(n, f'x[{{i}}] + {node} * h * k[{{i}}]')}"
                     f", a, {w}, p)")
        lines += [f"    acc{i} += {weight} * k[{i}]" for i in range(n)]
    lines.append(f"    return {_each(n, 'x[{i}] + h * acc{i}')}")
    return "\n".join(lines) + "\n"


def _sups(name: str, n: int, values: str, offset: int = 0) -> str:
    """``name = (max(name[i], abs(values[offset + i])), ...)``: a running sup."""
    return f"{name} = {_each(n, f'max({name}[{{i}}], abs({values}[{offset} + {{i}}]))')}"


def _indent(lines: list[str], level: int = 1) -> list[str]:
    return ["    " * level + line for line in lines]


def _function(head: str, body: list[str], jit: str = _JIT) -> str:
    return jit + f"def {head}:\n" + "\n".join(_indent(body)) + "\n"


def helpers_source(model: SimModel) -> str:
    """The per-step bookkeeping of the generic kernel (:func:`nlverify.sim.kernel._kernel`:
    the escape test, the folds into the sups, a trace row) as small functions of tuples: each is
    typed once by numba, wherever the loop calls it."""
    n_f, n_c = len(model.fast_index), len(model.control_index)
    n_sig, n_y, n_u = len(model.signals.exprs), model.n_y, model.n_u
    fast = [int(i) for i in model.fast_index]
    ctrl = [int(i) for i in model.control_index]
    parts = []
    for name, n in (("_beyond_fast", n_f), ("_beyond_control", n_c)):
        test = " or ".join(f"not abs(x[{i}]) <= threshold" for i in range(n)) or "False"
        parts.append(_function(f"{name}(x, threshold)", [f"return {test}"]))
    parts.append(_function("_sup_control(sc, xc)", [_sups("sc", n_c, "xc"), "return sc"]))
    parts.append(_function("_fold(t, xs, s, sx, sy, su, serr, transient)", [
        _sups("sx", n_f, "xs"), _sups("sy", n_y, "s"), _sups("su", n_u, "s", n_y),
        f"error = s[{n_sig - 1}] - s[0]", "if t >= transient - 1e-12:",
        "    serr = max(serr, abs(error))", "return sx, sy, su, serr, error"]))
    stores = [f"trace[k, row, {c}] = xs[{i}]" for i, c in enumerate(fast)]
    stores += [f"trace[k, row, {c}] = xc[{i}]" for i, c in enumerate(ctrl)]
    stores += [f"trace[k, row, {model.n_states + i}] = s[{i}]" for i in range(n_sig)]
    parts.append(_function("_record(trace, k, row, xs, xc, s)",
                           ["if row < trace.shape[1]:", *_indent(stores)]))
    return "\n\n".join(parts)


def loop_source(model: SimModel) -> str:
    """``kernel(...)``: the generic kernel's loop over trajectories
    (:func:`nlverify.sim.kernel._kernel`) written out for this model.

    The sizes, the mode and the controller's step are known here, so the states, the
    held values, the signals and the running sups are tuples of scalars, and the branches
    of another mode or step are not written. The disturbance family is data (it varies
    per batch): a constant one (no sines, decay or levels) takes a loop where w is the
    same at every stage, the others are evaluated as in the generic kernel and unpacked
    into tuples once a step. The operations and their order are the generic kernel's:
    the metrics agree to the last bit.
    """
    n_f, n_c, n_w = len(model.fast_index), len(model.control_index), len(model.w)
    n_held = len(model.rhs.a)
    n_meas = len(model.measure.exprs) if model.measure is not None else 0
    sampled = model.mode == "sampled"

    def unpack(buffer: str) -> str:
        return _each(n_w, f"{buffer}[{{i}}]")

    fold = "sx, sy, su, serr, ferr = _fold({t}, xs, s, sx, sy, su, serr, transient)"
    # The generic kernel's evaluation of w (kernel._advance, kernel._disturbance) with
    # what is the same every step decided once per trajectory: no exp where the decay row
    # is zero (``expo``), no rotations where there are no sines, no w at the midpoint where
    # the step takes its levels from the segments, one w for a segment's three stages
    # where w is its level alone (``plain``). The values are the same to the bit (see
    # ``disturbance_source``).
    level = "_level(k, {t}, levels, hold) if n_levels else 0"
    varying = [
        "w0 = w1",
        "if n_sines:",
        "    if step % RESYNC == 0:",
        "        _sines(k, t, frequency, phase, sn, cs)",
        "    _rotate(sn, cs, rc, rs)",
        "if not jumps:",
        "    tm = t + h / 2",
        f"    wm = _w(k, math.exp(-rate[k] * tm) if expo else 1.0, {level.format(t='tm')}, "
        "offset, decay, amplitude, sn, levels)",
        "if n_sines:",
        "    _rotate(sn, cs, rc, rs)",
        "t1 = t + h",
        f"w1 = _w(k, math.exp(-rate[k] * t1) if expo else 1.0, {level.format(t='t1')}, offset, "
        "decay, amplitude, sn, levels)",
        "if jumps:",
        "    lo_t, end = t, t + h",
        "    xa = xs",
        "    while True:",
        "        hi_t = end",
        "        j_next = _level(k, lo_t, levels, hold) + 1",
        "        if j_next < levels.shape[1] and j_next * hold[k] < end - tol:",
        "            hi_t = j_next * hold[k]",
        "        if not hi_t > lo_t:",
        "            break",
        "        mid = (lo_t + hi_t) / 2",
        "        if plain:",
        "            wa = _w(k, 1.0, _level(k, mid, levels, hold), offset, decay, amplitude, "
        "sn, levels)",
        "            xa = _rk4(lo_t, hi_t - lo_t, xa, held, wa, wa, wa, p)",
        "        else:",
        *(f"            _disturbance(k, {at}, mid, offset, decay, rate, amplitude, frequency, "
          f"phase, levels, hold, {b})"
          for at, b in (("lo_t", "wab"), ("mid", "wbb"), ("hi_t", "wcb"))),
        f"            xa = _rk4(lo_t, hi_t - lo_t, xa, held, {unpack('wab')}, "
        f"{unpack('wbb')}, {unpack('wcb')}, p)",
        "        lo_t = hi_t",
        "        if lo_t == end:",
        "            break  # the next pass would find no segment",
        "    xt = xa",
        "else:",
        "    xt = _rk4(t, h, xs, held, w0, wm, w1, p)"]

    def substeps(constant: bool) -> list[str]:
        """The plant steps of one sample."""
        advance = ["xt = _rk4(t, h, xs, held, w1, w1, w1, p)"] if constant else varying
        return ["for j in range(substeps):",
                *_indent(["step = sample * substeps + j", "t = step * h", *advance,
                          "if _beyond_fast(xt, threshold):",
                          "    escape[k] = t + h", "    alive = False", "    break",
                          "xs = xt",
                          *(["if j == substeps - 1:", "    xc = xc_next",
                             "    sc = _sup_control(sc, xc)"] if sampled else []),
                          "s = sig(t + h, xs, held, w1, p)", fold.format(t="t + h"),
                          "if recording and (step + 1) % stride == 0:",
                          "    _record(trace, k, (step + 1) // stride, xs, xc, s)"])]

    control = {"map": ["xc_next = c_rhs(t_k, xc, yh, w1, p)"],
               "euler": ["dc = c_rhs(t_k, xc, yh, w1, p)",
                         f"xc_next = {_each(n_c, 'xc[{i}] + period * dc[{i}]')}"],
               "rk4": ["xc_next = _rk4_control(t_k, period, xc, yh, w1, w1, w1, p)"]}
    sample = ["t_k = sample * substeps * h"]
    if sampled:
        sample += ["yh = measure(t_k, xs, held, w1, p)", "held = c_out(t_k, xc, yh, w1, p)",
                   *control[model.step],
                   "if _beyond_control(xc_next, threshold):",
                   "    escape[k] = t_k + substeps * h", "    break"]
    sample += ["sc = _sup_control(sc, xc)",
               "if sample == 0:",
               "    s = sig(0.0, xs, held, w1, p)", "    " + fold.format(t="0.0"),
               "    if recording:", "        _record(trace, k, sample, xs, xc, s)",
               "if constant:", *_indent(substeps(True)),
               "else:", *_indent(substeps(False)),
               "if not alive:", "    break"]
    fast = [int(i) for i in model.fast_index]
    ctrl = [int(i) for i in model.control_index]
    zeros = {n: _each(n, "0.0") for n in (n_f, n_c, model.n_y, model.n_u, n_held, n_meas)}
    body = ["recording = trace.shape[0] > 0",
            f"p = {_each(len(model.p), 'P[k, {i}]')}",
            f"xs = {_tuple([f'x0[k, {c}]' for c in fast])}",
            f"xc = {_tuple([f'x0[k, {c}]' for c in ctrl])}",
            "xc_next = xc", f"held = {zeros[n_held]}", f"yh = {zeros[n_meas]}",
            *(f"{b} = np.zeros({n_w})" for b in ("w1b", "wab", "wbb", "wcb")),
            f"sx = {zeros[n_f]}", f"sc = {zeros[n_c]}", f"sy = {zeros[model.n_y]}",
            f"su = {zeros[model.n_u]}", "serr = 0.0", "ferr = np.nan", "alive = True",
            "varying = amplitude.shape[1] > 0 or levels.shape[1] > 0",
            f"for i in range({n_w}):", "    varying = varying or decay[k, i] != 0.0",
            # e = exp(-rate t) lies in [0, 1] for a rate >= 0, where decay * e is decay * 1.0
            # (a zero of decay's sign) for a zero decay
            "expo = not rate[k] >= 0.0",
            f"for i in range({n_w}):", "    expo = expo or decay[k, i] != 0.0",
            "n_levels = levels.shape[1]",
            "plain = amplitude.shape[1] == 0 and not expo",
            "_disturbance(k, 0.0, 0.0, offset, decay, rate, amplitude, frequency, phase, "
            "levels, hold, w1b)",
            f"w1 = {unpack('w1b')}", "w0 = w1", "wm = w1",
            "jumps = levels.shape[1] > 1", "constant = not varying and not jumps",
            "tol = LEVEL_EPS * hold[k]",
            "n_sines = amplitude.shape[1]",
            *(f"{b} = np.empty((n_sines, {n_w}))" for b in ("sn", "cs", "rc", "rs")),
            "for i in range(n_sines):", f"    for j in range({n_w}):",
            "        rc[i, j] = math.cos(math.pi * frequency[k, i, j] * h)",
            "        rs[i, j] = math.sin(math.pi * frequency[k, i, j] * h)",
            "for sample in range(samples):", *_indent(sample)]
    body += output_stores(model, lambda name, i: name if i is None else f"{name}[{i}]")
    # The body is the entry point's loop over k itself: as a function of its own, numba
    # optimized the loop twice (alone, then inlined into ``kernel``), ~0.9 s of a cold
    # compile; the body has no return, so each trajectory runs as it did.
    return KERNEL_HEAD + "    for k in range(lo, hi):\n" + "\n".join(_indent(body, 2)) + "\n"


def output_stores(model: SimModel, value: Callable[[str, int | None], str]) -> list[str]:
    """The stores of trajectory k's metrics into the output arrays; ``value(name, i)``
    is the code of element i of the loop's running quantity ``name`` (sx, xs, sc, xc,
    sy, su; serr and ferr with i None)."""
    fast = [int(i) for i in model.fast_index]
    ctrl = [int(i) for i in model.control_index]
    body = [f"sup_state[k, {c}] = {value('sx', i)}" for i, c in enumerate(fast)]
    body += [f"final_state[k, {c}] = {value('xs', i)}" for i, c in enumerate(fast)]
    body += [f"sup_state[k, {c}] = {value('sc', i)}" for i, c in enumerate(ctrl)]
    body += [f"final_state[k, {c}] = {value('xc', i)}" for i, c in enumerate(ctrl)]
    body += [f"sup_y[k, {i}] = {value('sy', i)}" for i in range(model.n_y)]
    body += [f"sup_u[k, {i}] = {value('su', i)}" for i in range(model.n_u)]
    return [*body, f"sup_error[k] = {value('serr', None)}",
            f"final_error[k] = {value('ferr', None)}"]


# The entry point of a generated module, as the engine calls it (the generic kernel's
# arguments less its functions).
KERNEL_HEAD = """
@numba.njit(cache=True, nogil=True)
def kernel(layout, period, fast_index, ctrl_index, lo, hi, x0, P, offset, decay, rate,
           amplitude, frequency, phase, levels, hold, h, samples, substeps, transient,
           threshold, sup_state, sup_y, sup_u, sup_error, final_error, final_state, escape,
           trace, stride):
"""
_NAMES = {"rhs": "rhs", "signals": "sig", "measure": "measure", "control_rhs": "c_rhs",
          "control_out": "c_out"}


def module_source(model: SimModel) -> str:
    """The whole generated module of a model.

    Raises
    ------
    Unprintable
        When an expression holds a function the printer does not know (a numeric
        inverse of M).
    """
    try:
        return _module_source(model)
    except PrintMethodNotImplementedError as error:
        raise Unprintable(str(error)) from None


def model_parts(model: SimModel, jit: str = _JIT) -> list[str]:
    """The head of a generated module and the model's functions of tuples: its groups
    and the RK4 steps (decorated with ``jit``), and the per-step bookkeeping (shared by
    the lane kernel of :mod:`nlverify.sim.lanes`)."""
    groups = model.groups()
    parts = ["# Generated by nlverify from a model's sympy expressions; do not edit.\n"
             "import math\n\nimport numba\nimport numpy as np\n\n"
             "from nlverify.sim.kernel import (LEVEL_EPS, RESYNC, _disturbance, _level,\n"
             "                                 _rotate, _sines)\n"]
    parts += [group_source(_NAMES[name], groups.get(name), model, jit) for name in GROUPS]
    parts.append(step_source("_rk4", "rhs", len(model.rhs.x), jit))
    if model.control_rhs is not None and model.step == "rk4":
        parts.append(step_source("_rk4_control", "c_rhs", len(model.control_rhs.x), jit))
    return [*parts, helpers_source(model)]


def disturbance_source(model: SimModel) -> str:
    """``_w(k, e, index, offset, decay, amplitude, sn, levels)``: w_k of the common form
    as a tuple, from e = exp(-rate t), the components' sines sn at t and the index of the
    level in force: the sums of :func:`nlverify.sim.kernel._advance` in its order.

    Where trajectory k's decay row is zero and its rate at least 0, the loop passes
    e = 1.0 without calling exp: e lies in [0, 1], so decay * e and decay * 1.0 are both
    the zero of decay's sign, and the sums are the same to the bit.
    """
    n_w = len(model.w)
    if not n_w:
        return _function("_w(k, e, index, offset, decay, amplitude, sn, levels)",
                         ["return ()"])
    body = [f"v{j} = offset[k, {j}] + decay[k, {j}] * e" for j in range(n_w)]
    body += ["for i in range(sn.shape[0]):",
             *(f"    v{j} += amplitude[k, i, {j}] * sn[i, {j}]" for j in range(n_w)),
             "if levels.shape[1]:", *(f"    v{j} += levels[k, index, {j}]" for j in range(n_w)),
             f"return {_each(n_w, 'v{i}')}"]
    # inlined by numba: a call would pass its six arrays field by field every stage
    return _function("_w(k, e, index, offset, decay, amplitude, sn, levels)", body,
                     _INLINE)


def _module_source(model: SimModel) -> str:
    return "\n\n".join([*model_parts(model), disturbance_source(model), loop_source(model)])


def _version() -> str:
    """What generated code depends on besides the model: numba and the kernel's source."""
    digest = hashlib.sha256(numba.__version__.encode())
    here = Path(__file__).resolve().parent
    for name in ("kernel.py", "specialized.py", "disturbances.py"):
        digest.update((here / name).read_bytes())
    return digest.hexdigest()[:16]


def _folder() -> Path:
    """The cache folder of this numba and kernel version; a temporary one (compiled
    again by every process) when the cache directory cannot be written."""
    folder = cache_dir() / "kernels" / _version()
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = tempfile.NamedTemporaryFile(dir=folder, suffix=".probe")
        probe.close()
    except OSError:
        folder = Path(tempfile.mkdtemp(prefix="nlverify-kernels-"))
    return folder


def _name(source: str) -> str:
    return "m" + hashlib.sha256(source.encode()).hexdigest()[:32]


def is_cached(model: SimModel) -> bool:
    """Whether numba's machine code for the model's kernel is on disk already (asked
    once per model and process: printing the source costs a fraction of a second)."""
    key = model.key()
    if key not in _ON_DISK:
        _ON_DISK[key] = _on_disk(model)
    return _ON_DISK[key]


def _on_disk(model: SimModel) -> bool:
    return source_on_disk(module_source(model))


def source_on_disk(source: str) -> bool:
    """Whether the generated module ``source`` is loaded, or on disk with numba's
    machine code of its ``kernel``."""
    name = _name(source)
    if name in _MODULES:
        return True
    path = cache_dir() / "kernels" / _version() / f"{name}.py"
    folders = [path.parent / "__pycache__"]
    numba_dir = getattr(numba.config, "CACHE_DIR", "")  # NUMBA_CACHE_DIR: numba's cache
    if numba_dir:
        folders.append(Path(numba_dir)
                       / UserProvidedCacheLocator.get_suitable_cache_subpath(str(path)))
    try:
        return path.read_text() == source and any(
            any(folder.glob(f"{name}.kernel-*.nbi")) for folder in folders)
    except OSError:
        return False


def load(model: SimModel) -> Any:
    """The model's specialized ``kernel`` (compiled lazily by numba, or from its cache).

    Raises
    ------
    Unprintable
        When the model cannot be written as numba source.
    """
    return load_source(module_source(model)).kernel


def load_source(source: str) -> ModuleType:
    """The generated module of ``source``, written to the cache folder and imported once
    per process (numba compiles its functions lazily, or loads them from its cache)."""
    name = _name(source)
    if name not in _MODULES:
        folder = _folder()
        path = folder / f"{name}.py"
        if not path.exists() or path.read_text() != source:
            # Written whole then renamed: a concurrent run never imports half a file.
            with tempfile.NamedTemporaryFile("w", dir=folder, suffix=".tmp",
                                             delete=False) as out:
                out.write(source)
            os.replace(out.name, path)
        spec = importlib.util.spec_from_file_location(f"nlverify_kernels.{name}", path)
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = module
        spec.loader.exec_module(module)
        _MODULES[name] = module
    return _MODULES[name]
