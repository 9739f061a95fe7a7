"""The specialized kernel: one numba module generated per model, cached on disk.

The generic kernel (:mod:`nlverify.sim.kernel`) calls the model's functions through
pointers, which numba cannot inline: every right-hand-side evaluation is an opaque call
that returns a tuple, and the step loop around it cannot be optimized across it. Here the
model's expression groups are printed by sympy's Python code printer (after CSE) into the
source of a small module, as functions that write into their output array; the module's
``kernel`` passes them to :func:`nlverify.sim.kernel.trajectory`, which numba then
compiles for these very functions (inlined into the step loop), and runs the trajectories
shared by threads (it releases the GIL).

The source is written only from the sympy expressions the model holds, never from spec
text: symbols become indexed array elements (``_X[0]``), numbers are printed by sympy.
The module lives in a user cache directory (``$NLVERIFY_CACHE_DIR``, else
``$XDG_CACHE_HOME/nlverify``, else ``~/.cache/nlverify``), named by a hash of the model's
expressions, numba's version and the kernel's source, and numba caches its machine code
next to it (``cache=True``): a second run of the same model compiles nothing.
"""

from __future__ import annotations

import hashlib
import importlib.util
import inspect
import os
import sys
import tempfile
from pathlib import Path
from types import ModuleType
from typing import Any

import numba
import sympy as sp
from sympy.printing.codeprinter import PrintMethodNotImplementedError
from sympy.printing.pycode import PythonCodePrinter

from nlverify.model.system import T
from nlverify.sim.model import Group, SimModel

GROUPS = ("rhs", "signals", "measure", "control_rhs", "control_out")
_ARGS = ("_X", "_A", "_W", "_P")
_MODULES: dict[str, ModuleType] = {}
_ON_DISK: dict[str, bool] = {}


class Unprintable(Exception):
    """A model expression the Python code printer cannot write for numba."""


def cache_dir() -> Path:
    """Where generated kernels are kept (outside the installed package)."""
    if os.environ.get("NLVERIFY_CACHE_DIR"):
        return Path(os.environ["NLVERIFY_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "nlverify"


def _printer() -> PythonCodePrinter:
    return PythonCodePrinter({"fully_qualified_modules": True, "inline": True,
                              "allow_unknown_functions": False})


def group_source(name: str, group: Group | None, model: SimModel) -> str:
    """``def name(t, _X, _A, _W, _P, _out)`` writing the group's values into ``_out``.

    Raises
    ------
    Unprintable
        When an expression holds a function the printer does not know.
    """
    time = _printer().doprint(T)
    head = f"@numba.njit(cache=True, inline='always', error_model='numpy')\n" \
           f"def {name}({time}, _X, _A, _W, _P, _out):\n"
    if group is None or not group.exprs:
        return head + "    return None\n"
    bases = [sp.IndexedBase(a) for a in _ARGS]
    index = {s: base[i] for base, symbols in zip(bases, (group.x, group.a, model.w, model.p),
                                                 strict=True) for i, s in enumerate(symbols)}
    exprs = [(sp.Float(e) if e.is_number else e).xreplace(index) for e in group.exprs]
    replacements, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("_c"))
    printer = _printer()
    lines = [f"    {printer.doprint(s)} = {printer.doprint(e)}" for s, e in replacements]
    lines += [f"    _out[{i}] = {printer.doprint(e)}" for i, e in enumerate(reduced)]
    if printer._not_supported or any(m not in ("math",) for m in printer.module_imports):
        raise Unprintable(f"{name}: {sorted(map(str, printer._not_supported))}")
    return head + "\n".join(lines) + "\n"


def step_source(name: str, group: Group | None, model: SimModel) -> str:
    """One RK4 step of a group as ``name(t, h, x, a, w0, wm, w1, p, xt, acc, dx, out)``.

    The same arithmetic as :func:`nlverify.sim.kernel._rk4`, in the same order (so that
    the engines agree to the last bit), with the stages in scalar locals: through arrays
    every store may alias every load, and the step runs at a third of the speed.
    """
    head = f"@numba.njit(cache=True, inline='always', error_model='numpy')\n" \
           f"def {name}(t, h, x, a, w0, wm, w1, p, xt, acc, dx, out):\n"
    n = 0 if group is None else len(group.x)
    if group is None or n == 0:
        return head + "    return None\n"
    names = {"x": len(group.x), "a": len(group.a), "w": len(model.w), "p": len(model.p)}
    symbols = {k: [sp.Symbol(f"_{k}{i}") for i in range(m)] for k, m in names.items()}
    time = sp.Symbol("_t")
    index = dict(zip((T, *group.x, *group.a, *model.w, *model.p),
                     (time, *[s for k in names for s in symbols[k]]), strict=True))
    exprs = [(sp.Float(e) if e.is_number else e).xreplace(index) for e in group.exprs]
    replacements, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("_c"))
    printer = _printer()
    arguments = ", ".join(printer.doprint(s) for s in (time, *index.values())
                          if s is not time)
    body = [f"    {printer.doprint(s)} = {printer.doprint(e)}" for s, e in replacements]
    body.append(f"    return ({', '.join(printer.doprint(e) for e in reduced)},)")
    if printer._not_supported or any(m != "math" for m in printer.module_imports):
        raise Unprintable(f"{name}: {sorted(map(str, printer._not_supported))}")
    f = f"_{name}_f"
    derivative = (f"@numba.njit(cache=True, inline='always', error_model='numpy')\n"
                  f"def {f}(_t, {arguments}):\n" + "\n".join(body) + "\n")
    a = ", ".join(f"a[{i}]" for i in range(names["a"]))
    p = ", ".join(f"p[{i}]" for i in range(names["p"]))

    def call(t: str, x: list[str], w: str) -> str:
        args = [*x, a, *(f"{w}[{j}]" for j in range(names["w"])), p]
        return f"{f}({t}, {', '.join(s for s in args if s)})"

    x = [f"x{i}" for i in range(n)]
    lines = [f"    {', '.join(x)}, = {', '.join(f'x[{i}]' for i in range(n))},",
             f"    k = {call('t', x, 'w0')}"]
    lines += [f"    acc{i} = 1.0 / 6.0 * k[{i}]" for i in range(n)]
    for weight, node, t, w in (("1.0 / 3.0", "0.5", "t + h / 2", "wm"),
                               ("1.0 / 3.0", "0.5", "t + h / 2", "wm"),
                               ("1.0 / 6.0", "1.0", "t + h", "w1")):
        stage = [f"x{i} + {node} * h * k[{i}]" for i in range(n)]
        lines += [f"    k = {call(t, stage, w)}"]
        lines += [f"    acc{i} += {weight} * k[{i}]" for i in range(n)]
    lines += [f"    out[{i}] = x{i} + h * acc{i}" for i in range(n)]
    return derivative + "\n\n" + head + "\n".join(lines) + "\n"


