"""Classify trajectories as bounded, unbounded, finite escape, or a tracking violation.

A fixed run to a threshold mistakes slow divergence for boundedness (Example 11 with a
constant sensor bias just below −0.5 grows like e^(εt), at −0.5 linearly). The rules, with
B the state bound, T the horizon and E = extend·T:

* **escape**: |x| reaches B within T, and the growth is faster than exponential: the time
  from B to B^(3/2) is at most a quarter of the time from B^(1/2) to B (for exponential
  growth the two are equal; for x' = x^2 the second is 10^3 times shorter).
* **unbounded**: |x| reaches B without that acceleration (exponential growth, rate
  ln(B^(1/2))/(t(B) − t(B^(1/2)))), or, in runs extended to E/2 and E, |x| reaches B (then
  the same acceleration test tells a finite escape after a slow passage from growth) or
  the sup norm keeps growing: s_E ≥ growth_ratio·s_(E/2) with s = sup|x| for a constant
  disturbance (scale-free: x' = εx + b gives e^(εE/2) + 1 ≥ 2 however small b is) and
  s = 1 + sup|x| for a time-varying one, over [0, E] to [0, 2E] as well (linear growth
  gives ratios near 2, a bounded trajectory near 1, a slow stable loop levels off),
  unless (constant disturbances, constant reference) the trajectory
  settles on an equilibrium x* with a Hurwitz Jacobian: within
  equilibrium_tolerance·(1 + |x*|) of it at E, or its distance to x* shrinking from E/2 to
  E at no less than half the rate a of the slowest mode of the linearization (or
  halving), which resolves decays a ≥ 0.02/(E/2).
* **domain**: a state became non-finite because an expression left its domain (sqrt or
  log of a negative number, a division through zero; :mod:`nlverify.sim.domain`), at
  the time, from the last finite state and in the expression stated -- not an escape.
* **tracking**: bounded, but sup |r − y| over the final window [T − W, T] (``final``) or
  after the transient (``sup``) exceeds its bound. A ``final`` violation whose error is
  still shrinking at T (its sup over [T − W, T] below SHRINKING times that over
  [T − 2W, T − W]) says so: a longer horizon may meet the bound.

Only the ``candidates`` worst non-constant cases, and constant ones not yet settled at T,
get the extended run; the others are judged on [0, T].
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from nlverify.falsify.cases import CaseBatch
from nlverify.falsify.equilibria import newton_equilibria, settles
from nlverify.falsify.simulate import Outcomes, Simulator, margin
from nlverify.model.system import T

KINDS = ("escape", "domain", "unbounded", "tracking", "bounded")
SHRINKING = 0.9  # window sup ratio below which the tracking error counts as shrinking


@dataclasses.dataclass(frozen=True)
class Classified:
    """Per case: the kind (one of KINDS), a growth rate (1/s, NaN if none) and why."""

    cases: CaseBatch
    outcomes: Outcomes
    margin: np.ndarray
    kind: np.ndarray  # str
    growth_rate: np.ndarray
    reason: list[str]
    horizon: np.ndarray  # where the divergence showed only in an extended run: its end

    def record(self, k: int) -> dict[str, Any]:
        """Case k as stored: the case, its kind and (judged on an extended run) the
        horizon that the stored metrics are re-simulated to, so that they show the
        escape time the verdict rests on."""
        extra = {"horizon": float(self.horizon[k])} if np.isfinite(self.horizon[k]) else {}
        return self.cases.record(k) | {"kind": str(self.kind[k])} | extra

    @property
    def failed(self) -> np.ndarray:
        return self.kind != "bounded"

    def order(self) -> np.ndarray:
        """Worst first: escapes and domain exits (earliest first), unbounded (fastest
        growth first),
        tracking violations and bounded cases (largest margin first)."""
        rank = np.array([KINDS.index(k) for k in self.kind])
        esc = np.nan_to_num(self.outcomes.escape_time, nan=np.inf)
        growth = -np.nan_to_num(self.growth_rate, nan=0.0)
        return np.lexsort((-self.margin, growth, np.where(rank <= 1, esc, 0.0), rank))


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
    seen = np.full(n, np.nan)
    score = margin(base, o)
    horizon = base.horizon

    for k in np.flatnonzero(base.left_domain):
        kind[k], reason[k] = "domain", str(base.domain[k])
    gone = np.flatnonzero(base.diverged & ~base.left_domain)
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
            _extended(sim, cases.select(chosen), base, chosen, steady, kind, growth, reason,
                      seen)

    if o.tracking is not None:
        for k in np.flatnonzero(kind == "bounded"):
            violated = _tracking_violation(sim, base, int(k))
            if violated:
                kind[k], reason[k] = "tracking", violated
        _shrinking(sim, cases, base, kind, reason)
    return Classified(cases, base, score, kind, growth, reason, seen)


def _escapes(sim: Simulator, sub: CaseBatch, base: Outcomes, rows: np.ndarray,
             kind: np.ndarray, growth: np.ndarray, reason: list[str]) -> None:
    found = _acceleration(sim, sub, base.escape_time[rows], base.horizon, base.threshold)
    for k, (escaped, rate, text) in zip(rows, found, strict=True):
        kind[k] = "escape" if escaped else "unbounded"
        growth[k] = np.nan if escaped else rate
        reason[k] = text


def _acceleration(sim: Simulator, sub: CaseBatch, t_b: np.ndarray, horizon: float,
                  B: float) -> list[tuple[bool, float, str]]:
    """Finite escape or exponential growth, for cases reaching B at t_b ≤ ``horizon``.

    With t_q, t_a, t_c the times |x| reaches B^(1/4), B^(1/2), B^(3/2): exponential growth
    takes the three stretches in the ratio 1 : 2 : 2; a finite escape shrinks them. It is
    an escape when B to B^(3/2) takes at most a quarter of the time from B^(1/2) to B, or
    B^(1/2) to B at most a quarter of the time from B^(1/4) to B^(1/2): the second test
    sees an escape that passes B^(1/2) to B within one or two steps of the engine (after
    a slow passage, say), where the first cannot resolve the times.
    Per case: (escape?, the exponential rate between B^(1/2) and B, the reason).
    """
    t_q = sim.run(sub, horizon, B ** 0.25).escape_time
    t_a = sim.run(sub, horizon, math.sqrt(B)).escape_time
    later = float(min(sim.options.extend * horizon,
                      horizon + 4.0 * float(np.nanmax(t_b - t_a, initial=0.0)) + 1.0))
    t_c = sim.run(sub, max(later, horizon), B ** 1.5).escape_time
    out = []
    for j in range(len(sub)):
        before, first, second = t_a[j] - t_q[j], t_b[j] - t_a[j], t_c[j] - t_b[j]
        rate = math.log(math.sqrt(B)) / first if first > 0 else math.inf
        if np.isfinite(t_c[j]) and second <= 0.25 * first + 1e-12:
            out.append((True, rate, f"finite escape: |x| reaches {B:.0e} at t = "
                        f"{t_b[j]:.4g} and {B ** 1.5:.0e} {second:.2g} s later (faster "
                        "than exponential)"))
        elif before > 0 and first <= 0.25 * before:
            speedup = before / max(first, 1e-300)
            out.append((True, rate, f"finite escape: |x| reaches {B ** 0.5:.0e} at t = "
                        f"{t_a[j]:.4g} and {B:.0e} {first:.2g} s later, {speedup:.3g} "
                        f"times faster than from {B ** 0.25:.0e} (faster than "
                        "exponential)"))
        else:
            out.append((False, rate, f"unbounded: |x| reaches {B:.0e} at t = {t_b[j]:.4g}, "
                        f"growing exponentially at about {rate:.3g}/s"))
    return out


def _extended(sim: Simulator, sub: CaseBatch, base: Outcomes, rows: np.ndarray,
              steady: np.ndarray, kind: np.ndarray, growth: np.ndarray,
              reason: list[str], seen: np.ndarray) -> None:
    o = sim.options
    E = o.extend * base.horizon
    half, ext = sim.run(sub, E / 2), sim.run(sub, E)
    loop = sim.system.loop
    settle = np.zeros(len(rows), dtype=bool)
    away = np.full(len(rows), np.nan)  # rate of moving away from the equilibrium found
    const = np.flatnonzero(steady[rows] & ~ext.diverged)
    if const.size:
        w = sub.evaluate(0.0)[const]
        eq = newton_equilibria(loop, E, ext.final_state[const], w)
        settle[const] = settles(eq, half.final_state[const], ext.final_state[const],
                                o.equilibrium_tolerance, E / 2)
        with np.errstate(all="ignore"):  # NaN where Newton found no equilibrium
            d_mid = np.abs(half.final_state[const] - eq.x).max(axis=1)
            d_end = np.abs(ext.final_state[const] - eq.x).max(axis=1)
            away[const] = np.where(d_end > d_mid, np.log(d_end / d_mid) / (E / 2), np.nan)
    for exited in np.flatnonzero(ext.left_domain).tolist():
        row = int(rows[exited])
        kind[row], seen[row] = "domain", E
        reason[row] = (f"below {ext.threshold:.0e} on [0, {base.horizon:g}]; then "
                       f"{ext.domain[exited]}")
    late = np.flatnonzero(ext.diverged & ~ext.left_domain)
    if late.size:  # diverged after T: a finite escape after a slow passage, or growth
        found = _acceleration(sim, sub.select(late), ext.escape_time[late], E,
                              ext.threshold)
        for k, (escaped, rate, text) in zip(rows[late], found, strict=True):
            kind[k] = "escape" if escaped else "unbounded"
            growth[k] = np.nan if escaped else rate
            seen[k] = E
            reason[k] = f"below {ext.threshold:.0e} on [0, {base.horizon:g}]; then {text}"
    for j, k in enumerate(rows):
        s_t, s_h, s_e = base.sup_state[k], half.sup_state[j], ext.sup_state[j]
        # The growth test: with a constant disturbance the loop is autonomous and any
        # growth of sup|x| that is not a settling is divergence, at any amplitude
        # (x' = εx + b grows by e^(εE/2) + 1 ≥ 2 from [0, E/2] to [0, E] however small
        # b is); an offset of 1 would hide small amplitudes. A time-varying disturbance
        # keeps the offset 1: its sup rises by chance as signals line up.
        offset = 0.0 if steady[k] else 1.0
        if ext.diverged[j]:
            continue
        if settle[j]:
            reason[k] = f"settles on a stable equilibrium by t = {E:g}"
        elif s_e > s_h and offset + s_e >= o.growth_ratio * (offset + s_h):
            grows = (f"unbounded: sup|x| grows from {s_h:.4g} on [0, {E / 2:g}] to "
                     f"{s_e:.4g} on [0, {E:g}]")
            if np.isfinite(away[j]):  # exact for a linear loop: |x - x*| ~ e^(a t)
                rate = float(away[j])
                reason[k] = (f"{grows}, moving away from the unstable equilibrium at "
                             f"{rate:.3g}/s")
            else:
                rate = math.log((offset + s_e) / max(offset + s_h, 1e-300)) / (E / 2)
                reason[k] = f"{grows} (rate about {rate:.3g}/s)" + (
                    ", no stable equilibrium approached" if steady[k] else "")
            kind[k], growth[k] = "unbounded", rate
        else:
            reason[k] = (f"bounded: sup|x| {s_t:.4g} on [0, {base.horizon:g}], {s_h:.4g} on "
                         f"[0, {E / 2:g}], {s_e:.4g} on [0, {E:g}]")
    # A time-varying disturbance on a slow but stable loop raises sup|x| for a while
    # (x' = -0.02 x + w: 14 on [0, 50], 22 on [0, 100], then levelling off): its growth
    # must go on over [E, 2E] as well before it counts.
    rising = np.flatnonzero(~steady[rows] & ~ext.diverged & (kind[rows] == "unbounded"))
    if rising.size:
        again = sim.run(sub.select(rising), 2 * E)
        for i, j in enumerate(rising.tolist()):
            k, s_e, s_2 = int(rows[j]), ext.sup_state[j], again.sup_state[i]
            if again.diverged[i]:
                reason[k] += (f"; |x| reaches {again.threshold:.0e} at "
                              f"t = {again.escape_time[i]:.4g}")
            elif 1.0 + s_2 >= o.growth_ratio * (1.0 + s_e):
                reason[k] += f", {s_2:.4g} on [0, {2 * E:g}]"
            else:
                kind[k], growth[k] = "bounded", np.nan
                reason[k] = (f"bounded: sup|x| {half.sup_state[j]:.4g} on [0, {E / 2:g}], "
                             f"{s_e:.4g} on [0, {E:g}], levelling off at {s_2:.4g} on "
                             f"[0, {2 * E:g}]")


def _tracking_violation(sim: Simulator, base: Outcomes, k: int) -> str:
    tracking, window = sim.options.tracking, sim.window
    assert tracking is not None
    if tracking.final is not None and window is not None and \
            base.window_error[k] >= tracking.final:
        start = max(0.0, base.horizon - window)
        return (f"sup |r - y| over [{start:g}, {base.horizon:g}] = "
                f"{base.window_error[k]:.4g} >= {tracking.final:g}")
    if tracking.sup is not None and base.sup_error[k] >= tracking.sup:
        return f"sup |r - y| after the transient = {base.sup_error[k]:.4g} >= {tracking.sup:g}"
    return ""


def _shrinking(sim: Simulator, cases: CaseBatch, base: Outcomes, kind: np.ndarray,
               reason: list[str]) -> None:
    """Say of the final-window violations whose error still shrinks at T that it does."""
    window = sim.window
    tracking = sim.options.tracking
    if window is None or tracking is None or tracking.final is None or \
            base.horizon < 2 * window:
        return
    rows = np.flatnonzero((kind == "tracking") & (base.window_error >= tracking.final))
    if not rows.size:
        return
    before = sim.run(cases.select(rows), base.horizon - window).window_error
    for k, earlier in zip(rows, before, strict=True):
        if base.window_error[k] < SHRINKING * earlier:
            reason[k] += (f"; the error is still shrinking at T (sup {earlier:.4g} over "
                          f"[{base.horizon - 2 * window:g}, {base.horizon - window:g}]): a "
                          "longer horizon may meet the bound")
