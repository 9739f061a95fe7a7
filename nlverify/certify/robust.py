"""Robust regions of piecewise-polynomial loops under box-bounded disturbances, by SOS.

With V = ξᵀPξ (ξ = x − x*), the box |w_i| ≤ b_i and two levels 0 < c_in ≤ c_out, on
every piece of the loop

    −V' − εV = σ₀ + σ₁(V − c_in) + σ₂(c_out − V) + σ₃(V − c_in)(c_out − V) + Σ σ_k g_k

with g_k the box, the piece's conditions and their pairwise products (as for the ultimate
bound, :func:`nlverify.certify.bounded.pieces_of`, with the same replacement by the box's
vertices where the target is concave in w) and, where a region box is given, its faces
(x_i − lo_i)(hi_i − x_i). Then V' ≤ −εV < 0 on the shell c_in ≤ V ≤ c_out for every
admissible w: V decreases on the boundaries of {V ≤ c_out} and {V ≤ c_in}, so no
trajectory leaves either, and one starting in the shell enters {V ≤ c_in} by
t = ln(c_out/c_in)/ε. A loop that is only locally stable has such a shell where it has no
global ultimate bound. A region box (a loop whose polynomial model holds only there) caps
c_out so that {V ≤ c_out} lies inside it, and its faces join the S-procedure.

The search, each step an SOS program of one moving level (sos.SosFamily):

1. a seed level c where the thin shell c ≤ V ≤ c passes, tried at the levels where V' + εV
   is negative at every sample of {V = c} and of the box of w (the samples only choose
   where to look; the SOS program decides);
2. c_out = u·c, the largest u ≥ 1 the solver finds feasible with c_in = c, by bracketing
   and bisection (bounded.search_level);
3. c_in = t·c_out, the smallest t ≤ 1 with that c_out, likewise, and the exact
   re-verification of the pair (sos.verify: rounding, projection, exact LDLᵀ).

Feasibility is monotone in the shell (a thinner shell keeps any certificate), so each
stage's bisection is sound; the pair reported is one whose identities hold in rationals.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Mapping
from fractions import Fraction

import numpy as np

from nlverify.certify import exact
from nlverify.certify.bounded import (
    Feasible,
    LevelCertificate,
    Program,
    Search,
    level_certificate,
    level_feasibility,
    pieces_of,
    programs_of,
    quadratic,
    search_level,
)
from nlverify.certify.loop import CertLoop
from nlverify.certify.polynomial import Poly, combine, constant, multiply, variable
from nlverify.certify.sos import SosResult, TooLarge
from nlverify.expr.compile import as_expr, compile_vector

_FLOOR = Fraction(1, 10 ** 6)  # c_in ≥ 10⁻⁶ c_out, and seeds from 10⁻⁶ (V normalized)
_LEVELS = 48  # log-spaced levels sampled for the seed
_DIRECTIONS = 256  # random directions of the samples on each level set (and the axes)
_SEEDS = 3  # seed levels tried by SOS, best sampled first
_MAX_CORNERS = 8  # at most 2^8 vertices of the box of w sampled (else random ones)
_RETRIES = 2  # values of c_out tried when the exact re-verification of the pair fails

Shell = tuple[tuple[str, Poly, Poly], ...]
Region = Mapping[str, tuple[Fraction, Fraction]]


@dataclasses.dataclass(frozen=True)
class RobustCertificate:
    """The certified shell: ``outer`` holds c_out as its level (None: none found) with
    the solver's story and the exact multipliers; ``inner`` is c_in."""

    outer: LevelCertificate
    inner: Fraction | None


