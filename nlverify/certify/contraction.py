"""A common quadratic Lyapunov function of every Jacobian over a box, and the contraction
certificate (incremental exponential stability by a metric LMI) that rests on it.

:func:`box_rate`: the Jacobian J(v) is first simplified symbolically and written as
J₀ + Σₖ θₖ(v) Mₖ (:mod:`nlverify.certify.jacobian_box`: entries that cancel are 0
exactly, constant ones exact rationals, entries that move together share one θ). Each θ
is enclosed over the box of its variables v with arb ball arithmetic
(:mod:`nlverify.expr.enclosure`; natural and mean-value forms intersected; a derivative
through a kink enclosed as the hull of the pieces', Clarke's generalized Jacobian), so
every J(v) there lies in the polytope spanned by the matrices at the vertices of θ's box.
P ≻ 0 with JᵀP + PJ ⪯ −2αP at every vertex (one LMI, α maximized by bisection over P and
α together, re-verified in exact rationals for the exact vertex matrices) then holds for
every J(v) in the box. Where no P is found, or (``sharpen``) the rate may still grow, the
box is bisected (its widest variable, relative to the box's own width) and the LMI is
posed for the vertex matrices of every sub-box together, up to a budget of sub-boxes. No
constant metric does better than −max Re λ(J(v)) at any point v: the least of these at
the sub-boxes' centres is reported beside the rate, and a sharpened rate within
TOLERANCE of it stops the splitting.

:func:`contraction`: with the region's states box and the disturbances' box, P gives for
any two trajectories that stay in the (convex) region |δx(t)|_P ≤ e^{−αt}|δx(0)|_P +
‖P^{1/2}B‖ sup|δw| / α when ∂f/∂w = B is constant (Clarke's mean value theorem extends
this to loops with kinks, whose generalized Jacobians the enclosure contains). A jump
(sign) of the loop on the region has no Jacobian that bounds its increments: no
certificate there.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Mapping, Sequence
from fractions import Fraction

import numpy as np
import sympy as sp

from nlverify.certify import exact as rational
from nlverify.certify.jacobian_box import (
    AffineJacobian,
    BoxForm,
    Range,
    affine_jacobian,
    exact_value,
)
from nlverify.certify.linear import LinearCertificate
from nlverify.certify.loop import CertLoop
from nlverify.certify.vertex_lmi import common_rate, vertex_rates
from nlverify.expr.enclosure import Interval, NoInterval, compile_enclosure, enclose
from nlverify.expr.functions import jumps
from nlverify.expr.parse import exact

MAX_UNCERTAIN = 10
"""Parameters of the Jacobian that may vary on one sub-box: at most 2^10 vertex matrices
each."""
MAX_MATRICES = 2048
"""Vertex matrices of all sub-boxes together in the one LMI."""
MAX_BOXES = 64
"""Sub-boxes the box may be split into (the default of the ``max_boxes`` option)."""
MAX_ROUNDS = 12
"""Rounds of splitting a sharpened rate may take after the first proof."""
TOLERANCE = 1e-3
"""Relative: the rate bisection's, and how close to the sampled upper bound a sharpened
rate stops."""

Box = tuple[Interval, ...]


@dataclasses.dataclass(frozen=True)
class BoxRate:
    """The common rate over a box (``certificate`` None: no LMI was posed) and what it
    rests on: each varying entry's range over the whole box, the matrices and sub-boxes
    of the last LMI, the reason when nothing was proved, the entries the simplification
    made exact, the parameters θ, and the best rate a constant metric can have at the
    sub-boxes' centres (an upper bound, floating point; NaN: none sampled)."""

    certificate: LinearCertificate | None
    slopes: dict[tuple[int, int], tuple[float, float]]
    vertices: int
    boxes: int
    reason: str = ""
    simplified: int = 0
    parameters: int = 0
    upper: float = float("nan")

    @property
    def proved(self) -> bool:
        return self.certificate is not None and self.certificate.proved


@dataclasses.dataclass(frozen=True)
class _Enclosed:
    """One sub-box with the range of every parameter θ over it (outward doubles) and the
    polytope of the Jacobian there."""

    box: Box
    theta: tuple[Range, ...]
    form: BoxForm

    @property
    def varying(self) -> int:
        return self.form.varying


def written(value: float) -> Fraction:
    """A bound of a box as the decimal it is written as (0.1 is 1/10)."""
    q = exact(value)
    return Fraction(int(q.p), int(q.q))


def entry_name(names: Sequence[str], i: int, j: int) -> str:
    return f"d{names[i]}'/d{names[j]}"


