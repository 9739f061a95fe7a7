"""Trajectories that leave the model's domain, told apart from escapes.

A state that becomes non-finite is not always large: sqrt or log of a negative number,
or a division through zero, turn a small state into NaN (or inf) in one step, and a NaN
crosses every escape threshold at once. For every trajectory an engine reports as
escaped, the failing step is replayed from the last state below the threshold with the
numpy engine's arithmetic (:mod:`nlverify.sim.vectorized`), each group evaluated as it
comes; the first evaluation that is not finite from finite arguments is located in its
expression tree, node by node, at the innermost node whose arguments are finite and
whose value is not. That node says what happened:

* a **domain** fault: NaN from finite arguments (sqrt, a fractional power or log of a
  negative number, 0/0), or inf from a division through zero or log 0;
* an **overflow**: inf from finite arguments otherwise (exp, a power, a product growing
  out of range) -- growth, which stays an escape.

Only a domain fault makes the trajectory "left the model's domain"; its time is the
engine's escape time, its last finite state the last state below the threshold. The
replay is deterministic, so a stored case replays to the same classification.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from typing import Any

import numpy as np
import sympy as sp

from nlverify.memo import ByIdentity
from nlverify.model.system import T
from nlverify.sim import vectorized
from nlverify.sim.compiled_model import Group, SimModel
from nlverify.sim.disturbances import DisturbanceBatch
from nlverify.sim.stepping import Grid, Metrics

Runner = Callable[..., tuple[Metrics, Any]]
_GROUPS = {"rhs": "x'", "signals": "a loop signal (y, u, r)", "measure": "a measured output",
           "control_rhs": "the controller's update", "control_out": "the controller output"}


@dataclasses.dataclass(frozen=True)
class Fault:
    """The first non-finite evaluation: the group, which expression of it, the innermost
    failing node and its argument values, and whether it is a domain fault."""

    group: str
    equation: str
    node: str
    arguments: tuple[float, ...]
    domain: bool
    what: str
    time: float

    def describe(self) -> str:
        args = ", ".join(f"{v:.4g}" for v in self.arguments)
        return (f"{self.what} in {self.node} (argument {args}) of {self.equation}, "
                f"evaluated at t = {self.time:.6g}")


@dataclasses.dataclass(frozen=True)
class DomainExit:
    """A trajectory that left the model's domain: when, from where, and why."""

    time: float
    last_state: dict[str, float]
    fault: Fault

    def describe(self) -> str:
        state = ", ".join(f"{k} = {v:.6g}" for k, v in self.last_state.items())
        return (f"left the model's domain at t = {self.time:.6g}: {self.fault.describe()}; "
                f"last finite state {state}")


class _Found(Exception):
    def __init__(self, fault: Fault) -> None:
        self.fault = fault


@functools.lru_cache(maxsize=256)
def _operation(func: Any, arity: int) -> Callable[..., Any]:
    """A node's operation on numeric arguments (the numpy printer's form of it)."""
    dummies = sp.symbols(f"_a0:{arity}")
    operation: Callable[..., Any] = sp.lambdify(dummies, func(*dummies), modules="numpy")
    return operation


def _what(node: sp.Basic, args: list[float], value: float) -> tuple[bool, str]:
    """(domain fault?, in words) for a node whose finite arguments gave a non-finite value."""
    if isinstance(node, sp.Pow):
        base, exponent = args
        if base == 0 and exponent < 0:
            return True, "division through zero"
        if base < 0 and exponent != int(exponent):
            return True, ("sqrt of a negative number" if exponent == 0.5 else
                          "a fractional power of a negative number")
    if isinstance(node, sp.log):
        return True, "log of a number <= 0"
    if math.isnan(value):
        return True, "an undefined operation"
    return False, "overflow"


def locate(group: Group, model: SimModel, name: str, labels: tuple[str, ...],
           values: dict[sp.Symbol, float]) -> Fault | None:
    """The first non-finite node of the group's expressions at the given symbol values."""
    with np.errstate(all="ignore"):
        for index, expr in enumerate(group.exprs):
            found = _first_failure(expr, values)
            if found is not None:
                node, args, value = found
                domain, what = _what(node, args, value)
                if isinstance(node, sp.Pow):  # the base is what left the domain
                    args = args[:1]
                label = labels[index] if index < len(labels) else _GROUPS[name]
                return Fault(name, f"{label} = {sp.sstr(expr)}", sp.sstr(node), tuple(args),
                             domain, what, float(values[T]))
    return None


def _first_failure(expr: sp.Basic, values: dict[sp.Symbol, float]
                   ) -> tuple[sp.Basic, list[float], float] | None:
    """Post-order: the innermost node with finite arguments and a non-finite value."""
    cache: dict[sp.Basic, float] = {}
    failure: list[tuple[sp.Basic, list[float], float]] = []

    def value(node: sp.Basic) -> float:
        if node in cache:
            return cache[node]
        if node.is_Symbol:
            result = float(values[node])
        elif node.is_number:
            result = float(node)
        else:
            args = [value(a) for a in node.args]
            # numpy scalars: a Python float's negative ** 0.5 would be complex, not NaN
            result = float(_operation(node.func, len(args))(*map(np.float64, args)))
            if not math.isfinite(result) and all(math.isfinite(a) for a in args) and \
                    not failure:
                failure.append((node, args, result))
        cache[node] = result
        return result

    value(expr)
    return failure[0] if failure else None


