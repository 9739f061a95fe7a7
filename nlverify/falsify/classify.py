"""Classify trajectories as bounded, unbounded, finite escape, or a tracking violation.

A fixed run to a threshold mistakes slow divergence for boundedness (Example 11 with a
constant sensor bias just below −0.5 grows like e^(εt), at −0.5 linearly). The rules, with
B the state bound, T the horizon and E = extend·T:

* **escape**: |x| reaches B within T, and the growth is faster than exponential: the time
  from B to B^(3/2) is at most a quarter of the time from B^(1/2) to B (for exponential
  growth the two are equal; for x' = x^2 the second is 10^3 times shorter).
* **unbounded**: |x| reaches B without that acceleration (exponential growth, rate
  ln(B^(1/2))/(t(B) − t(B^(1/2)))), or, in runs extended to E/2 and E, |x| reaches B or
  the sup norm keeps growing: 1 + sup_[0,E]|x| ≥ growth_ratio·(1 + sup_[0,E/2]|x|) (linear
  growth gives a ratio near 2, a bounded trajectory near 1), unless (constant
  disturbances, constant reference) the trajectory settles on an equilibrium x* with a
  Hurwitz Jacobian: within equilibrium_tolerance·(1 + |x*|) of it at E, or at half its
  distance at E/2.
* **tracking**: bounded, but |r(T) − y(T)| or sup |r − y| (after the transient) exceeds
  its bound.

Only the ``candidates`` worst non-constant cases, and constant ones not yet settled at T,
get the extended run; the others are judged on [0, T].
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from nlverify.falsify.cases import CaseBatch
from nlverify.falsify.equilibria import newton_equilibria, settles
from nlverify.falsify.simulate import Outcomes, Simulator, margin
from nlverify.model.system import T

KINDS = ("escape", "unbounded", "tracking", "bounded")


@dataclasses.dataclass(frozen=True)
class Classified:
    """Per case: the kind (one of KINDS), a growth rate (1/s, NaN if none) and why."""

    cases: CaseBatch
    outcomes: Outcomes
    margin: np.ndarray
    kind: np.ndarray  # str
    growth_rate: np.ndarray
    reason: list[str]

    @property
    def failed(self) -> np.ndarray:
        return self.kind != "bounded"

    def order(self) -> np.ndarray:
        """Worst first: escapes (earliest first), unbounded (fastest growth first),
        tracking violations and bounded cases (largest margin first)."""
        rank = np.array([KINDS.index(k) for k in self.kind])
        esc = np.nan_to_num(self.outcomes.escape_time, nan=np.inf)
        growth = -np.nan_to_num(self.growth_rate, nan=0.0)
        return np.lexsort((-self.margin, growth, np.where(rank == 0, esc, 0.0), rank))


def constant_signals(cases: CaseBatch, horizon: float) -> np.ndarray:
    """Which cases have a disturbance constant in time (compared at a few instants)."""
    first = cases.evaluate(0.0)
    same = np.ones(len(cases), dtype=bool)
    for t in (0.37 * horizon, horizon, 3.1 * horizon):
        same &= np.all(cases.evaluate(t) == first, axis=1)
    return same


def classify(sim: Simulator, cases: CaseBatch, base: Outcomes) -> Classified:
    """Classify every case of a run ``base`` of ``cases`` (see the module docstring)."""
    o = sim.options
    n = len(cases)
    kind = np.full(n, "bounded", dtype=object)
    growth = np.full(n, np.nan)
    reason = ["bounded on [0, T]"] * n
    score = margin(base, o)
    horizon = base.horizon

    gone = np.flatnonzero(base.diverged)
    if gone.size:
        _escapes(sim, cases.select(gone), base, gone, kind, growth, reason)

    loop = sim.system.loop
    autonomous = not any(e.has(T) for e in loop.rhs)
    steady = constant_signals(cases, horizon) & autonomous
    alive = np.flatnonzero(~base.diverged)
    settled = np.zeros(n, dtype=bool)
    if alive.size and autonomous:
        const = alive[steady[alive]]
        if const.size:
            w = cases.evaluate(0.0)[const]
            eq = newton_equilibria(loop, horizon, base.final_state[const], w)
            size = 1.0 + np.abs(eq.x).max(axis=1)
            with np.errstate(invalid="ignore"):
                near = np.abs(base.final_state[const] - eq.x).max(axis=1) <= (
                    o.equilibrium_tolerance * size)
            settled[const[eq.stable & near]] = True
            for k in const[eq.stable & near]:
                reason[k] = "settles on a stable equilibrium within T"
    pending = alive[~settled[alive]]
    if pending.size:
        worst = pending[np.argsort(-score[pending], kind="stable")]
        chosen = np.concatenate([worst[steady[worst]][: 4 * o.candidates],
                                 worst[~steady[worst]][: o.candidates]])
        if chosen.size:
            _extended(sim, cases.select(chosen), base, chosen, steady, kind, growth, reason)

    if o.tracking is not None:
        for k in np.flatnonzero(kind == "bounded"):
            violated = _tracking_violation(base, int(k), o.tracking.final, o.tracking.sup)
            if violated:
                kind[k], reason[k] = "tracking", violated
    return Classified(cases, base, score, kind, growth, reason)


def _escapes(sim: Simulator, sub: CaseBatch, base: Outcomes, rows: np.ndarray,
             kind: np.ndarray, growth: np.ndarray, reason: list[str]) -> None:
    B = base.threshold
    low = sim.run(sub, base.horizon, math.sqrt(B))
    t_a, t_b = low.escape_time, base.escape_time[rows]
    later = float(min(sim.options.extend * base.horizon,
                      base.horizon + 4.0 * float(np.nanmax(t_b - t_a, initial=0.0)) + 1.0))
    high = sim.run(sub, max(later, base.horizon), B ** 1.5)
    t_c = high.escape_time
    for j, k in enumerate(rows):
        first, second = t_b[j] - t_a[j], t_c[j] - t_b[j]
        rate = math.log(math.sqrt(B)) / first if first > 0 else math.inf
        if np.isfinite(t_c[j]) and second <= 0.25 * first + 1e-12:
            kind[k] = "escape"
            reason[k] = (f"finite escape: |x| reaches {B:.0e} at t = {t_b[j]:.4g} and "
                         f"{B ** 1.5:.0e} {second:.2g} s later (faster than exponential)")
        else:
            kind[k] = "unbounded"
            growth[k] = rate
            reason[k] = (f"unbounded: |x| reaches {B:.0e} at t = {t_b[j]:.4g}, growing "
                         f"exponentially at about {rate:.3g}/s")


def _extended(sim: Simulator, sub: CaseBatch, base: Outcomes, rows: np.ndarray,
              steady: np.ndarray, kind: np.ndarray, growth: np.ndarray,
              reason: list[str]) -> None:
    o = sim.options
    E = o.extend * base.horizon
    half, ext = sim.run(sub, E / 2), sim.run(sub, E)
    loop = sim.system.loop
    settle = np.zeros(len(rows), dtype=bool)
    const = np.flatnonzero(steady[rows] & ~ext.diverged)
    if const.size:
        w = sub.evaluate(0.0)[const]
        eq = newton_equilibria(loop, E, ext.final_state[const], w)
        settle[const] = settles(eq, half.final_state[const], ext.final_state[const],
                                o.equilibrium_tolerance)
    for j, k in enumerate(rows):
        s_t, s_h, s_e = base.sup_state[k], half.sup_state[j], ext.sup_state[j]
        if ext.diverged[j]:
            rate = math.log((1 + ext.threshold) / (1 + s_t)) / max(ext.escape_time[j]
                                                                    - base.horizon, 1e-12)
            kind[k], growth[k] = "unbounded", rate
            reason[k] = (f"unbounded: bounded on [0, {base.horizon:g}] but |x| reaches "
                         f"{ext.threshold:.0e} at t = {ext.escape_time[j]:.4g}")
        elif settle[j]:
            reason[k] = f"settles on a stable equilibrium by t = {E:g}"
        elif 1 + s_e >= o.growth_ratio * (1 + s_h):
            rate = math.log((1 + s_e) / (1 + s_h)) / (E / 2)
            kind[k], growth[k] = "unbounded", rate
            reason[k] = (f"unbounded: sup|x| grows from {s_h:.4g} on [0, {E / 2:g}] to "
                         f"{s_e:.4g} on [0, {E:g}] (rate about {rate:.3g}/s), no stable "
                         "equilibrium reached")
        else:
            reason[k] = (f"bounded: sup|x| {s_t:.4g} on [0, {base.horizon:g}], {s_h:.4g} on "
                         f"[0, {E / 2:g}], {s_e:.4g} on [0, {E:g}]")


def _tracking_violation(base: Outcomes, k: int, final: float | None, sup: float | None
                        ) -> str:
    if final is not None and abs(base.final_error[k]) >= final:
        return f"|r(T) - y(T)| = {abs(base.final_error[k]):.4g} >= {final:g}"
    if sup is not None and base.sup_error[k] >= sup:
        return f"sup |r - y| after the transient = {base.sup_error[k]:.4g} >= {sup:g}"
    return ""
