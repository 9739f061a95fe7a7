"""A common quadratic Lyapunov function of every Jacobian over a box, and the contraction
certificate (incremental exponential stability by a metric LMI) that rests on it.

:func:`box_rate`: each entry of a Jacobian J(v) is enclosed over the box of its
variables v with arb ball arithmetic (:mod:`nlverify.expr.enclosure`; a derivative
through a kink is enclosed as the hull of the pieces', Clarke's generalized Jacobian), so
every J(v) there lies in an interval matrix, the convex hull of its vertex matrices. P ≻ 0
with JᵀP + PJ ⪯ −2αP at every vertex (solved as one LMI, re-verified in exact rationals)
then holds for every J(v) in the box. Where no P is found, the box is bisected (its widest
variable, relative to the box's own width) and the LMI is posed for the vertex matrices of
every sub-box's interval matrix together, up to a budget of sub-boxes.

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
from collections.abc import Callable, Mapping, Sequence
from fractions import Fraction

import numpy as np
import sympy as sp

from nlverify.certify.linear import LinearCertificate, decay_rate
from nlverify.certify.loop import CertLoop
from nlverify.expr.enclosure import Interval, NoInterval, compile_enclosure, enclose
from nlverify.expr.functions import jumps
from nlverify.expr.parse import exact

MAX_UNCERTAIN = 10
"""Jacobian entries that may vary on one sub-box: at most 2^10 vertex matrices each."""
MAX_MATRICES = 2048
"""Vertex matrices of all sub-boxes together in the one LMI."""
MAX_BOXES = 64
"""Sub-boxes the box may be split into (the default of the ``max_boxes`` option)."""

Box = tuple[Interval, ...]
Enclosure = Callable[[Sequence[Interval]], Interval]


@dataclasses.dataclass(frozen=True)
class BoxRate:
    """The common rate over a box (``certificate`` None: no LMI was posed) and what it
    rests on: each varying entry's range over the whole box, the matrices and sub-boxes
    of the last LMI, and the reason when nothing was proved."""

    certificate: LinearCertificate | None
    slopes: dict[tuple[int, int], tuple[float, float]]
    vertices: int
    boxes: int
    reason: str = ""

    @property
    def proved(self) -> bool:
        return self.certificate is not None and self.certificate.proved


@dataclasses.dataclass(frozen=True)
class _Enclosed:
    """One sub-box with the interval matrix of the Jacobian over it (outward doubles)."""

    box: Box
    lo: np.ndarray
    hi: np.ndarray

    def vertices(self) -> list[np.ndarray]:
        varying = list(zip(*np.nonzero(self.lo < self.hi), strict=True))
        out = []
        for choice in itertools.product((0, 1), repeat=len(varying)):
            vertex = self.lo.copy()
            for (i, j), pick in zip(varying, choice, strict=True):
                if pick:
                    vertex[i, j] = self.hi[i, j]
            out.append(vertex)
        return out


def written(value: float) -> Fraction:
    """A bound of a box as the decimal it is written as (0.1 is 1/10)."""
    q = exact(value)
    return Fraction(int(q.p), int(q.q))


def entry_name(names: Sequence[str], i: int, j: int) -> str:
    return f"d{names[i]}'/d{names[j]}"


def box_rate(J: sp.Matrix, box: Mapping[sp.Symbol, tuple[Fraction, Fraction]],
             names: Sequence[str], max_boxes: int = MAX_BOXES) -> BoxRate:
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
    """
    variables = list(box)
    n = J.rows
    constant = np.zeros((n, n))
    compiled: dict[tuple[int, int], Enclosure] = {}
    try:
        for i, j in itertools.product(range(n), repeat=2):
            entry = J[i, j]
            if entry.free_symbols:
                compiled[(i, j)] = compile_enclosure(entry, variables)
            else:
                value = complex(sp.N(entry))
                if value.imag != 0 or not np.isfinite(value.real):
                    raise NoInterval(f"{entry} is not a finite real number")
                constant[i, j] = value.real  # the double the model holds
    except NoInterval as exc:
        return BoxRate(None, {}, 0, 0, f"the Jacobian has no enclosure: {exc}")

    def enclosed(b: Box) -> _Enclosed:
        lo, hi = constant.copy(), constant.copy()
        for (i, j), f in compiled.items():
            try:
                lo[i, j], hi[i, j] = f(b).floats()
            except NoInterval as exc:
                raise NoInterval(f"{entry_name(names, i, j)}: {exc}") from None
            if not (np.isfinite(lo[i, j]) and np.isfinite(hi[i, j])):
                raise NoInterval(f"{entry_name(names, i, j)}: its enclosure exceeds the "
                                 "doubles' range")
        return _Enclosed(b, lo, hi)

    root = tuple(Interval.of(lo, hi) for lo, hi in box.values())
    # only the variables the non-constant entries read are split (0: never)
    read = {s for k in compiled for s in J[k].free_symbols}
    width = [hi - lo if s in read else Fraction(0) for s, (lo, hi) in box.items()]
    try:
        boxes = [enclosed(root)]
    except NoInterval as exc:
        return BoxRate(None, {}, 0, 0, f"the Jacobian has no enclosure on the region: {exc}")
    slopes = {k: (float(boxes[0].lo[k]), float(boxes[0].hi[k])) for k in compiled}
    new = boxes
    while True:
        unstable = _unstable_centre(new, compiled, constant, variables)
        if unstable:
            return BoxRate(None, slopes, 0, len(boxes), unstable)
        varying = max(int(np.sum(b.lo < b.hi)) for b in boxes)
        if varying > MAX_UNCERTAIN:
            return BoxRate(None, slopes, 0, len(boxes),
                           f"{varying} Jacobian entries vary on a sub-box; at most "
                           f"{MAX_UNCERTAIN} give vertex matrices (2^{MAX_UNCERTAIN})")
        count = sum(2 ** int(np.sum(b.lo < b.hi)) for b in boxes)
        if count > MAX_MATRICES:
            return BoxRate(None, slopes, 0, len(boxes),
                           f"the {len(boxes)} sub-boxes need {count} vertex matrices; at "
                           f"most {MAX_MATRICES} go into one LMI")
        matrices = [v for b in boxes for v in b.vertices()]
        cert = decay_rate(matrices)
        if cert.proved:
            return BoxRate(cert, slopes, len(matrices), len(boxes))
        if 2 * len(boxes) > max_boxes or not any(width):
            budget = (f"the budget of {max_boxes} sub-boxes (option max_boxes) is spent"
                      if any(width) else "splitting the box narrows no entry (the "
                      "varying ones read no variable with a range)")
            return BoxRate(cert, slopes, len(matrices), len(boxes),
                           f"no common quadratic Lyapunov function for the {len(matrices)} "
                           f"vertex matrices of the Jacobian's enclosure over "
                           f"{len(boxes)} sub-box{'es' if len(boxes) > 1 else ''} "
                           f"({cert.reason}); {budget}")
        try:
            new = [enclosed(half) for b in boxes for half in _halves(b.box, width)]
        except NoInterval as exc:
            return BoxRate(None, slopes, 0, len(boxes),
                           f"the Jacobian has no enclosure on a sub-box: {exc}")
        boxes = new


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