def _checked(name: str, group: Group, model: SimModel, labels: tuple[str, ...],
             plain: vectorized.GroupFunction) -> vectorized.GroupFunction:
    """The numpy group function, raising _Found at its first non-finite evaluation."""
    symbols = [T, *group.x, *group.a, *model.w, *model.p]

    def f(t: Any, x: np.ndarray, a: np.ndarray, w: np.ndarray, p: np.ndarray) -> np.ndarray:
        out = plain(t, x, a, w, p)
        if np.all(np.isfinite(out)):
            return out
        inputs = np.concatenate([np.atleast_1d(np.asarray(t, dtype=float)).ravel()[:1],
                                 x.ravel(), a.ravel(), w.ravel(), p.ravel()])
        if np.all(np.isfinite(inputs)):
            fault = locate(group, model, name, labels, dict(zip(symbols, inputs,
                                                                strict=True)))
            if fault is not None:
                raise _Found(fault)
        return out

    return f


@ByIdentity  # once per model: a batch replays every escaped trajectory
def _functions(model: SimModel) -> dict[str, vectorized.GroupFunction]:
    plain = vectorized.functions(model)
    fast = tuple(model.state_names[i] for i in model.fast_index)
    ctrl = tuple(model.state_names[i] for i in model.control_index)
    labels = {"rhs": tuple(f"{s}'" for s in fast),
              "control_rhs": tuple(f"{s}'" if model.step != "map" else f"{s}[k+1]"
                                   for s in ctrl)}
    return {name: _checked(name, g, model, labels.get(name, ()), plain[name])
            for name, g in model.groups().items()}


def _replay(model: SimModel, disturbance: DisturbanceBatch, p: np.ndarray, grid: Grid,
            t0: float, x: np.ndarray, steps: int) -> Fault | None:
    """Replay ``steps`` plant steps from (t0, x) (a sampled loop: from a sample start, with
    the controller's update at every sample); the first fault, if any."""
    fns = _functions(model)
    fast, ctrl = model.fast_index, model.control_index
    xs, xc = x[None, fast], x[None, ctrl]
    held = np.zeros((1, model.n_u if model.mode == "sampled" else 0))
    h, sub = grid.h, grid.substeps
    try:
        with np.errstate(all="ignore"):
            for j in range(steps):
                t = t0 + j * h
                if model.mode == "sampled" and j % sub == 0:
                    w = disturbance.evaluate(t)
                    yh = fns["measure"](t, xs, held, w, p)
                    held = fns["control_out"](t, xc, yh, w, p)
                    xc_next = vectorized.control_step(fns, model, t, xc, yh, w, p)
                xs = vectorized.plant_step(fns["rhs"], disturbance, t, h, xs, held, p)
                fns["signals"](t + h, xs, held, disturbance.evaluate(t + h), p)
                if model.mode == "sampled" and j % sub == sub - 1:
                    xc = xc_next
    except _Found as found:
        return found.fault
    return None


def domain_exits(runner: Runner, model: SimModel, grid: Grid, disturbance: DisturbanceBatch,
                 x0: np.ndarray, p: np.ndarray, metrics: Metrics
                 ) -> dict[int, DomainExit]:
    """The escaped trajectories of a batch that left the model's domain, by index.

    A continuous loop's failing step is replayed from the last state below the threshold
    (the engines stop there); a sampled loop's failing sample and the next from the
    sample's start, which the same runner computes exactly by stopping the grid there
    (the engines date a fault of the controller's update at either end of its sample).
    """
    exits: dict[int, DomainExit] = {}
    h = grid.h
    for k in np.flatnonzero(~np.isnan(metrics.escape_time)):
        t_e = float(metrics.escape_time[k])
        if t_e <= 0:
            continue
        one = disturbance.select([int(k)])
        if model.mode == "sampled":
            sample = max(0, math.ceil(t_e / (grid.substeps * h) - 1e-9) - 1)
            t0 = sample * grid.substeps * h
            if sample == 0:
                start = np.asarray(x0[k], dtype=float)
            else:
                stop = dataclasses.replace(grid, samples=sample)
                ran, _ = runner(model, one, x0[k:k + 1], p[k:k + 1], stop, False)
                start = ran.final_state[0]
            steps = 2 * grid.substeps
        else:
            last = max(0, math.ceil(t_e / h - 1e-9) - 1)
            t0, start = last * h, metrics.final_state[k]
            steps = max(1, math.ceil((t_e - t0) / h - 1e-9))
        fault = _replay(model, one, p[k:k + 1], grid, t0, np.asarray(start, dtype=float),
                        steps)
        if fault is not None and fault.domain:
            last_state = dict(zip(model.state_names, map(float, metrics.final_state[k]),
                                  strict=True))
            exits[int(k)] = DomainExit(t_e, last_state, fault)
    return exits