def robust_levels(cert_loop: CertLoop, P: exact.RationalMatrix, *, epsilon: float,
                  max_level: float, tolerance: float, region: Region | None = None
                  ) -> RobustCertificate:
    """The largest c_out and then the smallest c_in of a certified shell of V = ξᵀPξ (see
    the module docstring); ``region``: state name → [lo, hi] in the loop's own
    coordinates, a box that {V ≤ c_out} must lie in."""
    n, ns = len(cert_loop.variables), len(cert_loop.states)
    V = quadratic(P, n, ns)
    eps = exact.rational(epsilon)
    top = exact.rational(max_level)
    faces: Shell = ()
    if region:
        cap, faces, why = _region(cert_loop, P, region)
        if cap is None:
            return _none(P, why)
        top = min(top, cap)
    try:
        pieces = pieces_of(cert_loop, V, with_box=True)

        def programs(shell: Shell) -> list[Program]:
            out = []
            for piece in pieces:
                target = combine((Fraction(-1), piece.vdot), (-eps, V))
                out += programs_of(cert_loop, piece, target, {}, (*shell, *faces))
            return out

        seeds, why = seed_levels(cert_loop, P, float(eps), float(_FLOOR), float(top))
        search = Search()
        thin = level_feasibility(programs(_shell(V, n, (Fraction(0), Fraction(1)),
                                                (Fraction(0), Fraction(1)))))
        seed = next((c for c in seeds if search.run(thin, c)[0]), None)
        if seed is None:
            return _none(P, why or f"no seed level passes (Clarabel: {search.statuses()})",
                         search)
        # 2: c_out = u·seed, u ≥ 1 (the solver's word; the pair is checked exactly below)
        outward = level_feasibility(programs(_shell(V, n, (seed, Fraction(0)),
                                                          (Fraction(0), seed))))
        cap = top / seed

        def grow(u: Fraction, check: bool) -> tuple[bool, list[SosResult]]:
            if u < 1 or u > cap:
                return False, []
            return outward(u, False)

        _, _, out_search = search_level(grow, 16 * cap, Fraction(1), tolerance,
                                        smallest=False)
        _merge(search, out_search, seed)
        outers = sorted({u * seed for u, ok, _ in out_search.tried if ok}, reverse=True)
        for c_out in outers[:_RETRIES]:
            # 3: c_in = t·c_out, t ≤ 1, re-verified exactly
            final = programs(_shell(V, n, (Fraction(0), c_out), (c_out, Fraction(0))))
            inward = level_feasibility(final)

            def shrink(t: Fraction, check: bool, inward: Feasible = inward
                       ) -> tuple[bool, list[SosResult]]:
                if t > 1 or t <= 0:
                    return False, []
                return inward(t, check)

            t, results, in_search = search_level(shrink, Fraction(16), _FLOOR, tolerance,
                                                 smallest=True)
            _merge(search, in_search, c_out)
            if t is not None:
                return RobustCertificate(
                    level_certificate(P, c_out, results, search, final), t * c_out)
    except TooLarge as exc:
        return _none(P, f"too large: {exc}")
    return _none(P, "the solver's solutions did not pass the exact re-verification", search)


def _shell(V: Poly, n: int, inner: tuple[Fraction, Fraction], outer: tuple[Fraction, Fraction]
           ) -> Shell:
    """V − c_in ≥ 0 and c_out − V ≥ 0 with each level c = fixed + moving·s (s the family's
    level), and their product where at most one level moves (it is then affine in s)."""
    one = constant(1, n)
    a1, b1 = combine((Fraction(1), V), (-inner[0], one)), constant(-inner[1], n)
    a2, b2 = combine((Fraction(-1), V), (outer[0], one)), constant(outer[1], n)
    shell = [("V - c_in", a1, b1), ("c_out - V", a2, b2)]
    if not (inner[1] and outer[1]):
        shell.append(("(V - c_in) (c_out - V)", multiply(a1, a2),
                      combine((Fraction(1), multiply(a1, b2)), (Fraction(1), multiply(b1, a2)))))
    return tuple(shell)