def box_rate(J: sp.Matrix, box: Mapping[sp.Symbol, tuple[Fraction, Fraction]],
             names: Sequence[str], max_boxes: int = MAX_BOXES, sharpen: bool = False
             ) -> BoxRate:
    """The common decay rate of every J(v), v in the box (see the module docstring).

    Parameters
    ----------
    J
        The Jacobian, its entries functions of the box's symbols (a symbol fixed at a
        value has a box [value, value]).
    box
        [lo, hi] of every symbol J depends on, exact.
    names
        The state names, for the reasons and the slopes.
    max_boxes
        The budget of sub-boxes.
    sharpen
        Go on splitting after a rate is proved, while it is more than TOLERANCE below the
        upper bound and still improves, for the best rate within the budget (else: the
        first rate proved).
    """
    variables = list(box)
    root = tuple(Interval.of(lo, hi) for lo, hi in box.values())
    try:
        jac = affine_jacobian(J, variables)
    except NoInterval as exc:
        return BoxRate(None, {}, 0, 0, f"the Jacobian has no enclosure: {exc}")
    simplified = sum(1 for key in itertools.product(range(J.rows), repeat=2)
                     if key not in jac.entries and J[key].free_symbols)

    def failed(reason: str, count: int = 0, slopes: Mapping | None = None) -> BoxRate:
        return BoxRate(None, dict(slopes or {}), 0, count, reason, simplified,
                       len(jac.parameters))

    def enclosed(b: Box, parent: Sequence[Range] | None = None) -> _Enclosed:
        theta = []
        for k, parameter in enumerate(jac.parameters):
            try:
                lo, hi = parameter.enclose(b).floats()
            except NoInterval as exc:
                raise NoInterval(f"{_reader(jac, names, k)}: {exc}") from None
            if not (np.isfinite(lo) and np.isfinite(hi)):
                raise NoInterval(f"{_reader(jac, names, k)}: its enclosure exceeds the "
                                 "doubles' range")
            r = (Fraction(lo), Fraction(hi))
            if parent is not None:  # the sub-box's range lies in its parent's, too
                r = (max(r[0], parent[k][0]), min(r[1], parent[k][1]))
            theta.append(r)
        return _Enclosed(b, tuple(theta), jac.form(b, theta, MAX_UNCERTAIN))

    try:
        _defined(J, variables, root, names)
        boxes = [enclosed(root)]
    except NoInterval as exc:
        return failed(f"the Jacobian has no enclosure on the region: {exc}")
    slopes = {key: jac.entry_range(key, boxes[0].theta) for key in jac.entries}
    # only the variables the varying parameters read are split (none: never)
    read = {i for k, p in enumerate(jac.parameters) if boxes[0].theta[k][0] < boxes[0].theta[k][1]
            for i in p.reads}
    width = [hi - lo if i in read else Fraction(0)
             for i, (lo, hi) in enumerate(box.values())]
    best: LinearCertificate | None = None
    count = (0, 0)  # the vertex matrices and sub-boxes of the best rate's LMI
    rates: list[float] = []  # the best rate after each round
    upper = float("inf")
    while True:
        unstable, bound = _centres(jac, boxes, variables)
        upper = min(upper, bound)
        if unstable and best is None:
            return failed(unstable, len(boxes), slopes)
        limit = _too_many(boxes)
        if limit:
            if best is None:
                return failed(limit, len(boxes), slopes)
            break
        per_box = [b.form.vertices() for b in boxes]
        matrices = [v for vertices in per_box for v in vertices]
        cert = common_rate(matrices, TOLERANCE, best.P if best is not None else None)
        if cert.proved and (best is None or cert.rate > best.rate):
            best, count = cert, (len(matrices), len(boxes))
        rates.append(best.rate if best is not None else 0.0)
        splits = sum(1 for w in width if w)
        stalled = len(rates) > splits and rates[-1] <= rates[-1 - splits] * (1 + TOLERANCE)
        done = best is not None and (not sharpen or best.rate >= upper * (1 - TOLERANCE)
                                     or stalled or len(rates) > MAX_ROUNDS)
        if done or not splits:
            break
        if best is None or best.P is None:  # nothing to rank the sub-boxes by: all
            if 2 * len(boxes) > max_boxes:
                break
            chosen = list(range(len(boxes)))
        else:
            chosen = _binding(per_box, best.P, (best.rate + upper) / 2, max_boxes - len(boxes))
            if not chosen:
                break
        try:
            halves = [enclosed(half, boxes[i].theta) for i in chosen
                      for half in _halves(boxes[i].box, width)]
        except NoInterval as exc:
            if best is None:
                return failed(f"the Jacobian has no enclosure on a sub-box: {exc}",
                              len(boxes), slopes)
            break
        boxes = [b for i, b in enumerate(boxes) if i not in set(chosen)] + halves
    shown = upper if np.isfinite(upper) else float("nan")
    if best is not None:
        return BoxRate(best, slopes, count[0], count[1], "", simplified,
                       len(jac.parameters), shown)
    budget = (f"the budget of {max_boxes} sub-boxes (option max_boxes) is spent"
              if any(width) else "splitting the box narrows no entry (the "
              "varying ones read no variable with a range)")
    return BoxRate(cert, slopes, len(matrices), len(boxes),
                   f"no common quadratic Lyapunov function for the {len(matrices)} "
                   f"vertex matrices of the Jacobian's enclosure over "
                   f"{len(boxes)} sub-box{'es' if len(boxes) > 1 else ''} "
                   f"({cert.reason}); {budget}", simplified, len(jac.parameters), shown)


