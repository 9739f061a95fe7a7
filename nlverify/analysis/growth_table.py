"""Numerical incremental-stability analysis of algebraic maps.

ω(δ, R) = sup{‖H(u + v) − H(u)‖∞ : ‖u‖∞ <= R, ‖v‖∞ <= δ} is estimated on log-spaced R by
vectorized sampling (uniform, log-uniform in magnitude, box vertices, and the witnesses
of the previous radius, since the boxes are nested), refined by bounded local optimization
from the best samples. The growth exponent p of ω in R is the slope of a log-log fit on
the large-R part of the table.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import sympy as sp

from nlverify.expr.compile import VectorFunction, compile_vector
from nlverify.progress import Progress, no_progress

DEFAULT_RADII = tuple(float(r) for r in np.logspace(0, 4, 9))
DEFAULT_DELTAS = (0.1, 1.0, 10.0)



@dataclasses.dataclass(frozen=True)
class SamplingPlan:
    """How hard to look: ``samples`` random pairs per (δ, R), ``refine`` local searches."""

    radii: tuple[float, ...] = DEFAULT_RADII
    deltas: tuple[float, ...] = DEFAULT_DELTAS
    samples: int = 4000
    refine: int = 6
    seed: int = 0


@dataclasses.dataclass(frozen=True)
class GrowthTable:
    """ω(δ, R) with its witnesses; ``omega[i, j]`` is for ``deltas[i]``, ``radii[j]``."""

    radii: tuple[float, ...]
    deltas: tuple[float, ...]
    omega: np.ndarray
    witness_u: np.ndarray  # (n_delta, n_radius, n_inputs)
    witness_v: np.ndarray
    evaluations: int
    non_finite: int
    non_finite_example: tuple[float, ...] | None
    nan: int = 0  # non-finite values that are NaN (outside a domain), not overflow
    non_finite_cells: np.ndarray | None = None  # (n_delta, n_radius) counts
    nan_cells: np.ndarray | None = None  # (n_delta, n_radius) counts of NaN values
    parameters: tuple[sp.Symbol, ...] = ()  # sampled, never perturbed (e.g. the time t)
    witness_p: np.ndarray | None = None  # (n_delta, n_radius, n_parameters)

    def exponent(self, i: int) -> float:
        """Growth exponent p of ω(δ_i, ·): log-log slope over the large-R part, on the
        radii below the first overflow (beyond it ω is only the largest finite value)."""
        k = self.finite_radii()
        if k < 2:
            return math.nan
        return growth_exponent(self.radii[:k], self.omega[i, :k])

    def overflow_cells(self) -> np.ndarray:
        """(n_delta, n_radius) counts of non-finite values that are not NaN (overflow)."""
        shape = self.omega.shape
        cells = self.non_finite_cells if self.non_finite_cells is not None else np.zeros(shape)
        nan = self.nan_cells if self.nan_cells is not None else np.zeros(shape)
        return np.asarray(cells - nan)

    def finite_radii(self) -> int:
        """How many of the smallest radii had no overflow, for every δ."""
        if self.non_finite_cells is None:
            return len(self.radii) if not self.non_finite else 0
        clean = (self.overflow_cells() == 0).all(axis=0)
        return int(np.argmin(clean)) if not clean.all() else len(self.radii)

    def to_json(self) -> dict[str, Any]:
        # a cell where values overflowed has no meaningful sup: shown as not finite
        over = self.overflow_cells() > 0
        return {
            "radii": list(self.radii), "deltas": list(self.deltas),
            "omega": [[float(w) if np.isfinite(w) and not o else None
                       for w, o in zip(row, orow, strict=True)]
                      for row, orow in zip(self.omega, over, strict=True)],
            "exponents": [p if np.isfinite(p := self.exponent(i)) else None
                          for i in range(len(self.deltas))],
            "evaluations": self.evaluations, "non_finite": self.non_finite,
        }


def growth_exponent(radii: Sequence[float], omega: Sequence[float] | np.ndarray) -> float:
    """Slope of log ω against log R over the upper half of the radii (at least 3 points).

    Example
    -------
    >>> round(growth_exponent([1, 10, 100, 1000], [2, 20, 200, 2000]), 6)
    1.0
    """
    r = np.asarray(radii, dtype=float)
    w = np.asarray(omega, dtype=float)
    k = min(len(r), max(3, (len(r) + 1) // 2))
    r, w = r[-k:], w[-k:]
    if len(r) < 2 or np.all(w <= 1e-300):
        return 0.0
    if np.ptp(np.log(r)) < 1e-9:  # one radius repeated: no slope to fit
        return math.nan
    slope = np.polyfit(np.log(r), np.log(np.maximum(w, 1e-300)), 1)[0]
    return float(slope)


def difference_function(inputs: Sequence[sp.Symbol], outputs: Sequence[sp.Expr],
                        parameters: Sequence[sp.Symbol] = ()) -> VectorFunction:
    """Compile (u, v, p) ↦ H(u + v, p) − H(u, p), simplified so that it does not cancel at
    large u; the parameters p (e.g. the time t of a time-varying map) are not perturbed."""
    vs = [sp.Symbol(f"_v{i}", real=True) for i in range(len(inputs))]
    shift = dict(zip(inputs, [u + v for u, v in zip(inputs, vs, strict=True)], strict=True))
    diffs = [_expanded(o.xreplace(shift) - o) for o in outputs]
    return compile_vector(diffs, [*inputs, *vs, *parameters], simplify=False)


def _expanded(expr: sp.Expr) -> sp.Expr:
    """Polynomial cancellation made exact, without exp(a + b) -> exp(a)·exp(b), which would
    turn 0·∞ into NaN at large |u|; kept as written when expanding blows the size up."""
    try:
        expanded = sp.expand(expr, power_exp=False, power_base=False, log=False)
    except (ValueError, TypeError, RecursionError):
        return expr
    return expanded if sp.count_ops(expanded) <= 3 * sp.count_ops(expr) + 8 else expr


class _Evaluator:
    """Sup-norm increments for batches of (u, v) (and parameter values p), counting
    non-finite values."""

    def __init__(self, inputs: Sequence[sp.Symbol], outputs: Sequence[sp.Expr],
                 parameters: Sequence[sp.Symbol] = ()) -> None:
        self.diff = difference_function(inputs, outputs, parameters)
        self.value = compile_vector(list(outputs), [*inputs, *parameters])
        self.n = len(inputs)
        self.evaluations = 0
        self.non_finite = 0
        self.nan = 0
        self.example: tuple[float, ...] | None = None

    def __call__(self, u: np.ndarray, v: np.ndarray, p: np.ndarray | None = None
                 ) -> np.ndarray:
        p = np.zeros((len(u), 0)) if p is None else p
        d = self.diff(*u.T, *v.T, *p.T)
        h = self.value(*u.T, *p.T)
        with np.errstate(invalid="ignore"):
            norm = np.max(np.abs(d), axis=0)
        bad = ~np.isfinite(norm) | ~np.isfinite(h).all(axis=0)
        self.evaluations += len(u)
        if bad.any():
            self.non_finite += int(bad.sum())
            # NaN in a value means outside a domain; inf − inf in the difference is overflow
            shifted = self.value(*(u[bad] + v[bad]).T, *p[bad].T)
            self.nan += int((np.isnan(h[:, bad]).any(axis=0)
                             | np.isnan(shifted).any(axis=0)).sum())
            if self.example is None:
                k = int(np.argmax(bad))
                point = u[k] if not np.isfinite(h[:, k]).all() else u[k] + v[k]
                self.example = tuple(float(x) for x in point)
        return np.where(bad, -np.inf, norm)


def _candidates(rng: np.random.Generator, n: int, count: int, radius: float, delta: float,
                carried: np.ndarray, ranges: Sequence[tuple[float, float]]
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    q = max(count // 4, 1)
    uniform = rng.uniform(-radius, radius, size=(q, n))
    # log-uniform magnitudes reach the small-|u| region where bounded maps move most
    low = np.log10(min(1e-3, radius))
    logmag = 10.0 ** rng.uniform(low, np.log10(radius), size=(2 * q, n))
    logmag *= rng.choice([-1.0, 1.0], size=logmag.shape)
    vertices = radius * rng.choice([-1.0, 1.0], size=(q, n))
    u = np.vstack([uniform, logmag, vertices, carried, np.zeros((1, n))])
    # half the pairs on the vertices of v's box (where monotone maps move most)
    v = np.asarray(rng.uniform(-delta, delta, size=u.shape))
    v[::2] = delta * rng.choice([-1.0, 1.0], size=v[::2].shape)
    # parameters uniform in their range, a quarter of them at its ends (t = horizon)
    p = np.column_stack([np.where(rng.random(len(u)) < 0.25, rng.choice([lo, hi], len(u)),
                                  rng.uniform(lo, hi, size=len(u))) for lo, hi in ranges]
                        ) if ranges else np.zeros((len(u), 0))
    return u, v, p


def _refine(evaluate: _Evaluator, u0: np.ndarray, v0: np.ndarray, p0: np.ndarray,
            radius: float, delta: float) -> tuple[float, np.ndarray, np.ndarray]:
    """Local maximization from (u0, v0) in scaled coordinates z = (u / R, v / δ), with the
    parameter values p0 held fixed.

    L-BFGS-B on the box [-1, 1]^(2n); the value and its central-difference gradient come
    from one batched evaluation, so each iteration costs one vectorized call.
    """
    n = len(u0)
    scale = np.concatenate([np.full(n, radius), np.full(n, delta)])
    h = 1e-7
    steps = np.vstack([np.zeros(2 * n), h * np.eye(2 * n), -h * np.eye(2 * n)])

    def negative(z: np.ndarray) -> tuple[float, np.ndarray]:
        if not np.all(np.isfinite(z)):
            return 0.0, np.zeros(2 * n)
        points = np.clip(z + steps, -1.0, 1.0) * scale
        values = evaluate(points[:, :n], points[:, n:], np.tile(p0, (len(points), 1)))
        if not np.all(np.isfinite(values)):
            return 0.0, np.zeros(2 * n)
        width = (np.clip(z + h, -1, 1) - np.clip(z - h, -1, 1))
        with np.errstate(over="ignore", invalid="ignore"):
            grad = (values[1:2 * n + 1] - values[2 * n + 1:]) / np.where(width > 0, width, 1.0)
        return -float(values[0]), -np.where(np.isfinite(grad), grad, 0.0)

    z0 = np.concatenate([u0 / radius, v0 / delta])
    import scipy.optimize  # deferred: costs a tenth of a second to import

    result = scipy.optimize.minimize(negative, z0, jac=True, method="TNC",
                                     bounds=[(-1.0, 1.0)] * (2 * n),
                                     options={"maxfun": 60})
    z = np.clip(result.x if np.all(np.isfinite(result.x)) else z0, -1.0, 1.0) * scale
    u, v = z[:n], z[n:]
    return float(evaluate(u[None, :], v[None, :], p0[None, :])[0]), u, v


def estimate_growth(inputs: Sequence[sp.Symbol], outputs: Sequence[sp.Expr],
                    plan: SamplingPlan, progress: Progress = no_progress,
                    parameters: Sequence[tuple[sp.Symbol, float, float]] = ()
                    ) -> GrowthTable:
    """Estimate ω(δ, R) for every δ and R of ``plan``, with a witness (u, v) for each.

    ``parameters`` are symbols (symbol, lo, hi) the map also depends on, such as the time t
    of a time-varying map: sampled uniformly in [lo, hi], never perturbed; ω is the sup over
    them too.

    Example
    -------
    >>> y = sp.Symbol("y", real=True)
    >>> table = estimate_growth([y], [y**2], SamplingPlan(radii=(1.0, 10.0), deltas=(1.0,)))
    >>> round(float(table.omega[0, 1]), 6)  # 2 R δ + δ²
    21.0
    """
    n, m = len(inputs), len(parameters)
    symbols = tuple(s for s, _, _ in parameters)
    ranges = [(float(lo), float(hi)) for _, lo, hi in parameters]
    evaluate = _Evaluator(inputs, outputs, symbols)
    radii = tuple(sorted(float(r) for r in plan.radii))
    deltas = tuple(float(d) for d in plan.deltas)
    omega = np.zeros((len(deltas), len(radii)))
    wu = np.zeros((len(deltas), len(radii), n))
    wv = np.zeros((len(deltas), len(radii), n))
    wp = np.zeros((len(deltas), len(radii), m))
    cells = np.zeros((len(deltas), len(radii)), dtype=int)
    nan_cells = np.zeros((len(deltas), len(radii)), dtype=int)
    rng = np.random.default_rng(np.random.SeedSequence([plan.seed, 0x1AC]))
    total = len(deltas) * len(radii)
    for i, delta in enumerate(deltas):
        carried_u, carried_p = np.zeros((0, n)), np.zeros((0, m))
        best = (-np.inf, np.zeros(n), np.zeros(n), np.zeros(m))
        for j, radius in enumerate(radii):
            progress(f"omega(delta={delta:g}, R={radius:g})", (i * len(radii) + j) / total)
            before, before_nan = evaluate.non_finite, evaluate.nan
            u, v, p = _candidates(rng, n, plan.samples, radius, delta, carried_u, ranges)
            # the previous witnesses keep their parameter values (the boxes are nested)
            p[len(u) - 1 - len(carried_u):len(u) - 1] = carried_p
            values = evaluate(u, v, p)
            order = np.argsort(values)[::-1][:plan.refine]
            if values[order[0]] > best[0]:
                best = (float(values[order[0]]), u[order[0]], v[order[0]], p[order[0]])
            for k in order:
                if not np.isfinite(values[k]):
                    continue
                value, ru, rv = _refine(evaluate, u[k], v[k], p[k], radius, delta)
                if value > best[0]:
                    best = (value, ru, rv, p[k])
            omega[i, j], wu[i, j], wv[i, j], wp[i, j] = best
            cells[i, j] = evaluate.non_finite - before
            nan_cells[i, j] = evaluate.nan - before_nan
            carried_u = np.vstack([u[order], best[1][None, :]])
            carried_p = np.vstack([p[order], best[3][None, :]])
    progress("omega done", 1.0)
    return GrowthTable(radii, deltas, omega, wu, wv, evaluate.evaluations, evaluate.non_finite,
                       evaluate.example, evaluate.nan, cells, nan_cells, symbols, wp)
