"""Classify trajectories as bounded, unbounded, finite escape, a tracking violation or
undecided.

A fixed run to a threshold mistakes slow divergence for boundedness (Example 11 with a
constant sensor bias just below −0.5 grows like e^(εt), at −0.5 linearly), and a growth
test on a fixed extension mistakes a slow transient for divergence (a stable loop with a
pole at −0.01 still rises at t = 100). The rules, with B the state bound, T the horizon:

* **linear loops**: when the whole simulated loop is continuous, linear time-invariant
  and its poles are proved stable (exact Routh test), every trajectory is bounded, and
  the ℓ₁ bound on y and x (:func:`linear_bound`) is what decides: no case is
  ``unbounded`` or an ``escape``. A simulation that exceeds the bound contradicts the
  proof (the engine's step is too coarse): ``undecided``, saying so.
* **escape**: |x| reaches B within T, and the growth is faster than exponential: the time
  from B to B^(3/2) is at most a quarter of the time from B^(1/2) to B (for exponential
  growth the two are equal; for x' = x^2 the second is 10^3 times shorter).
* **unbounded**: |x| reaches B without that acceleration (exponential growth, rate
  ln(B^(1/2))/(t(B) − t(B^(1/2)))), or, in runs extended to E/4, E/2 and E, |x| reaches B
  (then the same acceleration test tells a finite escape after a slow passage from
  growth), or the sup norm grows by the growth ratio from [0, E/2] to [0, E] (σ =
  sup|x| for a constant disturbance, which is scale-free: x' = εx + b grows however
  small b is; σ = 1 + sup|x| for a time-varying one, whose sup rises by chance as
  signals line up: σ_E ≥ growth_ratio·σ_(E/2)) and the growth is *sustained*: with
  ℓ₁, ℓ₂ the growth of ln sup|x| over [E/4, E/2] and [E/2, E] (of ln |x − x*| where
  the trajectory keeps leaving an unstable equilibrium x*, exactly e^(a t) for a linear
  loop), the exponential rates ℓ₁/(E/4), ℓ₂/(E/2) agree within AGREEMENT = 25 % of
  the later one (the rate is at least four times the fit's error), or the exponents of
  t, ℓ₁/ln 2 and ℓ₂/ln 2, do (growth like t^p: x' = 1/4 gives p = 1). A transient
  levelling off has ℓ₂ ≪ ℓ₁, a chance rise ℓ₁ ≈ 0: neither is sustained.
  Unless, for constant disturbances and a constant reference, the trajectory settles on
  an equilibrium x* with a Hurwitz Jacobian: within equilibrium_tolerance·(1 + |x*|) of
  it at E, or its distance to x* shrinking from E/2 to E at no less than half the rate a
  of the slowest mode of the linearization (or halving).
* **the extended horizon** E (:func:`time_scale`) covers the loop's own time scales:
  E = max(extend·T, time_constants/a), a = min |Re λ| over the eigenvalues λ of the
  loop's Jacobian at its nominal equilibrium and of the controller's own dynamics, at
  most horizon_budget·T. Where the budget stops it, growth that does not reach B is
  ``undecided`` ("still growing at T = E"), never ``unbounded``: a mode slower than the
  horizon looks like growth. Nor is E enough for a constant-disturbance case that
  approaches a stable equilibrium (found by Newton) whose own slowest mode a_k asks for
  more, time_constants/a_k > E (Example 11 at u2 = −0.4999: a_k = 0.0002). A loop with
  kinks (max, min, sat, abs, sign, ...) has no one Jacobian at a kink (sympy's averages
  its pieces): E is then KINKED·extend·T, said so.
* **undecided**: growth by the growth ratio that is not sustained, or seen only on a
  horizon the budget cut short: still growing at T = E, neither bounded nor a
  counterexample (the check's verdict is then ``inconclusive``).
* **domain**: a state became non-finite because an expression left its domain (sqrt or
  log of a negative number, a division through zero; :mod:`nlverify.sim.domain`), at
  the time, from the last finite state and in the expression stated -- not an escape.
* **tracking**: bounded (or undecided), but sup |r − y| over the final window
  [T − W, T] (``final``) or after the transient (``sup``) exceeds its bound. A ``final``
  violation whose error is still shrinking at T (its sup over [T − W, T] below SHRINKING
  times that over [T − 2W, T − W]) says so: a longer horizon may meet the bound.

Only the ``candidates`` worst non-constant cases, and constant ones not yet settled at T,
get the extended runs; the others are judged on [0, T].
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import sympy as sp

from nlverify.analysis.l1_norm import coordinates, l1_norm, peak_bound
from nlverify.analysis.linear_gain import linear_block
from nlverify.expr.compile import as_expr
from nlverify.expr.functions import kinks
from nlverify.falsify.cases import CaseBatch
from nlverify.falsify.equilibria import Equilibria, jacobian, newton_equilibria
from nlverify.falsify.simulate import Outcomes, Simulator, margin
from nlverify.model.stability import stability
from nlverify.model.system import System, T
from nlverify.sim.compiled_model import sim_model

KINDS = ("escape", "domain", "unbounded", "tracking", "undecided", "bounded")
FAILING = KINDS[:KINDS.index("undecided")]  # the kinds that are counterexamples
SHRINKING = 0.9  # window sup ratio below which the tracking error counts as shrinking
KINKED = 4.0  # a kinked loop's extended horizon, in units of extend·T
AGREEMENT = 0.25  # sustained: the two stretches' rates (or exponents) agree this well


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
        """The counterexamples (not the bounded cases, nor the undecided ones)."""
        return np.isin(self.kind, FAILING)

    @property
    def undecided(self) -> np.ndarray:
        return self.kind == "undecided"

    def order(self) -> np.ndarray:
        """Worst first: escapes and domain exits (earliest first), unbounded (fastest
        growth first),
        tracking violations, undecided and bounded cases (largest margin first)."""
        rank = np.array([KINDS.index(k) for k in self.kind])
        esc = np.nan_to_num(self.outcomes.escape_time, nan=np.inf)
        growth = -np.nan_to_num(self.growth_rate, nan=0.0)
        return np.lexsort((-self.margin, growth, np.where(rank <= 1, esc, 0.0), rank))


@dataclasses.dataclass(frozen=True)
class TimeScale:
    """The extended horizon E of the growth test, the horizon the loop's slowest mode
    asks for, and why E is what it is."""

    horizon: float  # E
    needed: float  # time_constants/a (inf for a mode on the axis); E itself when kinked
    slowest: float  # a = min |Re λ| (1/s); NaN where no Jacobian is trusted
    reason: str

    @property
    def covered(self) -> bool:
        """Whether E reaches the horizon the slowest mode asks for (not cut by the
        budget): only then may growth short of B count as unbounded."""
        return self.horizon >= self.needed


@dataclasses.dataclass(frozen=True)
class LinearBound:
    """sup|y| ≤ y and sup|x| ≤ x (max over outputs, over states) for every admitted
    disturbance and initial state of a stable LTI loop."""

    y: float
    x: float

    def describe(self) -> str:
        return (f"the loop is linear time-invariant with stable poles (exact Routh test): "
                f"sup|y| <= {self.y:.6g}, sup|x| <= {self.x:.6g} for every admitted "
                "disturbance (the l1 norms of its impulse responses times the bounds, plus "
                "the free response's peak)")


# keyed by id: a System holds arrays and is not hashable; the entry keeps it alive, so
# that the id cannot be reused while the entry exists (a search classifies three stages
# and a bisection dozens of batches, each asking the same)
_LINEAR: dict[int, tuple[System, LinearBound | None]] = {}


def linear_bound(sim: Simulator) -> LinearBound | None:
    """The ℓ₁ bound of a loop that is continuous, LTI and proved stable, else None.

    x' = A x + B w + b(t), y = C x + D w + d(t) with |w_j| ≤ b_j and the initial state x0
    (generated disturbances anywhere in |d_i(0)| ≤ D_i): for every output row c,
    sup|c x| ≤ peak(c, x0) + Σ_i D_i peak(c, e_i) + Σ_j ‖c e^{At} B_j‖₁ b_j
    + Σ_k ‖c e^{At} e_k‖₁ sup|b_k| (:mod:`nlverify.analysis.l1_norm`, outward), and
    |D| b + sup|d| for y. The offsets' sups over t ≥ 0 come from sympy's interval
    arithmetic; where it finds none (or the loop is sampled, or a pole is not proved
    stable, or no contracting coordinates are verified) there is no bound.
    """
    system = sim.system
    entry = _LINEAR.get(id(system))
    if entry is None or entry[0] is not system:
        if len(_LINEAR) > 64:
            _LINEAR.clear()
        entry = (system, _linear_bound(sim))
        _LINEAR[id(system)] = entry
    return entry[1]


def _linear_bound(sim: Simulator) -> LinearBound | None:
    system = sim.system
    loop = system.loop
    if not loop.states or sim_model(system, sim.settings().sampling).mode != "continuous":
        return None
    outputs = loop.signals.get("y", ())
    block = linear_block(loop.states, loop.rhs, outputs, loop.w)
    if block is None:
        return None
    # the poles decided on the exact (rational) Jacobian, as the structure check does
    if not stability(sp.Matrix(loop.rhs).jacobian(sp.Matrix(loop.states))).stable:
        return None
    zero = {s: sp.Integer(0) for s in (*loop.states, *loop.w)}
    offsets = [_sup_in_time(as_expr(e).xreplace(zero)) for e in (*loop.rhs, *outputs)]
    if any(v is None for v in offsets):
        return None
    sups = np.array(offsets, dtype=float)
    A = block.A
    coords = coordinates(A)
    if coords is None:
        return None
    n = len(loop.states)
    x0 = np.array(loop.x0, dtype=float)
    spread = np.zeros(n)  # the box of initial states: generated ones anywhere in ±D_i
    for i, bound in zip(loop.generated_states, loop.generated_initial_bound, strict=True):
        x0[i], spread[i] = 0.0, float(bound)
    eye = np.eye(n)

    def row_bound(c: np.ndarray) -> float | None:
        terms = [peak_bound(A, x0, c, coords)]
        terms += [peak_bound(A, eye[i], c, coords) for i in np.flatnonzero(spread)]
        terms += [l1_norm(A, block.B[:, j], c, coords) for j in range(block.B.shape[1])]
        terms += [l1_norm(A, eye[k], c, coords) for k in np.flatnonzero(sups[:n])]
        if any(t is None for t in terms):
            return None
        weights = np.concatenate([[1.0], spread[spread > 0], loop.w_bound,
                                  sups[:n][sups[:n] > 0]])
        return float(np.dot(np.array(terms, dtype=float), weights))

    found = [row_bound(c) for c in (*eye, *block.C)]  # the states, then the outputs
    if any(v is None for v in found):
        return None
    values = np.array(found, dtype=float)
    ys = values[n:] + np.abs(block.D) @ loop.w_bound + sups[n:]
    eps = float(np.finfo(float).eps)
    return LinearBound(y=float(np.nextafter(np.max(ys, initial=0.0) * (1 + 8 * eps),
                                            math.inf)),
                       x=float(np.max(values[:n])))


def _sup_in_time(expr: sp.Expr) -> float | None:
    """An upper bound on sup_{t ≥ 0} |expr(t)| (sympy's AccumBounds), None if none."""
    if expr.free_symbols - {T}:
        return None
    if not expr.has(T):
        value = complex(expr)
        return abs(value.real) if value.imag == 0 else None
    try:
        bounds = expr.subs(T, sp.AccumBounds(0, sp.oo))
    except (TypeError, ValueError, NotImplementedError):
        return None
    if not isinstance(bounds, sp.AccumBounds) or not (bounds.min.is_finite and
                                                      bounds.max.is_finite):
        return None
    return float(max(abs(bounds.min), abs(bounds.max)))


def time_scale(sim: Simulator, horizon: float) -> TimeScale:
    """The extended horizon E for runs of length ``horizon`` (see the module docstring)."""
    o = sim.options
    base, budget = o.extend * horizon, o.horizon_budget * horizon
    loop = sim.system.loop
    kinked = sorted({str(k) for e in loop.rhs for k in kinks(e)}, key=len)
    if kinked:
        E = min(KINKED * base, budget)
        return TimeScale(E, E, math.nan, (
            f"the loop has kinks ({', '.join(kinked[:3])}): one Jacobian there averages "
            "its pieces, so the horizon is not taken from its modes but set to "
            f"{KINKED:g}·extend·T = {E:g}"))
    rates, where = _slowest_modes(sim)
    if rates.size == 0:
        return TimeScale(base, base, math.nan, f"{where}; E = extend·T = {base:g}")
    a = float(np.min(np.abs(rates.real)))
    needed = o.time_constants / a if a > 0 else math.inf
    E = min(max(base, needed), budget)
    said = (f"the slowest mode ({where}) decays or grows at a = {a:.3g}/s: "
            f"{o.time_constants:g}/a = {needed:.4g}")
    if needed > budget:
        said += f", beyond the budget horizon_budget·T = {budget:g}, which stops it"
    return TimeScale(E, needed, a, f"{said}; E = {E:g}")


def _slowest_modes(sim: Simulator) -> tuple[np.ndarray, str]:
    """The eigenvalues of the loop's Jacobian at its nominal equilibrium (w = 0, Newton
    from x0; at x0 itself where Newton does not converge) and of the controller's own
    dynamics, and where they were taken."""
    loop = sim.system.loop
    w = np.zeros((1, len(loop.w)))
    eq = newton_equilibria(loop, 0.0, loop.x0[None, :], w)
    at = eq.x if eq.converged[0] else loop.x0[None, :]
    with np.errstate(all="ignore"):
        J = jacobian(loop, 0.0, at, w)[0]
    where = ("the linearization at the nominal equilibrium" if eq.converged[0] else
             "the Jacobian at x0, no nominal equilibrium found")
    eig = [np.linalg.eigvals(J)] if np.isfinite(J).all() else []
    controller = sim.system.controller_lti
    if controller is not None and controller.A.size:
        eig.append(np.linalg.eigvals(controller.A))
        where += " and the controller's poles"
    if not eig:
        return np.zeros(0), "no finite Jacobian at the nominal equilibrium"
    return np.concatenate(eig), where


def settles(equilibria: Equilibria, x_mid: np.ndarray, x_end: np.ndarray,
            tolerance: float, interval: float) -> np.ndarray:
    """Where a trajectory settles on a stable equilibrium x*: at the end it is within
    ``tolerance``·(1 + |x*|) of x*, or its distance to x* shrank over the ``interval``
    from ``x_mid`` to ``x_end`` at least as fast as half the slowest rate a of the
    linearization predicts (factor e^(−a·interval/2)), or halved.

    The linearization's rate is what makes a slow but stable approach visible: a loop
    whose slowest mode decays at a = 0.01/s closes only 1 − e^(−0.5) = 39 % of its
    distance in 50 s, never halving it; the rate test accepts it while a trajectory that
    drifts without approaching x* (no equilibrium near, or an unstable one) is refused.
    Decays resolved this way: factors ≤ 0.99, i.e. a ≥ 0.02/interval; slower ones must
    halve their distance.
    """
    with np.errstate(all="ignore"):
        d_end = np.abs(x_end - equilibria.x).max(axis=1)
        d_mid = np.abs(x_mid - equilibria.x).max(axis=1)
        size = 1.0 + np.abs(equilibria.x).max(axis=1)
        close = d_end <= tolerance * size
        factor = np.exp(0.5 * equilibria.abscissa * interval)  # abscissa = −a < 0
        factor = np.where(factor <= 0.99, np.maximum(factor, 0.5), 0.5)
        approaching = d_end <= factor * d_mid
    return equilibria.stable & (close | approaching)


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
    bound = linear_bound(sim)
    if bound is not None:
        _linear(base, bound, kind, reason)
    else:
        _nonlinear(sim, cases, base, score, kind, growth, reason, seen)
    if o.tracking is not None:
        for k in np.flatnonzero(np.isin(kind, ("bounded", "undecided"))):
            violated = _tracking_violation(sim, base, int(k))
            if violated:
                kind[k], reason[k] = "tracking", violated
        _shrinking(sim, cases, base, kind, reason)
    return Classified(cases, base, score, kind, growth, reason, seen)


def _linear(base: Outcomes, bound: LinearBound, kind: np.ndarray, reason: list[str]
            ) -> None:
    """Every case of a stable LTI loop is bounded by ``bound``; a simulation beyond it
    (above the bound on x or y, or reaching a state bound B above it) contradicts the
    proof. Reaching a B below the bound is no divergence: the loop may go there."""
    slack = 1e-6  # the fixed-step engine's error on a bound that is tight to 1e-9
    for k in range(len(kind)):
        beyond = base.sup_state[k] > bound.x * (1 + slack) or \
            base.sup_output[k] > bound.y * (1 + slack) or \
            (base.diverged[k] and base.threshold > bound.x * (1 + slack))
        if beyond:
            kind[k] = "undecided"
            reason[k] = (f"the simulation contradicts the proved bound: sup|x| = "
                         f"{base.sup_state[k]:.6g}, sup|y| = {base.sup_output[k]:.6g} on "
                         f"[0, {base.horizon:g}] against {bound.describe()}; the engine's "
                         "step is too coarse for this loop (give checks.montecarlo.dt)")
        elif base.diverged[k]:
            reason[k] = (f"bounded: |x| reaches the state bound {base.threshold:.6g} at "
                         f"t = {base.escape_time[k]:.6g}, which the proved bound allows: "
                         f"{bound.describe()}")
        else:
            reason[k] = f"bounded: {bound.describe()}"


def _nonlinear(sim: Simulator, cases: CaseBatch, base: Outcomes, score: np.ndarray,
               kind: np.ndarray, growth: np.ndarray, reason: list[str],
               seen: np.ndarray) -> None:
    """Escapes, domain exits, settling and sustained growth (the module docstring)."""
    o = sim.options
    n = len(cases)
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
    t_q = sim.run(sub, horizon, B ** 0.25, exits=False).escape_time
    t_a = sim.run(sub, horizon, math.sqrt(B), exits=False).escape_time
    later = float(min(sim.options.extend * horizon,
                      horizon + 4.0 * float(np.nanmax(t_b - t_a, initial=0.0)) + 1.0))
    t_c = sim.run(sub, max(later, horizon), B ** 1.5, exits=False).escape_time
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
    scale = time_scale(sim, base.horizon)
    E = scale.horizon
    # only the full run's domain exits are read
    quarter, half = sim.run(sub, E / 4, exits=False), sim.run(sub, E / 2, exits=False)
    ext = sim.run(sub, E)
    loop = sim.system.loop
    settle = np.zeros(len(rows), dtype=bool)
    # the distance to the equilibrium found (NaN where none): |x − x*| ~ e^(a t) exactly
    # for a linear loop, so its growth is the rate of an unstable equilibrium
    away = np.full((len(rows), 3), np.nan)
    unstable = np.zeros(len(rows), dtype=bool)
    approach = np.full(len(rows), np.nan)  # slowest decay of a stable equilibrium found
    const = np.flatnonzero(steady[rows] & ~ext.diverged)
    if const.size:
        w = sub.evaluate(0.0)[const]
        eq = newton_equilibria(loop, E, ext.final_state[const], w)
        settle[const] = settles(eq, half.final_state[const], ext.final_state[const],
                                o.equilibrium_tolerance, E / 2)
        unstable[const] = eq.converged & (eq.abscissa > 0)
        approach[const] = np.where(eq.stable, -eq.abscissa, np.nan)
        with np.errstate(all="ignore"):  # NaN where Newton found no equilibrium
            for i, run in enumerate((quarter, half, ext)):
                away[const, i] = np.abs(run.final_state[const] - eq.x).max(axis=1)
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
        if ext.diverged[j]:
            continue
        if settle[j]:
            reason[k] = f"settles on a stable equilibrium by t = {E:g}"
            continue
        sups = np.array([quarter.sup_state[j], half.sup_state[j], ext.sup_state[j]])
        own = scale
        if np.isfinite(approach[j]) and o.time_constants / approach[j] > E:
            # it approaches a stable equilibrium slower than the loop's nominal modes
            # (Example 11 with u2 just above -0.5): its own time scale is not covered
            a = float(approach[j])
            own = dataclasses.replace(scale, needed=o.time_constants / a, slowest=a, reason=(
                f"the stable equilibrium it approaches has its slowest mode at a = {a:.3g}/s:"
                f" {o.time_constants:g}/a = {o.time_constants / a:.4g} > E = {E:g}"))
        kind[k], growth[k], reason[k] = _growth(
            sups, base.sup_state[k], base.horizon, bool(steady[k]),
            away[j] if unstable[j] else None, own, o.growth_ratio)


def _growth(sups: np.ndarray, s_t: float, horizon: float, steady: bool,
            away: np.ndarray | None, scale: TimeScale, ratio: float
            ) -> tuple[str, float, str]:
    """(kind, rate, reason) of a trajectory below B from its sup|x| over [0, E/4],
    [0, E/2] and [0, E] (the module docstring's growth test); ``away``: its distances
    to an unstable equilibrium at E/4, E/2, E, which give the rate when they grow. The
    rate of sustained growth is the exponential rate of its last stretch (for growth
    like a power of t too: it orders the cases, fastest first)."""
    E = scale.horizon
    # The growth test: with a constant disturbance the loop is autonomous and any
    # growth of sup|x| that is not a settling is divergence, at any amplitude
    # (x' = εx + b grows by e^(εE/2) + 1 ≥ 2 from [0, E/2] to [0, E] however small
    # b is); an offset of 1 would hide small amplitudes. A time-varying disturbance
    # keeps the offset 1: its sup rises by chance as signals line up.
    sigma = sups + (0.0 if steady else 1.0)
    shown = (f"sup|x| {sups[0]:.4g} on [0, {E / 4:g}], {sups[1]:.4g} on [0, {E / 2:g}], "
             f"{sups[2]:.4g} on [0, {E:g}]")
    if not (sups[2] > sups[1] and sigma[2] >= ratio * sigma[1]):
        return "bounded", math.nan, f"bounded: sup|x| {s_t:.4g} on [0, {horizon:g}], {shown}"
    if not scale.covered:
        return "undecided", math.nan, (
            f"still growing at T = {E:g} ({shown}): {scale.reason}; a mode that slow "
            "looks like growth on a shorter horizon")
    # Sustained is judged on sup|x| itself (the offset 1 of the growth test would flatten
    # the first stretch of a small response), or on the distance to an unstable
    # equilibrium that keeps growing (exactly e^(a t) for a linear loop).
    leaving = away is not None and bool(np.all(np.diff(away) > 0))
    series = away if leaving and away is not None else sups
    with np.errstate(all="ignore"):
        first = float(np.log(series[1] / series[0]))
        second = float(np.log(series[2] / series[1]))
    rate, early = second / (E / 2), first / (E / 4)  # exponential rates of the stretches
    power, early_power = second / math.log(2.0), first / math.log(2.0)  # exponents of t
    if rate > 0 and abs(rate - early) <= AGREEMENT * rate:
        stretches = (f"{early:.3g}/s over [{E / 4:g}, {E / 2:g}], "
                     f"{rate:.3g}/s over [{E / 2:g}, {E:g}]")
        how = (f"moving away from the unstable equilibrium at {rate:.3g}/s ({stretches})"
               if leaving else f"exponential at about {rate:.3g}/s ({stretches})")
        return "unbounded", rate, f"unbounded: {shown}, sustained: {how}"
    if power > 0 and abs(power - early_power) <= AGREEMENT * power:
        return "unbounded", rate, (f"unbounded: {shown}, sustained: growing like t^"
                                   f"{power:.2g} (exponents {early_power:.2g} over "
                                   f"[{E / 4:g}, {E / 2:g}], {power:.2g} over "
                                   f"[{E / 2:g}, {E:g}])")
    pace = second / first if first > 0 else math.inf
    trend = "levelling off" if pace < 1 else "speeding up"
    return "undecided", math.nan, (
        f"still growing at T = {E:g} ({shown}) but not sustained ({trend}: neither the "
        f"exponential rates ({early:.3g}/s over [{E / 4:g}, {E / 2:g}], {rate:.3g}/s over "
        f"[{E / 2:g}, {E:g}]) nor the exponents of t ({early_power:.2g}, {power:.2g}) agree "
        f"within {AGREEMENT:.0%}); {scale.reason}")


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
    before = sim.run(cases.select(rows), base.horizon - window, exits=False).window_error
    for k, earlier in zip(rows, before, strict=True):
        if base.window_error[k] < SHRINKING * earlier:
            reason[k] += (f"; the error is still shrinking at T (sup {earlier:.4g} over "
                          f"[{base.horizon - 2 * window:g}, {base.horizon - window:g}]): a "
                          "longer horizon may meet the bound")