def _unstable_centre(boxes: Sequence[_Enclosed], compiled: Mapping[tuple[int, int], Enclosure],
                     constant: np.ndarray, variables: Sequence[sp.Symbol]) -> str:
    """Why no common V can exist, when the Jacobian at a sub-box's centre (where it is a
    point: no kink there) has an eigenvalue in the closed right half-plane; else ""."""
    for b in boxes:
        centre = [Interval.of(sum(x.fractions) / 2) for x in b.box]
        J = constant.copy()
        point = True
        for (i, j), f in compiled.items():
            try:
                lo, hi = f(centre).floats()
            except NoInterval:
                point = False
                break
            point &= hi - lo <= 1e-12 * (1 + abs(lo))
            J[i, j] = (lo + hi) / 2
        if not point:
            continue
        real = float(np.max(np.linalg.eigvals(J).real))
        if real > 1e-9 * (1 + float(np.linalg.norm(J))):
            at = ", ".join(f"{s} = {float(sum(x.fractions) / 2):.6g}"
                           for s, x in zip(variables, b.box, strict=True)
                           if x.fractions[0] != x.fractions[1])
            return (f"the Jacobian at ({at}) has an eigenvalue with real part {real:.4g} "
                    "> 0 (floating point), so no common quadratic Lyapunov function exists "
                    "on the box")
    return ""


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
    found = box_rate(J, box, names, max_boxes)
    slopes = {entry_name(names, i, j): list(r) for (i, j), r in found.slopes.items()}
    cert = found.certificate
    gain, overshoot = nan, nan
    if found.proved and cert is not None and cert.P is not None:
        eig = np.linalg.eigvalsh(cert.P)
        overshoot = float(np.sqrt(eig[-1] / eig[0])) * (1 + 1e-9)
        n = len(cert_loop.states)
        B = (sp.Matrix(cert_loop.rhs).jacobian(sp.Matrix(cert_loop.w)) if cert_loop.w
             else sp.zeros(n, 0))
        if cert_loop.w and not any(e.free_symbols for e in B):
            root = np.linalg.cholesky(cert.P).T  # P = RᵀR, |R v| = |v|_P
            spread = float(np.linalg.norm(root @ np.array(B.evalf(), dtype=float), 2))
            gain = spread / (cert.rate * float(np.sqrt(eig[0]))) * (1 + 1e-9)
    return Contraction(cert, shown, slopes, found.vertices, found.boxes, gain, overshoot,
                       found.reason)
