"""Whether the fixed-step engine can integrate a loop at all: |λ|·h against RK4's limit.

Classical RK4 is stable for hλ on the negative real axis down to −2.785 (on the imaginary
axis to ±2.83). A stable loop with a mode faster than that blows up numerically, and a
search would report a finite escape the loop does not have (x' = −x + 10⁶(r − x) at the
default step 10⁻³: hλ = −1000). Fast *unstable* modes are no such artefact: the loop
diverges anyway. The test looks at the Jacobian at the nominal start (x0, w = 0, t = 0)
only (at a kink, at every piece active there); a loop that turns stiff elsewhere is not
caught.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from nlverify.falsify.equilibria import piece_jacobians
from nlverify.falsify.simulate import Simulator
from nlverify.sim.compiled_model import sim_model
from nlverify.sim.stepping import make_grid

RK4_LIMIT = 2.78  # |hλ| below which RK4 is stable on the negative real axis (2.785)
SAFE = 2.0  # the step suggested keeps |hλ| at this


@dataclasses.dataclass(frozen=True)
class Stiffness:
    """The fastest stable mode at the nominal start and the engine's plant step."""

    eigenvalue: complex
    step: float

    @property
    def ratio(self) -> float:
        return abs(self.eigenvalue) * self.step

    def message(self) -> str:
        lam = self.eigenvalue
        shown = f"{lam.real:.3g}" if abs(lam.imag) < 1e-12 else f"{lam:.3g}"
        return (f"too stiff for the fixed-step engine: the loop's fastest stable mode at "
                f"the nominal start, lambda = {shown}, gives |lambda| h = {self.ratio:.3g} "
                f"with the plant step h = {self.step:.3g}, beyond RK4's stability limit "
                f"{RK4_LIMIT:g} (a simulation would blow up numerically and report an escape "
                f"the loop does not have); give checks.montecarlo.dt <= "
                f"{SAFE / abs(lam):.2g}")


def plant_step(sim: Simulator) -> float:
    """The engine's plant step h for the simulator's settings."""
    s = sim.settings()
    model = sim_model(sim.system, s.sampling)
    return make_grid(model, s.horizon, s.dt, s.substeps, s.transient,
                     s.divergence_threshold).h


def too_stiff(sim: Simulator) -> Stiffness | None:
    """The fastest stable mode when |λ|·h exceeds RK4's limit (continuous loops), else
    None. Sampled loops are left alone: their controller is not integrated with h."""
    if sim.options.engine == "reference":  # adaptive: stiffness costs time, not accuracy
        return None
    s = sim.settings()
    if sim_model(sim.system, s.sampling).mode != "continuous":
        return None
    loop = sim.system.loop
    if not loop.states:
        return None
    with np.errstate(all="ignore"):
        modes = [J for J in piece_jacobians(loop, 0.0, np.asarray(loop.x0, dtype=float),
                                            np.zeros(len(loop.w)))
                 if np.isfinite(J).all()]
    if not modes:
        return None
    eig = np.concatenate([np.linalg.eigvals(J) for J in modes])
    stable = eig[eig.real < 0]
    if stable.size == 0:
        return None
    fastest = complex(stable[np.argmax(np.abs(stable))])
    found = Stiffness(fastest, plant_step(sim))
    return found if found.ratio > RK4_LIMIT else None
