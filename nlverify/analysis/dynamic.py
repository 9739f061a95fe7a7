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

from nlverify.analysis.incremental import Progress, growth_exponent, no_progress
from nlverify.expr.compile import compile_vector
from nlverify.model.system import T

_FREQUENCIES = (0.3, 1.0, 3.0)
TIME_GROWTH = 1.5  # deviation(horizon) / deviation(horizon / 2) above this: not stable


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
                "exponents": [p if np.isfinite(p := self.exponent(i)) else None
                              for i in range(len(self.deltas))]}


def _input_family(rng: np.random.Generator, m: int) -> list[dict[str, np.ndarray]]:
    """Unit-amplitude input shapes: two constant sign vectors and three sinusoids."""
    shapes = []
    for _ in range(2):
        shapes.append({"const": rng.choice([-1.0, 1.0], size=m), "sin": np.zeros(m),
                       "freq": np.array(0.0), "phase": np.zeros(m)})
    for w in _FREQUENCIES:
        shapes.append({"const": np.zeros(m), "sin": np.ones(m), "freq": np.array(w),
                       "phase": rng.uniform(0, 2 * np.pi, size=m)})
    return shapes


def paired_simulation(states: Sequence[sp.Symbol], x0: Sequence[float],
                      dynamics: Sequence[sp.Expr], outputs: Sequence[sp.Expr],
                      inputs: Sequence[sp.Symbol], plan: DynamicPlan,
                      progress: Progress = no_progress) -> DynamicTable:
    """Estimate ω(δ, R) of the block x' = dynamics(t, x, u), out = outputs(t, x, u).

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
    N = len(pairs)

    def stack(key: str, scale: int) -> np.ndarray:
        # scale 0: nominal inputs u; 1: deviations v
        rows = [(p[0] * p[2][key] if scale == 0 else p[1] * p[3][key]) if key != "freq"
                else (p[2][key] if scale == 0 else p[3][key]) for p in pairs]
        return np.array(rows, dtype=float)

    u_const, u_sin, u_freq, u_phase = (stack("const", 0), stack("sin", 0), stack("freq", 0),
                                       np.array([p[2]["phase"] for p in pairs]))
    v_const, v_sin, v_freq, v_phase = (stack("const", 1), stack("sin", 1), stack("freq", 1),
                                       np.array([p[3]["phase"] for p in pairs]))

    def signal(t: float) -> np.ndarray:
        u = u_const + u_sin * np.sin(u_freq[:, None] * t + u_phase)
        v = v_const + v_sin * np.sin(v_freq[:, None] * t + v_phase)
        return np.vstack([u, u + v])  # nominal rows first, then perturbed

    def f(t: float, x: np.ndarray) -> np.ndarray:
        return rhs(t, *x.T, *signal(t).T).T

    def output(t: float, x: np.ndarray) -> np.ndarray:
        return out(t, *x.T, *signal(t).T).T

    x = np.tile(np.asarray(x0, dtype=float), (2 * N, 1)).reshape(2 * N, n)
    dt = plan.horizon / plan.steps
    worst = np.zeros(N)
    worst_half = np.zeros(N)
    nominal_bad = np.zeros(N, dtype=bool)

    def record(t: float, x: np.ndarray, half: bool) -> None:
        with np.errstate(all="ignore"):
            y = output(t, x)
            dev = np.max(np.abs(y[N:] - y[:N]), axis=1)
        bad = ~np.isfinite(y[:N]).all(axis=1)
        nominal_bad[:] |= bad
        dev = np.where(np.isfinite(dev), dev, np.inf)
        np.maximum(worst, dev, out=worst)
        if half:
            np.maximum(worst_half, dev, out=worst_half)

    record(0.0, x, True)
    with np.errstate(all="ignore"):
        for k in range(plan.steps):
            t = k * dt
            if k % max(plan.steps // 20, 1) == 0:
                progress(f"paired simulation t = {t:.3g}", k / plan.steps)
            if n:
                k1 = f(t, x)
                k2 = f(t + dt / 2, x + dt / 2 * k1)
                k3 = f(t + dt / 2, x + dt / 2 * k2)
                k4 = f(t + dt, x + dt * k3)
                x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
                x = np.where(np.isfinite(x), x, np.nan)
            record(t + dt, x, (k + 1) * 2 <= plan.steps)
    shape = (len(plan.deltas), len(plan.radii), len(shapes_u) * len(shapes_v))
    omega = worst.reshape(shape).max(axis=2)
    omega_half = worst_half.reshape(shape).max(axis=2)
    arg = worst.reshape(shape).argmax(axis=2)
    witness = [[_describe(pairs[(i * shape[1] + j) * shape[2] + int(arg[i, j])])
                for j in range(shape[1])] for i in range(shape[0])]
    blowup = None
    if nominal_bad.any():
        blowup = _describe(pairs[int(np.argmax(nominal_bad))])
    progress("paired simulation done", 1.0)
    return DynamicTable(tuple(plan.radii), tuple(plan.deltas), omega, omega_half, witness,
                        blowup, plan.horizon, 2 * N)


def _describe(pair: tuple[float, float, dict[str, np.ndarray], dict[str, np.ndarray]]
              ) -> dict[str, Any]:
    R, d, su, sv = pair

    def words(amp: float, shape: dict[str, np.ndarray]) -> str:
        if float(shape["freq"]) == 0.0:
            return f"constant {np.round(amp * shape['const'], 6).tolist()}"
        return f"{amp:g}·sin({float(shape['freq']):g} t + φ)"

    def params(amp: float, shape: dict[str, np.ndarray]) -> dict[str, Any]:
        # enough to replay the pair: u(t) = const + amp·sin(freq t + phase), per channel
        return {"const": (amp * shape["const"]).tolist(),
                "amplitude": (amp * shape["sin"]).tolist(),
                "freq": float(shape["freq"]), "phase": shape["phase"].tolist()}

    return {"R": R, "delta": d, "u": words(R, su), "v": words(d, sv),
            "u_signal": params(R, su), "v_signal": params(d, sv)}
