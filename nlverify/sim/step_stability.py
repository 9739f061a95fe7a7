"""Whether fixed-step RK4 is stable on a loop's modes at the plant step h.

RK4 multiplies a mode e^(λt) by R(hλ) = 1 + z + z²/2 + z³/6 + z⁴/24 (z = hλ) per step;
a mode the loop damps (Re λ < 0) that has |R(hλ)| > 1 grows numerically, and the
simulation diverges where the loop does not. The modes are the eigenvalues of the
Jacobian of the integrated part (the whole loop for a continuous controller, the plant
with the input held for a sampled one), taken at the given states; at a kink, one
piece's (:func:`nlverify.expr.selection.selection_jacobian`), not the average of the
pieces, which is the Jacobian of no mode at all.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import sympy as sp

from nlverify.expr.selection import selection_jacobian
from nlverify.model.system import T
from nlverify.sim.compiled_model import SimModel

SAFETY = 0.9  # the suggested step is this fraction of the largest stable one


def amplification(z: np.ndarray | complex) -> np.ndarray:
    """RK4's amplification factor R(z) of one step on y' = λy, z = hλ."""
    z = np.asarray(z, dtype=complex)
    return 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24


def largest_stable_step(eigenvalue: complex) -> float:
    """The largest h with |R(sλ)| ≤ 1 for every s in (0, h], for a mode with Re λ < 0.

    The first crossing of the region's boundary along the ray hλ is located on a fine
    grid of the ray (|hλ| ≤ 3 contains the region, which reaches 2.79 at most) and then
    bisected.
    """
    ray = np.linspace(0.0, 3.0 / abs(eigenvalue), 3001)[1:]
    outside = np.flatnonzero(np.abs(amplification(ray * eigenvalue)) > 1.0)
    hi = float(ray[outside[0]])
    lo = float(ray[outside[0] - 1]) if outside[0] > 0 else 0.0
    for _ in range(60):
        mid = (lo + hi) / 2
        if abs(amplification(mid * eigenvalue)) <= 1.0:
            lo = mid
        else:
            hi = mid
    return lo


@dataclasses.dataclass(frozen=True)
class StepWarning:
    """A damped mode that RK4 at step h amplifies, and a step that would do."""

    eigenvalue: complex
    step: float
    suggested: float

    def message(self) -> str:
        lam = self.eigenvalue
        shown = f"{lam.real:.4g}" if lam.imag == 0 else f"{lam.real:.4g} {lam.imag:+.4g}j"
        z = self.step * lam
        return (f"fixed-step RK4 is unstable on the loop's damped mode lambda = {shown}: "
                f"|R(h lambda)| = {abs(amplification(z)):.4g} > 1 with the plant step h = "
                f"{self.step:.4g} (|h lambda| = {abs(z):.3g}), so the simulation diverges "
                f"numerically; use dt <= {self.suggested:.3g}")


def rk4_instability(model: SimModel, h: float, states: np.ndarray) -> StepWarning | None:
    """The damped mode worst amplified by RK4 at step h, at any of the given loop states.

    Parameters
    ----------
    model
        The simulation model (its ``rhs`` group is what RK4 integrates).
    h
        The plant step.
    states
        (K, n) loop states at which to linearize (with zero disturbance and held input,
        t = 0, the nominal parameters).
    """
    group = model.rhs
    if not group.x:
        return None
    jac = selection_jacobian(group.exprs, group.x)
    args = [T, *group.x, *group.a, *model.w, *model.p]
    f = sp.lambdify(args, jac, modules="numpy")
    worst: StepWarning | None = None
    for x in np.atleast_2d(states):
        if not np.all(np.isfinite(x)):
            continue
        values = [0.0, *x[model.fast_index], *np.zeros(len(group.a) + len(model.w)),
                  *model.p_nominal]
        with np.errstate(all="ignore"):
            J = np.array(f(*values), dtype=complex)
        if not np.all(np.isfinite(J)):
            continue
        for lam in np.linalg.eigvals(J):
            if lam.real < 0 and abs(amplification(h * lam)) > 1.0:
                found = StepWarning(complex(lam), h, SAFETY * largest_stable_step(lam))
                if worst is None or found.suggested < worst.suggested:
                    worst = found
    return worst
