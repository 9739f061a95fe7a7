"""Incremental stability of a dynamic map (a controller with states) by paired simulation.

For each amplitude R and deviation δ, the block is driven from its initial state by a
family of inputs u (constants and sinusoids with ‖u‖∞ <= R) and by u + v (‖v‖∞ <= δ,
constants and sinusoids); ω(δ, R) is the largest sup-norm output deviation over the
horizon. All trajectories are integrated at once with a fixed-step RK4. A deviation that
keeps growing over the second half of the horizon means the map is not stable.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np
import sympy as sp

from nlverify.analysis.growth_table import growth_exponent
from nlverify.expr.compile import compile_vector
from nlverify.expr.selection import selection_jacobian
from nlverify.model.system import T
from nlverify.progress import Progress, no_progress

_FREQUENCIES = (0.3, 1.0, 3.0)
TIME_GROWTH = 1.5  # deviation(horizon) / deviation(horizon / 2) above this: not stable
EXTENSION = 8  # pairs still growing at the horizon are re-run over this many horizons
EXTENDED_PAIRS = 32  # at most this many of them (the fastest-growing)
MAX_STEPS = 200_000  # RK4 steps above which a stiff controller is not simulated
ESCAPE = 1e12  # |x| past which the implicit re-check calls a run divergent


class StiffError(Exception):
    """The controller is too stiff for the fixed-step simulation; the message says why."""


@dataclasses.dataclass(frozen=True)
class DynamicPlan:
    """Amplitudes, deviations, horizon and RK4 steps of the paired simulations."""

    radii: tuple[float, ...]
    deltas: tuple[float, ...]
    horizon: float = 20.0
    steps: int = 2000
    seed: int = 0


@dataclasses.dataclass(frozen=True)
class DynamicTable:
    """ω(δ, R) over the horizon and over its first half, with the worst pair's inputs."""

    radii: tuple[float, ...]
    deltas: tuple[float, ...]
    omega: np.ndarray  # (n_delta, n_radius), over [0, horizon]
    omega_half: np.ndarray  # over [0, horizon / 2]
    witness: list[list[dict[str, Any]]]  # per (δ, R): the input pair that gave ω
    nominal_blowup: dict[str, Any] | None  # a bounded input under which the block diverges
    horizon: float
    trajectories: int
    extended: dict[str, Any] | None = None  # the pairs re-run over a longer horizon
    steps: int = 0  # RK4 steps over the horizon
    divergence_confirmed: bool | None = None  # an RK4 divergence re-checked by Radau

    def exponent(self, i: int) -> float:
        return growth_exponent(self.radii, self.omega[i])

    def time_growth(self) -> float:
        """Largest ratio ω(horizon) / ω(horizon / 2) over the table (1 when flat)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(self.omega_half > 1e-12, self.omega / self.omega_half, 1.0)
        finite = ratio[np.isfinite(ratio)]
        return float(finite.max()) if finite.size else 1.0

    def to_json(self) -> dict[str, Any]:
        def finite(a: np.ndarray) -> list[list[float | None]]:
            return [[float(w) if np.isfinite(w) else None for w in row] for row in a]

        return {"radii": list(self.radii), "deltas": list(self.deltas),
                "omega": finite(self.omega), "omega_half_horizon": finite(self.omega_half),
                "horizon": self.horizon, "trajectories": self.trajectories,
                "steps": self.steps, "extended": self.extended,
                "exponents": [p if np.isfinite(p := self.exponent(i)) else None
                              for i in range(len(self.deltas))]}


def _input_family(rng: np.random.Generator, m: int) -> list[dict[str, Any]]:
    """Unit-amplitude input shapes: two constant sign vectors, three sinusoids, and the
    pair centred on the origin (u = −v/2: where a saturating map moves most)."""
    shapes: list[dict[str, Any]] = []
    for _ in range(2):
        shapes.append({"const": rng.choice([-1.0, 1.0], size=m), "sin": np.zeros(m),
                       "freq": np.array(0.0), "phase": np.zeros(m)})
    for w in _FREQUENCIES:
        shapes.append({"const": np.zeros(m), "sin": np.ones(m), "freq": np.array(w),
                       "phase": rng.uniform(0, 2 * np.pi, size=m)})
    shapes.append({"centred": True, "const": np.zeros(m), "sin": np.zeros(m),
                   "freq": np.array(0.0), "phase": np.zeros(m)})
    return shapes


Pair = tuple[float, float, dict[str, Any], dict[str, Any]]


def _signals(pairs: Sequence[Pair]) -> tuple[np.ndarray, ...]:
    """(const, amplitude, frequency, phase) of u and of v, one row per pair."""
    rows = []
    for R, d, su, sv in pairs:
        v = (d * sv["const"], d * sv["sin"], float(sv["freq"]), sv["phase"])
        if su.get("centred"):
            # u = −c v / 2 with ‖u‖ <= R: the deviation straddles the origin
            c = 0.5 * min(1.0, 2.0 * R / d)
            u = (-c * v[0], -c * v[1], v[2], v[3])
        else:
            u = (R * su["const"], R * su["sin"], float(su["freq"]), su["phase"])
        rows.append((*u, *v))
    return tuple(np.array([r[k] for r in rows], dtype=float) for k in range(8))


def _integrate(f: Any, out: Any, n: int, x0: Sequence[float], signals: tuple[np.ndarray, ...],
               horizon: float, steps: int, progress: Progress = no_progress
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fixed-step RK4 of the nominal and the perturbed run of every pair at once.

    Returns the largest output deviation over [0, horizon] and over [0, horizon / 2] per
    pair, and whether the nominal run stopped being finite.
    """
    u_const, u_sin, u_freq, u_phase, v_const, v_sin, v_freq, v_phase = signals
    N = len(u_const)

    def signal(t: float) -> np.ndarray:
        u = u_const + u_sin * np.sin(u_freq[:, None] * t + u_phase)
        v = v_const + v_sin * np.sin(v_freq[:, None] * t + v_phase)
        return np.vstack([u, u + v])  # nominal rows first, then perturbed

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        return f(t, *x.T, *signal(t).T).T

    x = np.tile(np.asarray(x0, dtype=float), (2 * N, 1)).reshape(2 * N, n)
    dt = horizon / steps
    worst = np.zeros(N)
    worst_half = np.zeros(N)
    nominal_bad = np.zeros(N, dtype=bool)

    def record(t: float, x: np.ndarray, half: bool) -> None:
        with np.errstate(all="ignore"):
            y = out(t, *x.T, *signal(t).T).T
            dev = np.max(np.abs(y[N:] - y[:N]), axis=1)
        nominal_bad[:] |= ~np.isfinite(y[:N]).all(axis=1)
        dev = np.where(np.isfinite(dev), dev, np.inf)
        np.maximum(worst, dev, out=worst)
        if half:
            np.maximum(worst_half, dev, out=worst_half)

    record(0.0, x, True)
    with np.errstate(all="ignore"):
        for k in range(steps):
            t = k * dt
            if k % max(steps // 20, 1) == 0:
                progress(f"paired simulation t = {t:.3g}", k / steps)
            if n:
                k1 = rhs(t, x)
                k2 = rhs(t + dt / 2, x + dt / 2 * k1)
                k3 = rhs(t + dt / 2, x + dt / 2 * k2)
                k4 = rhs(t + dt, x + dt * k3)
                x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
                x = np.where(np.isfinite(x), x, np.nan)
            record(t + dt, x, (k + 1) * 2 <= steps)
    return worst, worst_half, nominal_bad


def _stiff_steps(states: Sequence[sp.Symbol], dynamics: Sequence[sp.Expr],
                 inputs: Sequence[sp.Symbol], x0: Sequence[float], horizon: float) -> int:
    """RK4 steps the fastest mode at x0 (u = 0, ±1) needs: |λ| dt <= 1, well inside RK4's
    stability interval, so that a fast but stable controller is not seen to diverge."""
    if not states:
        return 0
    # at a kink, one piece's modes (sympy's derivative there averages the pieces)
    J = compile_vector(list(selection_jacobian(dynamics, states)), [T, *states, *inputs])
    rho = 0.0
    for level in (0.0, 1.0, -1.0):
        values = J(0.0, *x0, *([level] * len(inputs)))
        A = np.asarray(values, dtype=float).reshape(len(states), len(states))
        if np.all(np.isfinite(A)):
            rho = max(rho, float(np.max(np.abs(np.linalg.eigvals(A)))))
    return int(np.ceil(horizon * rho))


def paired_simulation(states: Sequence[sp.Symbol], x0: Sequence[float],
                      dynamics: Sequence[sp.Expr], outputs: Sequence[sp.Expr],
                      inputs: Sequence[sp.Symbol], plan: DynamicPlan,
                      progress: Progress = no_progress) -> DynamicTable:
    """Estimate ω(δ, R) of the block x' = dynamics(t, x, u), out = outputs(t, x, u).

    ω(δ, R) is a sup over nested boxes, so it is kept nondecreasing in R. Pairs whose
    deviation still grows at the end of the horizon are simulated again over
    ``EXTENSION`` times the horizon before the growth is believed (a slow but stable lag
    looks like drift over a short horizon).

    Example
    -------
    >>> x, u = sp.symbols("x u", real=True)
    >>> table = paired_simulation([x], [0.0], [-x + u], [x], [u],
    ...                           DynamicPlan(radii=(1.0, 10.0), deltas=(1.0,)))
    >>> bool(abs(table.omega[0, 1] - 1.0) < 0.01)  # 1/(s + 1) has L1 norm 1
    True
    """
    n, m = len(states), len(inputs)
    args = [T, *states, *inputs]
    rhs = compile_vector(list(dynamics), args)
    out = compile_vector(list(outputs), args)
    rng = np.random.default_rng(np.random.SeedSequence([plan.seed, 0xD1A]))
    shapes_u = _input_family(rng, m)
    shapes_v = _input_family(rng, m)[:4]
    pairs = [(R, d, su, sv) for d in plan.deltas for R in plan.radii
             for su in shapes_u for sv in shapes_v]
    signals = _signals(pairs)
    steps = max(plan.steps, _stiff_steps(states, dynamics, inputs, x0, plan.horizon))
    if steps > MAX_STEPS:
        raise StiffError(f"the controller's fastest mode needs {steps} RK4 steps over "
                         f"t <= {plan.horizon:g} (more than {MAX_STEPS})")
    worst, worst_half, nominal_bad = _integrate(rhs, out, n, x0, signals, plan.horizon,
                                                steps, progress)
    shape = (len(plan.deltas), len(plan.radii), len(shapes_u) * len(shapes_v))
    extended = _extend(rhs, out, n, x0, signals, plan.horizon, steps, worst, worst_half,
                       nominal_bad, shape)
    cells = worst.reshape(shape)
    arg = cells.argmax(axis=2)
    omega = cells.max(axis=2)
    omega_half = worst_half.reshape(shape).max(axis=2)
    # nested boxes: the worst pair at a smaller R is admissible at every larger R
    source = np.zeros(omega.shape, dtype=int)
    for j in range(1, omega.shape[1]):
        keep = omega[:, j - 1] > omega[:, j]
        source[:, j] = np.where(keep, source[:, j - 1], j)
        omega[:, j] = np.where(keep, omega[:, j - 1], omega[:, j])
        omega_half[:, j] = np.maximum(omega_half[:, j - 1], omega_half[:, j])
    longer = set(extended["indices"]) if extended else set()

    def described(k: int) -> dict[str, Any]:
        found = _describe(pairs[k])
        found["horizon"] = EXTENSION * plan.horizon if k in longer else plan.horizon
        return found

    witness = [[described((i * shape[1] + int(source[i, j])) * shape[2]
                          + int(arg[i, int(source[i, j])]))
                for j in range(shape[1])] for i in range(shape[0])]
    blowup = None
    confirmed: bool | None = None
    if nominal_bad.any():
        k = int(np.argmax(nominal_bad))
        blowup = _describe(pairs[k])
        confirmed = _diverges(rhs, n, x0, signals, k, False, plan.horizon)
    elif not np.all(np.isfinite(worst)):
        k = int(np.argmax(~np.isfinite(worst)))
        confirmed = _diverges(rhs, n, x0, signals, k, True, plan.horizon)
    progress("paired simulation done", 1.0)
    return DynamicTable(tuple(plan.radii), tuple(plan.deltas), omega, omega_half, witness,
                        blowup, plan.horizon, 2 * len(pairs), extended, steps, confirmed)


def _diverges(rhs: Any, n: int, x0: Sequence[float], signals: tuple[np.ndarray, ...], k: int,
              perturbed: bool, horizon: float) -> bool:
    """Whether an implicit solver (Radau, rtol 1e-8) confirms that the run of pair ``k``
    (nominal, or perturbed) diverges before the horizon: a fixed-step RK4 can blow up on
    a fast but stable mode, and that is not a counterexample."""
    if n == 0:
        return True
    u_c, u_a, u_f, u_p, v_c, v_a, v_f, v_p = (a[k] for a in signals)

    def u(t: float) -> np.ndarray:
        value = u_c + u_a * np.sin(u_f * t + u_p)
        return value + (v_c + v_a * np.sin(v_f * t + v_p) if perturbed else 0.0)

    def f(t: float, x: np.ndarray) -> np.ndarray:
        return rhs(t, *x, *u(t)).ravel()

    def escape(t: float, x: np.ndarray) -> float:
        return ESCAPE - float(np.max(np.abs(x)))

    escape.terminal = True  # type: ignore[attr-defined]
    import scipy.integrate  # deferred: costs 0.4 s to import; only stiff re-checks need it

    with np.errstate(all="ignore"):
        try:
            sol = scipy.integrate.solve_ivp(f, (0.0, horizon), np.asarray(x0, dtype=float),
                                            method="Radau", rtol=1e-8, atol=1e-10,
                                            events=escape)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError):
            return True
    return sol.status != 0 or not np.all(np.isfinite(sol.y))


