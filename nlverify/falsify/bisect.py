"""The smallest falsifying amplitude of a scalar family: a constant bias on a free channel
(the other channels zero) or the initial value d(0) of a generated disturbance.

A batched bisection: each round classifies ``POINTS`` amplitudes of the current interval
at once and keeps the interval between the largest passing and the smallest falsifying
one, until it is shorter than the tolerance. It assumes the falsifying amplitudes form an
interval [a*, max] (true of the report's examples); the answer is the smallest falsifying
amplitude found, within ``tolerance`` above a*, up to the resolution of the
classification (growth or decay rates slower than about ln 2/(E/2) are not resolved).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from nlverify.errors import UsageError
from nlverify.falsify.cases import CaseBatch, initial_states
from nlverify.falsify.classify import Classified, classify
from nlverify.falsify.options import Bisect
from nlverify.falsify.simulate import Simulator
from nlverify.sim.disturbances import constant

POINTS = 16


def amplitude_cases(sim: Simulator, channel: str, values: np.ndarray) -> CaseBatch:
    """Cases with the signed amplitudes ``values`` on ``channel``, everything else zero."""
    loop = sim.system.loop
    found = sim.system.channel(channel)
    if found is None:
        names = ", ".join(c.name for c in sim.system.channels)
        raise UsageError(f"montecarlo bisect: no disturbance channel '{channel}' "
                         f"(channels: {names})")
    values = np.asarray(values, dtype=float)
    w = np.zeros((len(values), len(loop.w)))
    generated = np.zeros((len(values), len(loop.generated_states)))
    if found.generated:
        position = [loop.states[i] for i in loop.generated_states].index(found.symbols[0])
        generated[:, position] = values
    else:
        for s in found.symbols:
            w[:, loop.w.index(s)] = values
    return CaseBatch("bisect", constant(w), initial_states(loop, generated),
                     np.arange(len(values)))


def _maximum(sim: Simulator, options: Bisect) -> float:
    found = sim.system.channel(options.channel)
    if found is None:
        amplitude_cases(sim, options.channel, np.zeros(0))  # raises the message
        raise AssertionError
    if options.max_amplitude is not None:
        return options.max_amplitude
    top = found.initial_bound if found.generated else max(found.bound, default=0.0)
    if top <= 0:
        raise UsageError(f"montecarlo bisect: channel '{options.channel}' is absent (bound 0);"
                         " give bisect.max_amplitude")
    return float(top)


def bisect(sim: Simulator, options: Bisect) -> list[dict[str, Any]]:
    """One answer per sign: the threshold, the bracket and the falsifying case."""
    top = _maximum(sim, options)
    signs = {"negative": [-1.0], "positive": [1.0], "both": [-1.0, 1.0]}[options.sign]
    answers = []
    for sign in signs:
        lo, hi = 0.0, top
        grid = np.linspace(lo, hi, POINTS + 1)[1:]
        found: tuple[Classified, int] | None = None
        rounds = 0
        while True:
            rounds += 1
            cases = amplitude_cases(sim, options.channel, sign * grid)
            judged = classify(sim, cases, sim.run(cases))
            failing = np.flatnonzero(judged.failed if options.criterion == "any" else
                                     np.isin(judged.kind, ("escape", "unbounded")))
            if failing.size == 0:
                lo = float(grid[-1])
                break
            j = int(failing[0])
            hi = float(grid[j])
            lo = float(grid[j - 1]) if j > 0 else lo
            found = (judged, j)
            if hi - lo <= options.tolerance:
                break
            grid = np.linspace(lo, hi, POINTS + 1)[1:]
        answer: dict[str, Any] = {"channel": options.channel, "sign": "+" if sign > 0 else "-",
                                  "max_amplitude": top, "tolerance": options.tolerance,
                                  "rounds": rounds}
        if found is None:
            answer |= {"threshold": None, "passing_up_to": sign * top}
        else:
            judged, j = found
            answer |= {"threshold": sign * hi, "passing": sign * lo,
                       "kind": str(judged.kind[j]), "reason": judged.reason[j],
                       "case": judged.record(j)}
        answers.append(answer)
    return answers
