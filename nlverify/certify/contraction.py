"""Contraction (incremental exponential stability) by a metric LMI on a box.

Each entry of the Jacobian ∂f/∂x over the region (states in a box, disturbances in
theirs) is bounded outward by interval arithmetic, so every J(x, w) there lies in the
interval matrix, the convex hull of its vertex matrices. P ≻ 0 with JᵀP + PJ ⪯ −2cP at
every vertex then gives, for any two trajectories that stay in the (convex) region,
|δx(t)|_P ≤ e^{−ct}|δx(0)|_P + ‖P^{1/2}B‖ sup|δw| / c when ∂f/∂w = B is constant.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Mapping

import numpy as np
import sympy as sp

from nlverify.certify.intervals import NoInterval, bound
from nlverify.certify.linear import LinearCertificate, decay_rate
from nlverify.certify.loop import CertLoop

MAX_UNCERTAIN = 10  # at most 2^10 vertex matrices


@dataclasses.dataclass(frozen=True)
class Contraction:
    """The rate c (NaN: none), its metric, the region and the incremental gain bounds."""

    certificate: LinearCertificate | None
    region: dict[str, list[float]]
    slopes: dict[str, list[float]]  # the range of each non-constant Jacobian entry
    vertices: int
    gain: float  # sup|δx|₂ / sup|δw|₂ ultimately (NaN when ∂f/∂w is not constant)
    overshoot: float  # sqrt(cond P): |δx(t)| ≤ overshoot e^{−ct} |δx(0)|
    reason: str = ""


def contraction(cl: CertLoop, region: Mapping[str, tuple[float, float]]) -> Contraction:
    """The contraction certificate of the loop on ``region`` (absolute state boxes)."""
    box: dict[sp.Symbol, tuple[float, float]] = {}
    for s, c in zip(cl.states, cl.center, strict=True):
        lo, hi = region[s.name]
        box[s] = (lo - float(c), hi - float(c))
    for s, b in zip(cl.w, cl.w_bound, strict=True):
        box[s] = (-float(b), float(b))
    shown = {s.name: [float(v) for v in region[s.name]] for s in cl.states}
    J = sp.Matrix(cl.rhs).jacobian(sp.Matrix(cl.states))
    n = len(cl.states)
    ranges: dict[tuple[int, int], tuple[float, float]] = {}
    try:
        for i, j in itertools.product(range(n), repeat=2):
            entry = J[i, j]
            if entry.free_symbols:
                ranges[(i, j)] = bound(entry, box)
    except NoInterval as exc:
        return Contraction(None, shown, {}, 0, float("nan"), float("nan"),
                           f"the Jacobian has no interval bound on the region: {exc}")
    uncertain = [k for k, (lo, hi) in ranges.items() if lo != hi]
    if len(uncertain) > MAX_UNCERTAIN:
        return Contraction(None, shown, {}, 0, float("nan"), float("nan"),
                           f"{len(uncertain)} Jacobian entries vary on the region; at most "
                           f"{MAX_UNCERTAIN} give vertex matrices")
    base = np.array(J.xreplace({s: 0 for s in box}).evalf(), dtype=float)
    for k, (lo, _) in ranges.items():
        base[k] = lo
    vertices = []
    for choice in itertools.product((0, 1), repeat=len(uncertain)):
        vertex = base.copy()
        for k, pick in zip(uncertain, choice, strict=True):
            vertex[k] = ranges[k][pick]
        vertices.append(vertex)
    names = [s.name for s in cl.states]
    slopes = {f"d{names[i]}'/d{names[j]}": list(r) for (i, j), r in ranges.items()}
    cert = decay_rate(vertices)
    gain, overshoot = float("nan"), float("nan")
    if cert.proved and cert.P is not None:
        eig = np.linalg.eigvalsh(cert.P)
        overshoot = float(np.sqrt(eig[-1] / eig[0])) * (1 + 1e-9)
        B = sp.Matrix(cl.rhs).jacobian(sp.Matrix(cl.w)) if cl.w else sp.zeros(n, 0)
        if cl.w and not any(e.free_symbols for e in B):
            root = np.linalg.cholesky(cert.P).T  # P = RᵀR, |R v| = |v|_P
            spread = float(np.linalg.norm(root @ np.array(B.evalf(), dtype=float), 2))
            gain = spread / (cert.rate * float(np.sqrt(eig[0]))) * (1 + 1e-9)
    return Contraction(cert, shown, slopes, len(vertices), gain, overshoot,
                       "" if cert.proved else cert.reason)