def _region(cert_loop: CertLoop, P: exact.RationalMatrix, region: Region
            ) -> tuple[Fraction | None, Shell, str]:
    """The largest c with {V ≤ c} inside the region (exact: x*_i ± √(c (P⁻¹)_ii) within
    [lo_i, hi_i]) and the region's faces over ξ; None with the reason when x* is not
    strictly inside."""
    n = len(cert_loop.variables)
    inverse = exact.inverse(P)
    cap: Fraction | None = None
    faces: list[tuple[str, Poly, Poly]] = []
    for i, (name, centre) in enumerate(zip(cert_loop.names, cert_loop.center, strict=True)):
        if name not in region:
            continue
        lo, hi = (Fraction(v) for v in region[name])
        below, above = centre - lo, hi - centre
        if below <= 0 or above <= 0:
            return None, (), f"x* ({name} = {float(centre):.6g}) is not inside the region"
        room = min(below, above) ** 2 / inverse[i][i]
        cap = room if cap is None else min(cap, room)
        xi = variable(i, n)
        faces.append((f"{name} in [{float(lo):g}, {float(hi):g}]",
                      multiply(combine((Fraction(1), xi), (below, constant(1, n))),
                               combine((above, constant(1, n)), (Fraction(-1), xi))), {}))
    return cap, tuple(faces), ""


def seed_levels(cert_loop: CertLoop, P: exact.RationalMatrix, epsilon: float, floor: float,
                top: float) -> tuple[list[Fraction], str]:
    """Levels c in [floor, top] where V' + εV < 0 at every sample of {V = c} (the axes and
    random directions) and of the box of w (its vertices and centre), the largest sampled
    (V' + εV)/c lowest first; with none, why (the best level and its worst sample)."""
    ns, m = len(cert_loop.states), len(cert_loop.w)
    rng = np.random.default_rng(0)
    p = exact.to_float(P)
    dirs = np.vstack([np.eye(ns), -np.eye(ns), rng.standard_normal((_DIRECTIONS, ns))])
    unit = dirs / np.sqrt(np.einsum("di,ij,dj->d", dirs, p, dirs))[:, None]  # V = 1
    bound = np.array([float(b) for b in cert_loop.w_bound])
    if m <= _MAX_CORNERS:
        signs = np.array(list(itertools.product((-1.0, 1.0), repeat=m))).reshape(-1, m)
    else:
        signs = rng.choice((-1.0, 1.0), size=(2 ** _MAX_CORNERS, m))
    corners = np.vstack([signs * bound, np.zeros((1, m))])
    levels = np.geomspace(floor, top, _LEVELS)
    xi = np.sqrt(levels)[:, None, None, None] * unit[None, :, None, :]  # (L, D, 1, n)
    xi = np.broadcast_to(xi, (len(levels), len(unit), len(corners), ns))
    w = np.broadcast_to(corners, xi.shape[:3] + (m,))
    f = compile_vector([as_expr(e) for e in cert_loop.rhs], list(cert_loop.variables))(
        *np.moveaxis(xi, -1, 0), *np.moveaxis(w, -1, 0))  # (n, L, D, K)
    vdot = 2 * np.einsum("ldki,ij,jldk->ldk", xi, p, f)
    margin = (vdot + epsilon * levels[:, None, None]) / levels[:, None, None]
    worst = np.where(np.isfinite(margin), margin, np.inf).max(axis=(1, 2))
    order = [int(k) for k in np.argsort(worst) if worst[k] < 0][:_SEEDS]
    if order:
        return [exact.rational(levels[k]) for k in order], ""
    k = int(np.argmin(worst))
    return [], (f"V' + {epsilon:g} V >= 0 at sampled points of every level set V = c with "
                f"{floor:g} <= c <= {top:.6g} (at best c = {levels[k]:.4g}: "
                f"max (V' + {epsilon:g} V)/c = {worst[k]:.4g})")


def _merge(search: Search, stage: Search, scale: Fraction) -> None:
    """A stage's tries into the whole search, as V-levels (its parameter times scale)."""
    search.tried += [(c * scale, ok, status) for c, ok, status in stage.tried]
    search.seconds += stage.seconds


def _none(P: exact.RationalMatrix, reason: str, search: Search | None = None
          ) -> RobustCertificate:
    tried = search.tried if search is not None else []
    return RobustCertificate(LevelCertificate(
        P, None, tried[-1][2] if tried else "not_solved", reason, len(tried),
        search.seconds if search is not None else 0.0, {}, 0), None)
