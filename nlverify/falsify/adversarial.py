"""Adversarial search: maximize the violation margin over biased sinusoids and d(0).

Each free channel j with bound b_j carries w_j(t) = c_j b_j + (1 − |c_j|) b_j
sin(2π f_j t + φ_j), so |w_j| ≤ b_j for every parameter value; c_j = ±1 are the constant
biases at the box vertices, c_j = 0 the full-amplitude sinusoids. Generated disturbances
start at g_i D_i with g_i ∈ [−1, 1]. scipy's differential evolution (seeded, one batched
simulation per generation) maximizes the margin of :func:`nlverify.falsify.simulate.margin`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

import numpy as np

from nlverify.falsify.cases import CaseBatch, initial_states
from nlverify.falsify.simulate import Simulator, margin
from nlverify.model.system import ClosedLoop
from nlverify.progress import no_progress
from nlverify.sim.disturbances import DisturbanceBatch, family_options


def _dims(loop: ClosedLoop) -> tuple[np.ndarray, np.ndarray]:
    free = np.flatnonzero(loop.w_bound > 0)
    gen = np.flatnonzero(np.asarray(loop.generated_initial_bound) > 0)
    return free, gen


def parameter_bounds(loop: ClosedLoop, fmin: float, fmax: float
                     ) -> list[tuple[float, float]]:
    """The search box: (c, log f, φ) per free channel, then g per generated channel,
    with the frequency f in [fmin, fmax] Hz."""
    free, gen = _dims(loop)
    return ([(-1.0, 1.0)] * len(free) + [(math.log(fmin), math.log(fmax))] * len(free)
            + [(0.0, 2 * math.pi)] * len(free) + [(-1.0, 1.0)] * len(gen))


def cases_from_parameters(loop: ClosedLoop, z: np.ndarray) -> CaseBatch:
    """The cases of parameter vectors z, shape (S, dims)."""
    z = np.atleast_2d(z)
    free, gen = _dims(loop)
    S, m, k = len(z), len(loop.w), len(free)
    c, logf, phase, g = z[:, :k], z[:, k:2 * k], z[:, 2 * k:3 * k], z[:, 3 * k:]
    b = loop.w_bound[free]
    offset = np.zeros((S, m))
    amplitude, frequency, phases = np.zeros((S, 1, m)), np.zeros((S, 1, m)), np.zeros((S, 1, m))
    offset[:, free] = c * b
    amplitude[:, 0, free] = (1.0 - np.abs(c)) * b
    frequency[:, 0, free] = np.exp(logf)
    phases[:, 0, free] = phase
    batch = DisturbanceBatch("adversarial", {"offset": offset, "amplitude": amplitude,
                                             "frequency": frequency, "phase": phases}, m)
    generated = np.zeros((S, len(loop.generated_states)))
    generated[:, gen] = g * np.asarray(loop.generated_initial_bound)[gen]
    return CaseBatch("optimizer", batch, initial_states(loop, generated), np.arange(S))


def optimize(sim: Simulator, seed: int, sinusoid: Mapping[str, float]
             ) -> tuple[CaseBatch, dict[str, float]]:
    """Run the optimizer over biased sinusoids in the frequency range of the campaign's
    sinusoid family (``sinusoid``: its options); returns its best cases (best first) and
    what it cost."""
    o = sim.options
    loop = sim.system.loop
    options, _ = family_options("sinusoid", dict(sinusoid))
    bounds = parameter_bounds(loop, options["fmin"], options["fmax"])
    if not bounds or o.optimizer_iterations == 0:
        return cases_from_parameters(loop, np.zeros((0, len(bounds)))), {"evaluations": 0}
    seen: list[tuple[np.ndarray, np.ndarray]] = []
    quiet = dataclasses.replace(sim, progress=no_progress)  # progress per generation only

    def objective(z: np.ndarray) -> np.ndarray:
        params = np.asarray(z).T  # vectorized: z is (dims, S)
        score = margin(quiet.run(cases_from_parameters(loop, params), exits=False), o)
        seen.append((params, score))
        # deferred updating: one call per generation, maxiter + 1 in all
        sim.progress(f"generation {len(seen)} of {o.optimizer_iterations + 1}",
                     len(seen) / (o.optimizer_iterations + 1))
        return -score

    # deferred: scipy.optimize costs a tenth of a second to import, and only runs use it
    from scipy.optimize import differential_evolution

    result = differential_evolution(
        objective, bounds, maxiter=o.optimizer_iterations, popsize=o.optimizer_population,
        rng=np.random.default_rng(np.random.SeedSequence([seed, 0xADE])), polish=False,
        vectorized=True, updating="deferred", tol=0.0, init="latinhypercube")
    params = np.concatenate([p for p, _ in seen])
    scores = np.concatenate([s for _, s in seen])
    best = np.argsort(-scores, kind="stable")[: o.candidates]
    cost = {"evaluations": float(len(scores)), "generations": float(result.nit),
            "best_margin": float(scores[best[0]])}
    return cases_from_parameters(loop, params[best]), cost
