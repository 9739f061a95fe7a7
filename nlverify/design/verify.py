"""Re-checks of the design on dense samples: the sign of β and |Δ(x, d)| ≤ φ_Δ(x).

The states are drawn around the tracked equilibrium x_r at radii 10⁻³ … 10³ (log-spaced,
random directions and the coordinate axes), the disturbances at every vertex of the box
(where a bound that is tight is reached) and inside it; seeds follow the project's rule
(``SeedSequence``), so a check is reproducible.
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import sympy as sp

from nlverify.design.bound import NoBound, lower_bound
from nlverify.design.form import CanonicalPlant
from nlverify.errors import ModelError
from nlverify.expr.compile import compile_vector
from nlverify.expr.functions import jumps
from nlverify.model.system import R

MAX_VERTICES = 1024
INTERIOR = 16  # random disturbance points inside the box, besides the vertices


@dataclasses.dataclass(frozen=True)
class SignCheck:
    """sgn β, and whether |β_d| ≥ L > 0 was proved (the rules of design/bound.py: sympy
    for expressions of the states, arb enclosures for numbers and functions of the
    disturbances alone) or only seen on samples, and then why not proved."""

    sign: int
    proved: bool
    lower: str  # the proved lower bound L(x), or "" when only sampled
    samples: int
    why: str = ""  # why no lower bound was proved

    def describe(self) -> str:
        word = "positive" if self.sign > 0 else "negative"
        if self.proved:
            return f"β is {word} for every admissible d: |β| ≥ {self.lower} > 0 (proved)"
        return f"β is {word} on {self.samples} samples (not proved: {self.why})"


@dataclasses.dataclass(frozen=True)
class BoundCheck:
    """The sampled check of |Δ| ≤ φ_Δ: points, the largest ratio |Δ|/φ_Δ seen."""

    samples: int
    worst_ratio: float
    skipped: int  # points where Δ or φ_Δ is not finite (overflow far out)

    def describe(self) -> str:
        return (f"|Δ| ≤ φ_Δ re-checked at {self.samples} points (states × disturbances), "
                f"largest |Δ|/φ_Δ = {self.worst_ratio:.6g}")


def state_samples(plant: CanonicalPlant, count: int, seed: int) -> np.ndarray:
    """Points x = x_r + ρ·direction, shape (count, n)."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0xDA]))
    n = plant.n
    radii = np.logspace(-3, 3, 13)
    axes = np.vstack([np.eye(n), -np.eye(n)])
    per_radius = max(1, count // len(radii) - len(axes))
    dirs = rng.standard_normal((per_radius, n))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    dirs = np.vstack([axes, dirs])
    x_ref = np.array([float(e.xreplace({R: plant.r_value})) for e in plant.x_ref])
    return np.vstack([x_ref + rho * dirs for rho in radii])


def disturbance_samples(plant: CanonicalPlant, seed: int) -> np.ndarray:
    """Box vertices (all, or MAX_VERTICES random ones), the origin and interior points."""
    bound = np.array([float(b) for b in plant.w_bound])
    m = len(bound)
    if m == 0:
        return np.zeros((1, 0))
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0xB0]))
    if 2 ** m <= MAX_VERTICES:
        signs = np.array(list(itertools.product((-1.0, 1.0), repeat=m)))
    else:
        signs = rng.choice((-1.0, 1.0), size=(MAX_VERTICES, m))
    inside = rng.uniform(-1.0, 1.0, size=(INTERIOR, m))
    return np.vstack([signs, np.zeros((1, m)), inside]) * bound


def _grid(plant: CanonicalPlant, samples: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    x = state_samples(plant, samples, seed)
    w = disturbance_samples(plant, seed)
    xs = np.repeat(x, len(w), axis=0)
    ws = np.tile(w, (len(x), 1))
    return xs, ws


def _evaluate(plant: CanonicalPlant, exprs: list[sp.Expr], xs: np.ndarray, ws: np.ndarray
              ) -> np.ndarray:
    fn = compile_vector(exprs, [*plant.states, R, *plant.w])
    return fn(*xs.T, float(plant.r_value), *ws.T)


def check_beta_sign(plant: CanonicalPlant, samples: int, seed: int) -> SignCheck:
    """The sign of β_d: constant over the states and the box, or a ModelError.

    Proved when the rules of :func:`lower_bound` show a positive lower bound of |β_d|
    and β_d is continuous (no jump, nlverify.expr.functions: a β that jumps can change
    sign without vanishing); always also checked on the samples.
    """
    at_ref = plant.beta.xreplace({**dict(zip(plant.states, plant.x_ref, strict=True))})
    value = float(at_ref.xreplace({R: plant.r_value}))
    if not np.isfinite(value) or value == 0:
        raise ModelError(f"β = {plant.beta} is zero (or undefined) at the reference: the "
                         "input has no effect there, so the plant is not in the class",
                         field="plant.dynamics")
    sign = 1 if value > 0 else -1
    box = dict(zip(plant.w, plant.w_bound, strict=True))
    lower, why = "", ""
    jumping = sorted(jumps(plant.beta_d), key=sp.default_sort_key)
    if jumping:
        why = f"β jumps at {jumping[0]} = 0, so it may change sign without vanishing"
    else:
        try:
            lower = str(lower_bound(plant.beta_d, box))
        except NoBound as exc:
            why = f"{exc.why}: {exc.term}"
    xs, ws = _grid(plant, samples, seed)
    beta = _evaluate(plant, [plant.beta_d], xs, ws)[0]
    bad = np.flatnonzero(~(sign * beta > 0) & np.isfinite(beta))
    if bad.size:
        k = bad[0]
        raise ModelError(f"β = {plant.beta_d} changes sign or vanishes (at x = "
                         f"{xs[k].tolist()}, d = {ws[k].tolist()}: {beta[k]:.6g}); the design "
                         "needs β of one sign for every state and admissible disturbance",
                         field="plant.dynamics")
    return SignCheck(sign, bool(lower), lower, len(xs), why)


def check_bound(plant: CanonicalPlant, delta: sp.Expr, phi: sp.Expr, samples: int,
                seed: int) -> BoundCheck:
    """|Δ(x, d)| ≤ φ_Δ(x) at every sample, or a ModelError naming the first violation."""
    xs, ws = _grid(plant, samples, seed)
    values = _evaluate(plant, [delta, phi], xs, ws)
    size, bound = np.abs(values[0]), values[1]
    finite = np.isfinite(size) & np.isfinite(bound)
    bad = np.flatnonzero(finite & (size > bound))
    if bad.size:
        k = bad[0]
        raise ModelError(f"the bound φ_Δ = {phi} fails its re-check at x = {xs[k].tolist()}, "
                         f"d = {ws[k].tolist()}: |Δ| = {size[k]:.17g} > φ_Δ = "
                         f"{bound[k]:.17g}", field="plant.dynamics")
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(bound[finite] > 0, size[finite] / bound[finite], 0.0)
    return BoundCheck(int(finite.sum()), float(ratio.max(initial=0.0)),
                      int((~finite).sum()))