def _extend(rhs: Any, out: Any, n: int, x0: Sequence[float], signals: tuple[np.ndarray, ...],
            horizon: float, steps: int, worst: np.ndarray, worst_half: np.ndarray,
            nominal_bad: np.ndarray, shape: tuple[int, int, int]) -> dict[str, Any] | None:
    """Re-simulate over ``EXTENSION`` × horizon the pairs still growing at the horizon that
    decide a cell's ω (and the fastest-growing others), folding the longer runs into
    ``worst`` / ``worst_half`` in place, so that their growth ratio is read at the end of
    the longer horizon."""
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(worst_half > 1e-12, worst / worst_half, 1.0)
    growing = np.isfinite(ratio) & (ratio > TIME_GROWTH) & ~nominal_bad
    if not growing.any():
        return None
    cell_best = worst.reshape(shape).argmax(axis=2) + np.arange(shape[0] * shape[1]).reshape(
        shape[:2]) * shape[2]
    deciding = [int(k) for k in cell_best.ravel() if growing[k]]
    others = np.flatnonzero(growing)
    fastest = others[np.argsort(ratio[others])[::-1][:EXTENDED_PAIRS]]
    chosen = np.array(sorted(set(deciding) | {int(k) for k in fastest}))
    sub = tuple(a[chosen] for a in signals)
    long_worst, long_half, _ = _integrate(rhs, out, n, x0, sub, EXTENSION * horizon,
                                          EXTENSION * steps)
    worst[chosen] = np.maximum(worst[chosen], long_worst)
    worst_half[chosen] = np.maximum(worst_half[chosen], long_half)
    return {"pairs": int(chosen.size), "horizon": EXTENSION * horizon,
            "indices": [int(k) for k in chosen]}


def _describe(pair: Pair) -> dict[str, Any]:
    R, d = pair[0], pair[1]
    u_c, u_a, u_f, u_p, v_c, v_a, v_f, v_p = (a[0] for a in _signals([pair]))

    def words(const: np.ndarray, amp: np.ndarray, freq: float) -> str:
        if freq == 0.0 or not np.any(amp):
            return f"constant {np.round(const, 6).tolist()}"
        return f"{float(np.max(np.abs(amp))):g}·sin({freq:g} t + φ)"

    def params(const: np.ndarray, amp: np.ndarray, freq: float, phase: np.ndarray
               ) -> dict[str, Any]:
        # enough to replay the pair: u(t) = const + amp·sin(freq t + phase), per channel
        return {"const": const.tolist(), "amplitude": amp.tolist(), "freq": float(freq),
                "phase": phase.tolist()}

    return {"R": R, "delta": d, "u": words(u_c, u_a, float(u_f)),
            "v": words(v_c, v_a, float(v_f)),
            "u_signal": params(u_c, u_a, float(u_f), u_p),
            "v_signal": params(v_c, v_a, float(v_f), v_p)}