def _reader(jac: AffineJacobian, names: Sequence[str], k: int) -> str:
    """The first entry that reads parameter k, by name."""
    i, j = next(key for key, (_, _, m) in jac.entries.items() if m == k)
    return entry_name(names, i, j)


def _defined(J: sp.Matrix, variables: Sequence[sp.Symbol], root: Box,
             names: Sequence[str]) -> None:
    """Every entry as differentiated has an enclosure on the box, so each is defined at
    every point of it and its simplified forms are equal to it there (NoInterval: not)."""
    for i, j in itertools.product(range(J.rows), repeat=2):
        if J[i, j].free_symbols:
            try:
                compile_enclosure(J[i, j], variables)(root)
            except NoInterval as exc:
                raise NoInterval(f"{entry_name(names, i, j)}: {exc}") from None


def _binding(per_box: Sequence[Sequence[rational.RationalMatrix]], P: np.ndarray,
             goal: float, room: int) -> list[int]:
    """The sub-boxes to split next: those whose vertex matrices decay slower than ``goal``
    in the metric P (at least the slowest quarter, the slowest first), at most ``room``."""
    rates = [float(np.min(vertex_rates(
        [np.array([[float(v) for v in row] for row in m]) for m in vertices], P)))
        for vertices in per_box]
    order = sorted(range(len(rates)), key=rates.__getitem__)
    slow = [i for i in order if rates[i] < goal]
    return order[:min(room, max(len(slow), -(-len(order) // 4)))]


def _too_many(boxes: Sequence[_Enclosed]) -> str:
    """Why the sub-boxes' vertex matrices are too many for one LMI, or ""."""
    varying = max(b.varying for b in boxes)
    if varying > MAX_UNCERTAIN:
        return (f"{varying} parameters of the Jacobian vary on a sub-box; at most "
                f"{MAX_UNCERTAIN} give vertex matrices (2^{MAX_UNCERTAIN})")
    count = sum(2 ** b.varying for b in boxes)
    if count > MAX_MATRICES:
        return (f"the {len(boxes)} sub-boxes need {count} vertex matrices; at most "
                f"{MAX_MATRICES} go into one LMI")
    return ""


def _halves(box: Box, width: Sequence[Fraction]) -> tuple[Box, Box]:
    """The box bisected across its widest variable, relative to the whole box's width
    (a variable of width 0 is never split)."""
    spans = [(b.fractions[1] - b.fractions[0]) / w if w else Fraction(-1)
             for b, w in zip(box, width, strict=True)]
    k = spans.index(max(spans))
    lo, hi = box[k].fractions
    middle = Interval.of((lo + hi) / 2)
    left = Interval(box[k].lo, middle.hi)
    right = Interval(middle.lo, box[k].hi)
    return (*box[:k], left, *box[k + 1:]), (*box[:k], right, *box[k + 1:])


def _centres(jac: AffineJacobian, boxes: Sequence[_Enclosed],
             variables: Sequence[sp.Symbol]) -> tuple[str, float]:
    """At each sub-box's centre where the Jacobian is a point (no kink there): why no
    common V can exist when it has an eigenvalue in the closed right half-plane (else
    ""), and the least −max Re λ, which bounds every constant metric's rate (inf: no
    point); floating point."""
    bound = float("inf")
    for b in boxes:
        centre = [Interval.of(sum(x.fractions) / 2) for x in b.box]
        theta = []
        for parameter in jac.parameters:
            try:
                lo, hi = parameter.enclose(centre).floats()
            except NoInterval:
                break
            if hi - lo > 1e-12 * (1 + abs(lo)):
                break
            theta.append(Fraction((lo + hi) / 2))
        else:
            J = np.array([[float(v) for v in row] for row in jac.matrix(theta)])
            real = float(np.max(np.linalg.eigvals(J).real))
            if real > 1e-9 * (1 + float(np.linalg.norm(J))):
                at = ", ".join(f"{s} = {float(sum(x.fractions) / 2):.6g}"
                               for s, x in zip(variables, b.box, strict=True)
                               if x.fractions[0] != x.fractions[1])
                return (f"the Jacobian at ({at}) has an eigenvalue with real part {real:.4g} "
                        "> 0 (floating point), so no common quadratic Lyapunov function "
                        "exists on the box", bound)
            bound = min(bound, -real)
    return "", bound


def jump_on(expr_list: Sequence[sp.Expr], box: Mapping[sp.Symbol, tuple[Fraction, Fraction]]
            ) -> str:
    """The first jump (sign, ...) of the expressions whose argument may vanish on the box,
    with why, or "" when every jump lies off the box."""
    ranges = {s: (lo, hi) for s, (lo, hi) in box.items()}
    for node in sorted({j for e in expr_list for j in jumps(e)}, key=sp.default_sort_key):
        if isinstance(node, sp.sign | sp.Heaviside | sp.DiracDelta):
            try:
                argument = enclose(node.args[0], ranges)
                if argument.positive() or argument.negative():
                    continue
            except NoInterval:
                pass
        return (f"the loop jumps at {node} = 0 (a discontinuous function, "
                "nlverify.expr.functions) on the region, so no Jacobian bounds its increments")
    return ""


@dataclasses.dataclass(frozen=True)
class Contraction:
    """The rate (NaN: none), its metric, the region and the incremental gain bounds."""

    certificate: LinearCertificate | None
    region: dict[str, list[float]]
    slopes: dict[str, list[float]]  # the range of each non-constant Jacobian entry
    vertices: int
    boxes: int
    gain: float  # sup|δx|₂ / sup|δw|₂ ultimately (NaN when ∂f/∂w is not constant)
    overshoot: float  # sqrt(cond P): |δx(t)| ≤ overshoot e^{−ct} |δx(0)|
    reason: str = ""
    simplified: int = 0  # Jacobian entries the simplification showed constant
    parameters: int = 0  # the scalar functions θ the other entries are made of
    upper: float = float("nan")  # no constant metric contracts faster (sampled)


def contraction(cert_loop: CertLoop, region: Mapping[str, tuple[float, float]],
                max_boxes: int = MAX_BOXES) -> Contraction:
    """The contraction certificate of the loop on ``region`` (absolute state boxes)."""
    box: dict[sp.Symbol, tuple[Fraction, Fraction]] = {}
    for s, c in zip(cert_loop.states, cert_loop.center, strict=True):
        lo, hi = region[s.name]
        box[s] = (written(lo) - c, written(hi) - c)
    for s, b in zip(cert_loop.w, cert_loop.w_bound, strict=True):
        box[s] = (-b, b)
    shown = {s.name: [float(v) for v in region[s.name]] for s in cert_loop.states}
    names = cert_loop.names
    nan = float("nan")
    jump = jump_on(cert_loop.rhs, box)
    if jump:
        return Contraction(None, shown, {}, 0, 0, nan, nan, jump)
    J = sp.Matrix(cert_loop.rhs).jacobian(sp.Matrix(cert_loop.states))
    found = box_rate(J, box, names, max_boxes, sharpen=True)
    slopes = {entry_name(names, i, j): list(r) for (i, j), r in found.slopes.items()}
    cert = found.certificate
    gain, overshoot = nan, nan
    if found.proved and cert is not None and cert.P is not None:
        eig = np.linalg.eigvalsh(cert.P)
        overshoot = float(np.sqrt(eig[-1] / eig[0])) * (1 + 1e-9)
        B = _constant(sp.Matrix(cert_loop.rhs).jacobian(sp.Matrix(cert_loop.w))
                      if cert_loop.w else None)
        if B is not None:
            root = np.linalg.cholesky(cert.P).T  # P = RᵀR, |R v| = |v|_P
            spread = float(np.linalg.norm(root @ B, 2))
            gain = spread / (cert.rate * float(np.sqrt(eig[0]))) * (1 + 1e-9)
    return Contraction(cert, shown, slopes, found.vertices, found.boxes, gain, overshoot,
                       found.reason, found.simplified, found.parameters, found.upper)


def _constant(B: sp.Matrix | None) -> np.ndarray | None:
    """∂f/∂w as numbers when it is constant (simplified as the Jacobian is), else None."""
    if B is None:
        return None
    values = [exact_value(e) if e.free_symbols else float(e) for e in B]
    if any(v is None for v in values):
        return None
    return np.array([float(v) for v in values if v is not None]).reshape(B.shape)