_KERNEL = """
@numba.njit(cache=True, nogil=True)
def kernel(layout, period, fast_index, ctrl_index, lo, hi, x0, P, offset, decay, rate,
           amplitude, frequency, phase, levels, hold, h, samples, substeps, transient,
           threshold, sup_state, sup_y, sup_u, sup_error, final_error, final_state, escape,
           trace, stride):
    for k in range(lo, hi):
        trajectory(layout, period, fast_index, ctrl_index, k, x0, P, offset, decay, rate,
                   amplitude, frequency, phase, levels, hold, h, samples, substeps,
                   transient, threshold, sup_state, sup_y, sup_u, sup_error, final_error,
                   final_state, escape, trace, stride)
"""
_NAMES = {"rhs": "rhs", "signals": "sig", "measure": "measure", "control_rhs": "c_rhs",
          "control_out": "c_out"}


def _without_pointers(function: Any, parameters: str, calls: tuple[str, str] = ("", "")
                      ) -> str:
    """The source of a kernel function with its function arguments made module globals.

    The step loop is written once, in :mod:`nlverify.sim.kernel`: a function argument is
    a pointer numba cannot inline, a global function is compiled into the loop.
    """
    source = inspect.getsource(function.py_func)
    if source.count(parameters) != 1 or not source.startswith("@numba.njit(cache=True"):
        raise Unprintable(f"the kernel's {function.__name__} changed shape")
    return source.replace(parameters, "", 1).replace(*calls)


def _loop_source() -> str:
    from nlverify.sim import kernel  # deferred: the kernel module imports this one

    source = _without_pointers(kernel.trajectory, "rhs: Any, sig: Any, measure: Any, "
                               "c_rhs: Any, c_out: Any, ", ("_rk4(rhs, ", "_rk4("))
    return source.replace("_rk4(c_rhs, ", "_rk4_control(")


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


def _module_source(model: SimModel) -> str:
    groups = model.groups()
    parts = ["# Generated by nlverify from a model's sympy expressions; do not edit.\n"
             "from __future__ import annotations\n\nimport math\nfrom typing import Any\n\n"
             "import numba\nimport numpy as np\n\n"
             "from nlverify.sim.kernel import (LEVEL_EPS, RESYNC, _advance, _disturbance,\n"
             "                                 _fold, _level, _record, _sines)\n"]
    parts += [group_source(_NAMES[name], groups.get(name), model) for name in GROUPS]
    parts += [step_source("_rk4", model.rhs, model),
              step_source("_rk4_control", model.control_rhs, model)]
    return "\n\n".join([*parts, _loop_source(), _KERNEL])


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
    source = module_source(model)
    name = _name(source)
    if name in _MODULES:
        return True
    path = cache_dir() / "kernels" / _version() / f"{name}.py"
    try:
        return path.read_text() == source and any(
            (path.parent / "__pycache__").glob(f"{name}.kernel-*.nbi"))
    except OSError:
        return False


def load(model: SimModel) -> Any:
    """The model's specialized ``kernel`` (compiled lazily by numba, or from its cache).

    Raises
    ------
    Unprintable
        When the model cannot be written as numba source.
    """
    source = module_source(model)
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
    return _MODULES[name].kernel
